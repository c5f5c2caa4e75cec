"""Workers fail alone: a worker that os._exits fails only its episode, a hanging one is killed
at --episode-timeout, on both backends with the same rows; Ctrl-C ends the run cleanly and
SIGKILL of the parent takes the workers with it; an unreachable Ray cluster fails fast."""

import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest
import yaml

import smpc_gym  # noqa: F401
from smpc_gym.benchmark import load_suite, run_suite
from smpc_gym.benchmark.runner import COLUMNS
from smpc_gym.benchmark.store import ResultsFolder

BAD = textwrap.dedent("""
    import os, time
    from pathlib import Path

    class Bad:
        def __init__(self, env, mode):
            self.mode, self.n = mode, 0
        def reset(self):
            self.n = 0
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.n += 1
            if self.n == 3 and self.mode == "exit":
                os._exit(3)
            if self.n == 3 and self.mode == "hang":
                marker = os.environ.get("BAD_AGENT_MARKER")
                if marker:
                    Path(marker).write_text(str(os.getpid()))
                time.sleep(3600)
            return [0.0, 0.0], state

    def crash(env):
        return Bad(env, "exit")

    def hang(env):
        return Bad(env, "hang")
""")
SUITE = {"name": "bad", "scenarios": [{"Short": {"id": "smpc_gym/StaticObstacle-v0",
                                                 "kwargs": {"max_episode_steps": 30}}}],
         "agents": ["bad_agents:crash", "bad_agents:hang", "lane_keeping"], "seeds": [3, 4]}


@pytest.fixture
def bad_agents(tmp_path, monkeypatch):
    (tmp_path / "bad_agents.py").write_text(BAD)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(tmp_path), *filter(None, [os.environ.get("PYTHONPATH")])]))
    (tmp_path / "suite.yaml").write_text(yaml.safe_dump(SUITE))
    return tmp_path


def _summary(rows):
    return {(r["agent"], int(r["seed"])): (r["status"], r["error"].split(":")[0])
            for r in rows}


HANG_TIMEOUT = 10.0
"""--episode-timeout of the crash-and-hang test (s): the deadline runs from submission, so it
must cover a fresh worker's start (spawn, imports, cached kernels: 2-3 s on a 2-core host,
over 5 s when it is oversubscribed, where a crashed worker's episode then times out before
its death is seen) and the 30-step episodes of the other agents."""

EXPECTED = {("bad_agents:crash", 3): ("failed", "worker died"),
            ("bad_agents:crash", 4): ("failed", "worker died"),
            ("bad_agents:hang", 3): ("failed", "timeout"),
            ("bad_agents:hang", 4): ("failed", "timeout"),
            ("lane_keeping", 3): ("ok", ""), ("lane_keeping", 4): ("ok", "")}


def _warm_kernels():
    """Compile (or load) the numba kernels a lane-keeping episode needs in this process, so the
    cache on disk is written before any worker starts (a worker then loads, not compiles)."""
    import gymnasium as gym

    from smpc_gym.agents import LaneKeepingAgent, rollout

    env = gym.make("smpc_gym/StaticObstacle-v0", max_episode_steps=30)
    rollout(env, LaneKeepingAgent(env), seed=3)
    env.close()


def test_crash_and_hang_fail_only_their_episodes_on_both_backends(bad_agents):
    _warm_kernels()
    suite = load_suite(bad_agents / "suite.yaml")
    rows = run_suite(suite, bad_agents / "proc", workers=2, progress=False,
                     episode_timeout=HANG_TIMEOUT)
    assert _summary(rows) == EXPECTED
    pytest.importorskip("ray")
    before = set(Path(tempfile.gettempdir()).glob("smpcray_*"))
    ray_rows = run_suite(suite, bad_agents / "ray", workers=2, backend="ray", progress=False,
                         episode_timeout=HANG_TIMEOUT)
    assert _summary(ray_rows) == EXPECTED
    key = ("scenario", "agent", "seed", "status", "error", "steps")
    assert sorted(tuple(r[k] for k in key) for r in rows) == sorted(
        tuple(r[k] for k in key) for r in ray_rows)
    assert set(Path(tempfile.gettempdir()).glob("smpcray_*")) <= before  # temp folder removed


def test_unreachable_ray_address_fails_fast_naming_it(monkeypatch):
    pytest.importorskip("ray")
    from smpc_gym.executor import RayExecutor

    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:9")
    with pytest.raises(ConnectionError, match="127.0.0.1:9"):
        RayExecutor()


def _start_hanging_bench(bad_agents):
    marker = bad_agents / "worker.pid"
    env = {**os.environ, "BAD_AGENT_MARKER": str(marker)}
    code = "import sys; from smpc_gym.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, "bench", str(bad_agents / "suite.yaml"),
                             "--agents", "bad_agents:hang", "--episodes", "1", "--out",
                             str(bad_agents / "out")], env=env, stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True,
                            # a shell starts background jobs with SIGINT ignored, and a child
                            # inherits that: the bench under test gets Ctrl-C's default back
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for _ in range(600):  # until the episode hangs in its worker
        if marker.is_file() and marker.read_text():
            return proc, int(marker.read_text())
        if proc.poll() is not None:
            pytest.fail(f"bench ended early: {proc.communicate()}")
        time.sleep(0.2)
    proc.kill()
    pytest.fail("the hanging episode never started")


def _gone(pid):
    for _ in range(100):
        try:
            with open(f"/proc/{pid}/status") as f:
                if "State:\tZ" in f.read():
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.1)
    return False


def test_ctrl_c_stops_cleanly_ends_the_workers_and_leaves_the_folder_resumable(bad_agents):
    proc, worker = _start_hanging_bench(bad_agents)
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=180)  # generous: a loaded host was seen at > 60 s
    finally:
        proc.kill()
        if not _gone(worker):
            os.kill(worker, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err and "resumes" in err
    assert _gone(worker)
    with ResultsFolder(bad_agents / "out", COLUMNS):  # the lock was released
        pass


def test_workers_die_with_their_parent(bad_agents):
    proc, worker = _start_hanging_bench(bad_agents)
    proc.kill()
    proc.communicate(timeout=180)
    try:
        assert _gone(worker)
    finally:
        if not _gone(worker):
            os.kill(worker, signal.SIGKILL)
