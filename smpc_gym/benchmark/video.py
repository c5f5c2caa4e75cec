"""Episode videos: live recording in ``smpc-gym bench --video N`` (gymnasium's RecordVideo,
with the planner's plan and its 1-sigma band), and ``smpc-gym render`` of a stored
trajectory to MP4 or GIF without re-running the agent. Both need moviepy (the ``video``
extra). Rendering happens outside the timed ``predict`` calls."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from .store import safe_name

VIDEO_DIR = "videos"


def require_moviepy() -> None:
    """Raise ImportError with the install line if moviepy is missing."""
    try:
        import moviepy  # noqa: F401
    except ImportError:
        raise ImportError("episode videos need moviepy: pip install 'smpc-gym[video]'") from None


def plan_rows(plan: Any, s0: float, every: int = 1) -> np.ndarray | None:
    """A plan as rows (s, e_y, std of e_y) in the road frame; ``s0`` is the ego's s when it
    was made (plans start at s = 0)."""
    if plan is None or getattr(plan, "states", None) is None:
        return None
    x = np.asarray(plan.states, float)[::every]
    sig = np.sqrt(np.maximum(np.asarray(plan.sigma, float)[::every, 4, 4], 0.0)) \
        if getattr(plan, "sigma", None) is not None else np.zeros(len(x))
    return np.column_stack([s0 + x[:, 5], x[:, 4], sig])


def show_plan(env: Any, agent: Any) -> None:
    """``rollout``'s ``on_action`` hook: hand the agent's last plan to the renderer."""
    base = env.unwrapped
    base.show_plan(plan_rows(getattr(agent, "last_plan", None), float(base.state[5])))


def record_env(env: Any, folder: Path, name: str) -> Any:
    """``env`` (made with ``render_mode="rgb_array"``) wrapped in gymnasium's RecordVideo,
    writing ``folder/<name>.mp4`` with every frame (reset and each step)."""
    require_moviepy()
    from gymnasium.wrappers import RecordVideo

    class _Recorder(RecordVideo):
        """RecordVideo that encodes through :func:`write_frames` (moviepy's
        ImageSequenceClip drops the last frame at some lengths) under a fixed name."""

        def stop_recording(self) -> None:
            if self.recorded_frames:
                write_frames(self.recorded_frames, Path(self.video_folder) / f"{name}.mp4",
                             self.frames_per_sec)
            self.recorded_frames = []
            self.recording = False
            self._video_name = None

    folder.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():  # the folder is shared by every episode on purpose
        warnings.filterwarnings("ignore", message=".*Overwriting existing videos.*")
        return _Recorder(env, str(folder), episode_trigger=lambda i: True, name_prefix=name,
                         disable_logger=True)


def video_name(scenario: str, agent: str, seed: int) -> str:
    """Base name of an episode's video (and of its trajectory file; sanitised)."""
    return safe_name(scenario, agent, seed)


def write_frames(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """RGB frames to an MP4 (H.264, through imageio-ffmpeg) or a GIF (Pillow), by the suffix
    of ``path``; every frame is written."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"{path}: video format must be .mp4 or .gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:],
                       duration=round(1000.0 / fps), loop=0)
        return path
    require_moviepy()
    import imageio_ffmpeg

    h, w = np.asarray(frames[0]).shape[:2]
    gen = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, macro_block_size=2,
                                      ffmpeg_log_level="error")
    gen.send(None)
    for f in frames:
        gen.send(np.ascontiguousarray(f, np.uint8))
    gen.close()
    return path


def _pick(given: str, allowed: list[str], what: str, folder: Path) -> str:
    for a in allowed:
        if a.lower() == given.lower():
            return a
    raise ValueError(f"{folder} has no {what} {given!r}; it has {allowed}")


def render_stored(folder: str | Path, scenario: str, agent: str, seed: int | None = None,
                  out: str | Path | None = None, fps: float | None = None) -> Path:
    """Render the stored trajectory of (scenario, agent, seed) of a bench results folder to
    MP4 or GIF (by the suffix of ``out``; default ``folder/videos/<name>.mp4``): road,
    bounds, obstacles, the ego and, for planners, the plan with its 1-sigma band."""
    import gymnasium as gym

    import smpc_gym  # noqa: F401 - the registry
    from smpc_gym.envs import core
    from smpc_gym.envs.render import TopDownRenderer

    folder = Path(folder)
    manifest = folder / "manifest.json"
    if not manifest.is_file():
        raise ValueError(f"{folder} is not a bench results folder (no manifest.json)")
    try:
        suite = json.loads(manifest.read_text())["suite"]
        if not all(isinstance(suite.get(k), (dict, list)) for k in ("scenarios", "agents",
                                                                     "seeds")):
            raise KeyError("suite scenarios, agents or seeds")
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{manifest} is not a bench manifest ({type(exc).__name__}: {exc}); "
                         "rerun the bench into a new --out") from None
    scenario = _pick(scenario, list(suite["scenarios"]), "scenario", folder)
    agent = _pick(agent, list(suite["agents"]), "agent", folder)
    seed = int(suite["seeds"][0] if seed is None else seed)
    f = folder / "trajectories" / f"{video_name(scenario, agent, seed)}.npz"
    if not f.is_file():
        raise ValueError(f"no stored trajectory {f.name} in {f.parent} (seeds of the suite: "
                         f"{suite['seeds']}; failed episodes store none)")
    try:
        with np.load(f, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"stored trajectory {f} is unreadable ({exc}); rerun its episode "
                         "(bench --fresh into a new --out)") from None
    if "states" not in data:
        raise ValueError(f"{f} was written by an older smpc-gym without full states; rerun the "
                         "bench with --fresh to render it")
    entry = suite["scenarios"][scenario]
    env = gym.make(entry["id"], **entry["kwargs"])
    cfg = env.unwrapped.config
    env.close()
    from .figures import agent_color

    renderer = TopDownRenderer(cfg, ego_color=agent_color(agent))
    states, pos, half = data["states"], data.get("obstacles"), data.get("obstacle_half")
    plans = data.get("plan")
    frames = []
    st = np.zeros(core.N_STATE)
    for k in range(len(states)):
        st[:6] = states[k]
        st[core.S_T] = k * cfg.dt
        frame = None
        if pos is not None and pos.size:  # obstacles after step j are at state j + 1
            j = max(k - 1, 0)
            frame = SimpleNamespace(pos=pos[j], active=np.isfinite(pos[j]).all(axis=1),
                                    half=half[j] if half is not None else np.ones_like(pos[j]))
        # the plan made at state k (it starts at the ego)
        plan = plans[k].astype(float) if plans is not None and k < len(plans) else None
        no_wind = np.zeros(1, core.CONSTANTS)
        frames.append(renderer.draw(st, frame, no_wind, cfg.wind.table(), plan))
    renderer.close()
    out = Path(out) if out else folder / VIDEO_DIR / f"{video_name(scenario, agent, seed)}.mp4"
    return write_frames(frames, out, fps or 1.0 / cfg.dt)
