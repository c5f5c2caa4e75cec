"""Episode videos: bench --video records every frame of an episode (with the plan), render
draws a stored trajectory to MP4 or GIF without the agent, the report links them, and a
video changes no result."""

import numpy as np
import pytest
import yaml

pytest.importorskip("moviepy")
import imageio_ffmpeg  # noqa: E402
from PIL import Image  # noqa: E402

from smpc_gym.benchmark import load_suite, run_suite, write_report  # noqa: E402
from smpc_gym.benchmark.video import render_stored  # noqa: E402
from smpc_gym.cli import main  # noqa: E402

STEPS = 12
SUITE = {"name": "film", "scenarios": [{"Short": {"id": "smpc_gym/StaticObstacle-v0",
                                                  "kwargs": {"max_episode_steps": STEPS}}}],
         "agents": ["smpc", "lane_keeping"], "seeds": [4, 5]}
TIMING = {"step_time_median", "step_time_p95", "step_time_max", "real_time_factor"}


def _frames(path):
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    return meta, sum(1 for _ in gen)


@pytest.fixture(scope="module")
def filmed(tmp_path_factory):
    root = tmp_path_factory.mktemp("film")
    (root / "suite.yaml").write_text(yaml.safe_dump(SUITE))
    suite = load_suite(root / "suite.yaml")
    rows = run_suite(suite, root / "run", progress=False, video=1)
    plain = run_suite(suite, root / "plain", progress=False)
    return root / "run", rows, plain


def test_first_episode_of_each_agent_is_filmed_with_every_frame(filmed):
    run, rows, _ = filmed
    videos = sorted(p.name for p in (run / "videos").iterdir())
    assert videos == ["Short__lane_keeping__4.mp4", "Short__smpc__4.mp4"]
    meta, n = _frames(run / "videos" / "Short__smpc__4.mp4")
    assert n == STEPS + 1  # the reset frame and one per step
    assert meta["fps"] == pytest.approx(20.0)


def test_a_video_changes_no_result(filmed):
    _, rows, plain = filmed

    def table(rs):
        return sorted(tuple((k, v) for k, v in r.items() if k not in TIMING) for r in rs)

    assert table(rows) == table(plain)


def test_render_a_stored_trajectory_to_mp4_and_gif(filmed, tmp_path):
    run, _, _ = filmed
    mp4 = render_stored(run, "short", "SMPC", 5, tmp_path / "a.mp4")
    assert _frames(mp4)[1] == STEPS + 1
    gif = render_stored(run, "Short", "lane_keeping", None, tmp_path / "b.gif")
    assert Image.open(gif).n_frames == STEPS + 1
    with np.load(run / "trajectories" / "Short__smpc__5.npz") as z:
        assert z["plan"].shape[:2] == (STEPS, 21) and z["states"].shape == (STEPS + 1, 6)
    with pytest.raises(ValueError, match=r"no agent 'ppo'; it has \['smpc', 'lane_keeping'\]"):
        render_stored(run, "Short", "ppo", 4)
    assert main(["render", str(run), "--scenario", "Short", "--agent", "smpc", "--seed", "9",
                 "--out", str(tmp_path / "c.gif")]) == 2


def test_report_links_the_videos(filmed):
    run, _, _ = filmed
    write_report(run)
    text = (run / "report.md").read_text()
    assert "[Short__smpc__4](videos/Short__smpc__4.mp4)" in text
