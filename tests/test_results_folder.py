"""The results folder loses nothing and has one writer: kill -9 at chosen points (before the
header, mid-row, mid-trajectory), a disk that fills up, two writers, hostile names; resumed
runs must equal an uninterrupted one row for row."""

import csv
import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

import smpc_gym  # noqa: F401
from smpc_gym.benchmark import load_suite, read_rows, run_suite, store, write_report
from smpc_gym.benchmark import runner as runner_mod
from smpc_gym.benchmark.runner import COLUMNS
from smpc_gym.benchmark.store import FolderLocked, ResultsFolder, ResultsWriteError

ROOT = Path(__file__).resolve().parent.parent
TIMING = {"step_time_median", "step_time_p95", "step_time_max", "real_time_factor"}
TINY = {"name": "tiny",
        "scenarios": [{"Short": {"id": "smpc_gym/StaticObstacle-v0",
                                 "kwargs": {"max_episode_steps": 30}}}],
        "agents": ["mpc", "lane_keeping"], "seeds": [3, 4, 5]}


def _suite_file(tmp_path, data=TINY):
    p = tmp_path / "suite.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _table(rows):
    return {(r["scenario"], r["agent"], int(r["seed"])): {
        k: v for k, v in r.items() if k not in TIMING} for r in rows}


def _csv_rows(out):
    with open(out / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    base = tmp_path_factory.mktemp("ref")
    suite = load_suite(_suite_file(base))
    return suite, _table(run_suite(suite, base / "run", progress=False))


def _assert_complete(out, ref):
    assert _table(run_suite(ref[0], out, progress=False)) == ref[1]
    rows = _csv_rows(out)
    assert len(rows) == 6 and len({(r["agent"], r["seed"]) for r in rows}) == 6
    assert not [p for p in out.rglob(".tmp-*")] and not list(out.rglob("*.tmp.npz"))
    for f in (out / "trajectories").glob("*.npz"):
        with np.load(f) as z:
            assert z["s"].size > 0


CHILD = textwrap.dedent("""
    import os, signal, sys
    import numpy as np
    import smpc_gym
    from smpc_gym.benchmark import load_suite, run_suite
    from smpc_gym.benchmark import store
    from smpc_gym.benchmark.runner import run_episode

    point, n, suite_file, out = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    suite = load_suite(suite_file)
    die = lambda: os.kill(os.getpid(), signal.SIGKILL)
    if point == "header":  # the header's temp file is written, the rename never happens
        real = os.replace
        os.replace = lambda a, b: die() if str(b).endswith("episodes.csv") else real(a, b)
    elif point == "row":  # the n-th row is half written
        calls = []
        def torn(fd, data):
            calls.append(1)
            if len(calls) == n:
                os.write(fd, bytes(data[: len(data) // 2]))
                die()
            return os.write(fd, data)
        store._write = torn
    elif point == "trajectory":  # n rows done, then a trajectory is half written
        run_suite(suite, out, progress=False, max_episodes=n)
        def half(f, **arrays):
            f.write(b"PK\\x03\\x04 half a zip")
            f.flush()
            die()
        np.savez_compressed = half
        run_episode(dict(suite.tasks()[n], first_seed=suite.seeds[0]), out)
    run_suite(suite, out, progress=False)
""")


@pytest.mark.parametrize("point,n", [("header", 0), ("row", 1), ("row", 4),
                                     ("trajectory", 2)])
def test_kill_9_at_any_point_resumes_to_the_uninterrupted_table(reference, tmp_path, point, n):
    out = tmp_path / "out"
    child = subprocess.run([sys.executable, "-c", CHILD, point, str(n),
                            str(_suite_file(tmp_path)), str(out)],
                           capture_output=True, text=True, timeout=600)
    assert child.returncode == -signal.SIGKILL, child.stderr
    read_rows(out / "episodes.csv")  # readable as it was left (plot does this)
    expect = {"header": "removed the temporary file", "row": "dropped a torn or malformed row",
              "trajectory": "removed the temporary file"}[point]
    with pytest.warns(UserWarning, match=expect):
        _assert_complete(out, reference)


def test_empty_results_file_is_repaired_not_fatal(reference, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "episodes.csv").write_bytes(b"")  # what a kill before the first row left
    assert read_rows(out / "episodes.csv") == []
    with pytest.warns(UserWarning, match="no complete header"):
        _assert_complete(out, reference)


def test_disk_full_leaves_a_consistent_file_and_resumes_every_episode(reference, tmp_path,
                                                                     monkeypatch):
    out = tmp_path / "out"
    calls = []

    def full(fd, data):  # the 3rd row: half of it reaches the disk, then ENOSPC
        calls.append(1)
        if len(calls) == 3:
            os.write(fd, bytes(data[: len(data) // 2]))
            raise OSError(errno.ENOSPC, "No space left on device")
        return os.write(fd, data)

    monkeypatch.setattr(store, "_write", full)
    with pytest.raises(ResultsWriteError, match="No space left.*rerun the same command"):
        run_suite(reference[0], out, progress=False)
    assert len(_csv_rows(out)) == 2  # no torn third row
    monkeypatch.setattr(store, "_write", os.write)
    _assert_complete(out, reference)
    assert len(read_rows(out / "episodes.csv")) == 6


def test_a_failed_trajectory_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    def full(f, **arrays):
        f.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", full)
    with pytest.raises(OSError):
        store.save_npz_atomic(tmp_path / "t.npz", a=np.zeros(3))
    assert list(tmp_path.iterdir()) == []


def test_second_writer_is_refused_and_a_dead_holder_is_taken_over(reference, tmp_path):
    out = tmp_path / "out"
    code = ("import sys; from smpc_gym.benchmark.store import ResultsFolder\n"
            "from smpc_gym.benchmark.runner import COLUMNS\n"
            f"with ResultsFolder({str(out)!r}, COLUMNS):\n"
            "    print('locked', flush=True); sys.stdin.read()\n")
    holder = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(FolderLocked, match=f"in use by another bench run \\(pid "
                                               f"{holder.pid} on "):
            run_suite(reference[0], out, progress=False)
    finally:
        holder.kill()
        holder.wait()
    notes: list[str] = []
    with pytest.warns(UserWarning, match="took over the lock"):
        rows = run_suite(reference[0], out, progress=False, notes=notes)
    assert _table(rows) == reference[1]
    text = (out / "episodes.csv").read_text().splitlines()
    assert text[0] == ",".join(COLUMNS) and sum(t == text[0] for t in text) == 1
    with ResultsFolder(out, COLUMNS):  # released after the run
        pass


def test_names_that_are_paths_stay_inside_the_folder(tmp_path):
    suite = load_suite(_suite_file(tmp_path, {
        "name": "evil", "scenarios": [{"../../x": {"id": "smpc_gym/StaticObstacle-v0",
                                                   "kwargs": {"max_episode_steps": 5}}}],
        "agents": ["lane_keeping"], "seeds": [1]}))
    out = tmp_path / "a" / "b" / "out"
    rows = run_suite(suite, out, progress=False)
    assert rows[0]["status"] == "ok"
    written = {p for p in tmp_path.rglob("*") if p.is_file()} - {tmp_path / "suite.yaml"}
    assert written and all(out in p.parents for p in written), written
    write_report(out)
    assert not (tmp_path / "a" / "x").exists() and not (tmp_path / "x").exists()
    assert "/" not in store.safe_name("ppo:/some/dir/model.zip", "../x", 3)


def test_manifest_records_the_code_and_a_resume_with_other_code_says_so(reference, tmp_path,
                                                                       monkeypatch):
    out = tmp_path / "out"
    run_suite(reference[0], out, progress=False, max_episodes=2)
    first = json.loads((out / "manifest.json").read_text())["code_digests"]
    assert first == [store.code_digest()]
    monkeypatch.setattr(runner_mod, "code_digest", lambda: "0123456789abcdef")
    with pytest.warns(UserWarning, match="resuming with other code.*0123456789abcdef"):
        run_suite(reference[0], out, progress=False)
    assert json.loads((out / "manifest.json").read_text())["code_digests"] == [
        *first, "0123456789abcdef"]


def test_plot_on_a_folder_without_complete_rows_is_one_line_not_a_traceback(tmp_path, capsys):
    from smpc_gym.cli import main

    (tmp_path / "episodes.csv").write_bytes(b"")
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "plot: " in err and "holds no episodes" in err and "Traceback" not in err


@pytest.mark.slow  # loads SB3 and runs a PPO checkpoint: about 10 s
def test_a_resume_with_other_weights_behind_a_checkpoint_name_is_refused(tmp_path):
    """The manifest records each RL checkpoint's file digest: rows made by one policy are
    never completed by another that was saved under the same name."""
    pytest.importorskip("stable_baselines3")
    import shutil

    from smpc_gym.agents.rl import CHECKPOINT_DIR

    for ext in (".json", ".npz", ".pt"):
        shutil.copyfile(CHECKPOINT_DIR / f"ppo_StaticObstacle{ext}", tmp_path / f"mine{ext}")
    suite = load_suite(_suite_file(tmp_path, {
        "name": "ck", "scenarios": [{"StaticObstacle": {"id": "smpc_gym/StaticObstacle-v1",
                                                        "kwargs": {"max_episode_steps": 5}}}],
        "agents": [f"ppo:{tmp_path / 'mine'}"], "seeds": [1, 2]}))
    out = tmp_path / "out"
    run_suite(suite, out, progress=False, max_episodes=1)
    recorded = json.loads((out / "manifest.json").read_text())["checkpoints"]
    assert [v["checkpoint"] for v in recorded.values()] == [str(tmp_path / "mine")]
    run_suite(suite, out, progress=False, max_episodes=1)  # same weights: resumes
    other = tmp_path / "mine.npz"
    other.write_bytes(other.read_bytes() + b"\0")
    with pytest.raises(ValueError, match="other weights behind checkpoint"):
        run_suite(suite, out, progress=False)
