"""Faults a hostile user tries, each with its named outcome (docs/reliability.md lists them):
destructive options that lock first and delete only the tool's own files, exclusive output
folders, --out taken literally, physically wrong imports refused, malformed input answered
by a one-line error instead of a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import smpc_gym  # noqa: F401 - registers the envs
from smpc_gym.benchmark import store
from smpc_gym.benchmark.runner import COLUMNS
from smpc_gym.benchmark.store import FolderLocked, ResultsFolder
from smpc_gym.cli import main

TINY = {"name": "tiny", "scenarios": [{"Short": {"id": "smpc_gym/StaticObstacle-v0",
                                                 "kwargs": {"max_episode_steps": 3}}}],
        "agents": ["lane_keeping"], "seeds": [1, 2]}


@pytest.fixture
def suite_file(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


@pytest.fixture(scope="module")
def bench_folder(tmp_path_factory):
    """A finished bench folder of TINY (copied by each test that changes one)."""
    base = tmp_path_factory.mktemp("bench")
    suite = base / "tiny.yaml"
    suite.write_text(yaml.safe_dump(TINY))
    assert main(["bench", str(suite), "--out", str(base / "b")]) == 0
    return base / "b"


@pytest.fixture
def started_bench(tmp_path, suite_file):
    """A bench folder as a run leaves it after its first row (no episode is run: fast)."""
    from smpc_gym.benchmark import load_suite, run_suite

    out = tmp_path / "b4"
    run_suite(load_suite(suite_file), out, progress=False, max_episodes=0)
    with ResultsFolder(out, COLUMNS) as folder:
        folder.record("trajectories/Short__lane_keeping__1.npz")
        (out / "trajectories").mkdir()
        np.savez(out / "trajectories" / "Short__lane_keeping__1.npz", s=np.zeros(3))
        folder.append({"scenario": "Short", "agent": "lane_keeping", "seed": 1,
                       "status": "ok", "steps": 3})
    return out


def _copy(folder: Path, to: Path) -> Path:
    import shutil

    shutil.copytree(folder, to)
    return to


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# --- bench --fresh --------------------------------------------------------------------------
def test_fresh_on_a_folder_in_use_deletes_nothing(suite_file, capsys, started_bench):
    out = started_bench
    before = _files(out)
    with ResultsFolder(out, COLUMNS):  # a run in progress holds the folder
        assert main(["bench", str(suite_file), "--out", str(out), "--fresh"]) == 2
    err = capsys.readouterr().err
    assert f"{out} is in use by another bench run (pid " in err and "Traceback" not in err
    assert _files(out) == before  # rows, manifest and trajectories all still there


SLOW_AGENT = """
import time
from smpc_gym.agents import LaneKeepingAgent

class Slow(LaneKeepingAgent):
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        time.sleep(0.4)
        return super().predict(obs, state, episode_start, deterministic)

def slow(env):
    return Slow(env)
"""


@pytest.mark.slow
def test_fresh_while_another_process_runs_the_bench_loses_no_row(tmp_path, capsys,
                                                                 monkeypatch):
    """The two-process case: a bench runs in a child process; after its first row a second
    bench with --fresh is refused, deletes nothing, and the first finishes every episode."""
    import os
    import subprocess
    import sys
    import time

    (tmp_path / "slow_agent.py").write_text(SLOW_AGENT)
    monkeypatch.syspath_prepend(str(tmp_path))
    suite = tmp_path / "slow.yaml"
    suite.write_text(yaml.safe_dump({**TINY, "agents": ["slow_agent:slow"],
                                     "seeds": [1, 2, 3, 4]}))
    out = tmp_path / "b4"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    child = subprocess.Popen([sys.executable, "-m", "smpc_gym", "bench", str(suite), "--out",
                              str(out)], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        rows = out / "episodes.csv"
        while not (rows.is_file() and len(rows.read_text().splitlines()) >= 2):
            assert child.poll() is None and time.monotonic() < deadline, child.stderr.read()
            time.sleep(0.1)
        assert main(["bench", str(suite), "--out", str(out), "--fresh"]) == 2
        assert f"{out} is in use by another bench run (pid {child.pid} " in \
            capsys.readouterr().err
        assert rows.is_file() and (out / "manifest.json").is_file()
        _, err = child.communicate(timeout=240)
    finally:
        child.kill()
    assert child.returncode == 0, err
    assert len(rows.read_text().splitlines()) == 1 + 4
    assert len(list((out / "trajectories").glob("*.npz"))) == 4


def test_fresh_on_a_folder_that_is_not_ours_is_refused_and_deletes_nothing(tmp_path,
                                                                            suite_file,
                                                                            capsys):
    out = tmp_path / "myproj"
    for rel in ("report.md", "videos/holiday.mp4", "trajectories/gps.csv"):
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(f"the user's {rel}")
    before = _files(out)
    assert main(["bench", str(suite_file), "--out", str(out), "--fresh"]) == 2
    err = capsys.readouterr().err
    assert f"{out} is not a bench results folder" in err and "report.md" in err
    assert _files(out) == before
    assert main(["bench", str(suite_file), "--out", str(out)]) == 2  # nor written into
    assert _files(out) == before


@pytest.mark.slow
def test_fresh_deletes_only_what_the_bench_wrote(tmp_path, suite_file, capsys, bench_folder,
                                                 monkeypatch):
    _copy(bench_folder, tmp_path / "b")
    monkeypatch.chdir(tmp_path)
    out = Path("b")  # relative, as typed
    capsys.readouterr()
    ours = set(_files(out))
    assert {"episodes.csv", "manifest.json", "report.md", "written.txt"} <= ours
    assert any(f.startswith("trajectories/") for f in ours)
    (out / "trajectories" / "gps.csv").write_text("user data")
    (out / "notes.md").write_text("user notes")
    csv_before = (out / "episodes.csv").read_text()
    assert main(["bench", str(suite_file), "--out", str(out), "--fresh"]) == 0
    assert "0 reused, 2 run in" in capsys.readouterr().out
    assert (out / "trajectories" / "gps.csv").read_text() == "user data"
    assert (out / "notes.md").read_text() == "user notes"
    assert (out / "episodes.csv").read_text().splitlines()[0] == csv_before.splitlines()[0]
    assert len((out / "episodes.csv").read_text().splitlines()) == 3
    listed = (out / "written.txt").read_text().splitlines()
    assert {"report.md", "metrics_Short.png", "episodes.csv"} <= set(listed)
    assert all((out / x).exists() for x in listed)


def test_a_corrupt_manifest_is_a_named_error(suite_file, capsys, started_bench):
    out = started_bench
    (out / "manifest.json").write_text("{ not json")
    assert main(["bench", str(suite_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'manifest.json'} is not valid JSON" in err and "Traceback" not in err


# --- train ----------------------------------------------------------------------------------
def test_train_refuses_a_repeated_seed(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "dup"
    assert main(["train", "--algo", "ppo", "--env", "StaticObstacle", "--seeds", "0,0",
                 "--timesteps", "256", "--n-envs", "1", "--eval-freq", "256", "--out",
                 str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--seeds repeats [0]" in err and "Traceback" not in err
    assert not out.exists()


def test_a_train_run_folder_has_one_writer(tmp_path):
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import TrainingRun, train_many

    out = tmp_path / "run"
    run = TrainingRun("ppo", "smpc_gym/StaticObstacle-v0", timesteps=256, n_envs=1,
                      eval_freq=256, out=out, progress=False)
    with store.FolderLock(out, "train"):
        with pytest.raises(FolderLocked, match=f"{out} is in use by another train run"):
            run.run()
        with pytest.raises(FolderLocked, match="in use by another train run"):
            train_many("ppo", "smpc_gym/StaticObstacle-v0", [0], out, references=False)
    assert not (out / "curve.csv").exists()


@pytest.mark.parametrize("content", ["root:x:0:0:root:/root:/bin/bash\n", "[1, 2]\n",
                                     "a: [\n", "\x00\x01binary"])
def test_hyperparams_that_are_not_an_rl_zoo_file_are_named(tmp_path, capsys, content):
    pytest.importorskip("stable_baselines3")
    hp = tmp_path / "passwd"
    hp.write_text(content)
    assert main(["train", "--algo", "ppo", "--env", "StaticObstacle", "--hyperparams",
                 str(hp), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"train: hyperparameter file {hp}" in err and "Traceback" not in err


# --- tune -----------------------------------------------------------------------------------
class _FakeRun:
    """A trial's training run that trains nothing: reports its budget once (fast)."""

    budgets: list[int] = []

    def __init__(self, trial, hyperparams, out, **kwargs):
        self.trial, self.out = trial, Path(out)
        self.budget = int(yaml.safe_load(Path(hyperparams).read_text()).popitem()[1][
            "n_timesteps"])
        self.returns = [float(trial.number)]

    def run(self):
        _FakeRun.budgets.append(self.budget)
        self.trial.report(self.returns[-1], self.budget)


@pytest.fixture
def fake_tune(monkeypatch):
    pytest.importorskip("optuna")
    from smpc_gym.agents import tuning

    _FakeRun.budgets = []
    monkeypatch.setattr(tuning, "_PrunedRun", _FakeRun)
    return tuning


def test_tune_rounds_the_budget_to_every_trials_update_and_says_so(tmp_path, fake_tune):
    said = []
    res = fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 3, 512, tmp_path / "tu",
                         log=said.append)
    rollout = fake_tune.rollout_size("ppo", fake_tune.load_hyperparams(
        "ppo", "smpc_gym/StaticObstacle-v0"))
    assert rollout == 8 * 512 and res["timesteps_per_trial"] == rollout
    assert _FakeRun.budgets == [rollout] * 3
    assert any("512 timesteps per trial rounded up to 4096" in m for m in said)
    rows = (tmp_path / "tu" / "trials.md").read_text().splitlines()[2:]
    assert len(rows) == 3 and all("| 4,096 |" in r for r in rows)


def test_sac_budgets_round_to_n_envs_times_train_freq():
    pytest.importorskip("optuna")
    from smpc_gym.agents.tuning import load_hyperparams, rollout_size, round_budget

    assert rollout_size("sac", load_hyperparams("sac", "smpc_gym/StaticObstacle-v0")) == 16
    assert rollout_size("sac", {"n_envs": 2, "train_freq": [3, "step"]}) == 6
    assert round_budget(100, 16) == 112 and round_budget(5, 16) == 16


def test_sb3_reaches_the_rounded_budget_exactly_for_every_sampled_rollout():
    """What the rounding relies on: PPO stops at the first update at or past the budget, so
    a multiple of n_envs x lcm(n_steps) is reached exactly by every n_steps choice (and 512
    is not)."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from smpc_gym.agents.tuning import PPO_N_STEPS, round_budget

    venv = make_vec_env(lambda: gym.make("Pendulum-v1"), n_envs=2)
    budget = round_budget(512, 2 * 512)
    reached = {}
    for n_steps in PPO_N_STEPS:
        model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=64, n_epochs=1,
                    policy_kwargs={"net_arch": [8]}, device="cpu")
        model.learn(budget)
        reached[n_steps] = model.num_timesteps
    assert set(reached.values()) == {budget}


def test_tune_trials_is_the_total_across_processes(tmp_path, fake_tune):
    import optuna

    out = tmp_path / "tu"
    fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 1, 512, out, log=lambda m: None)
    study = fake_tune._open_study(out, "ppo_smpc_gym/StaticObstacle-v0", 4096)
    other = study.ask()  # another process's trial, alive: it holds its folder's lock
    with store.FolderLock(out / f"trial_{other.number:03d}", "tune", name=".trial.lock"):
        fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 3, 512, out, log=lambda m: None)
        states = [t.state for t in study.get_trials()]
    assert len(_FakeRun.budgets) == 2  # 1 + the running one + 1 = 3, not 4
    assert states.count(optuna.trial.TrialState.RUNNING) == 1


def test_tune_marks_a_dead_trial_failed_on_resume(tmp_path, fake_tune):
    import optuna

    out = tmp_path / "tu"
    fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 1, 512, out, log=lambda m: None)
    study = fake_tune._open_study(out, "ppo_smpc_gym/StaticObstacle-v0", 4096)
    dead = study.ask()  # its process was killed: the lock it held is free
    with store.FolderLock(out / f"trial_{dead.number:03d}", "tune", name=".trial.lock"):
        pass
    (out / f"trial_{dead.number:03d}" / ".trial.lock").write_text("pid 1; command tune")
    said = []
    res = fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 2, 512, out, log=said.append)
    assert res["trials"] == 2 and any(f"[{dead.number}]" in m and "marked failed" in m
                                      for m in said)
    assert study.get_trials()[dead.number].state == optuna.trial.TrialState.FAIL
    assert "its process died" in (out / "trials.md").read_text()


def test_a_journal_torn_by_another_process_mid_study_is_named(tmp_path, fake_tune,
                                                              monkeypatch):
    def torn(*args, **kwargs):
        raise json.JSONDecodeError("Unterminated string", '{"op_code": 5, "x', 17)

    monkeypatch.setattr(fake_tune, "_run_trials", torn)
    with pytest.raises(fake_tune.JournalError, match="journal.log has a line that is not JSON"):
        fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 1, 512, tmp_path / "tu",
                       log=lambda m: None)


@pytest.mark.parametrize("garbage", [b"\x00\xffgarbage\n", b'{"op_code": 0, "worker_id": "a"',
                                     b"[1, 2]\n"])
def test_a_torn_or_garbage_journal_is_a_named_error(tmp_path, capsys, garbage):
    pytest.importorskip("optuna")
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "tu"
    out.mkdir()
    (out / "journal.log").write_bytes(garbage)
    assert main(["tune", "--algo", "ppo", "--env", "StaticObstacle", "--trials", "1",
                 "--timesteps", "512", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'journal.log'} is not a readable Optuna journal" in err
    assert "Traceback" not in err


# --- import-commonroad / recordings -----------------------------------------------------------
DATA = Path(__file__).parent / "data" / "commonroad"
US101 = DATA / "USA_US101-3_3_T-1.xml.gz"


def _scene(path: Path, *, length="4.5", width="1.8", lane=3.5, dt="0.1", speed=10.0,
           scale=1.0, lanelet_id='id="1"') -> Path:
    """A straight 200 m lanelet along x and two cars driving along it at 10 m/s; ``scale``
    multiplies every coordinate (1000: millimetres), ``speed`` is the written velocity."""
    def pts(y):
        return "".join(f"<point><x>{x * scale:g}</x><y>{y * scale:g}</y></point>"
                       for x in range(0, 201, 10))

    def state(tag, t, x0):
        return (f"<{tag}><position><point><x>{(x0 + t):g}</x><y>0</y></point></position>"
                f"<orientation><exact>0</exact></orientation><time><exact>{t}</exact></time>"
                f"<velocity><exact>{speed:g}</exact></velocity></{tag}>").replace(
            f"<x>{(x0 + t):g}</x>", f"<x>{(x0 + t) * scale:g}</x>")

    cars = "".join(
        f'<dynamicObstacle id="{oid}"><type>car</type><shape><rectangle><length>{length}'
        f"</length><width>{width}</width></rectangle></shape>" + state("initialState", 0, x0)
        + "<trajectory>" + "".join(state("state", t, x0) for t in range(1, 60))
        + "</trajectory></dynamicObstacle>" for oid, x0 in ((7, 10), (8, 40)))
    path.write_text(f'<?xml version="1.0"?><commonRoad commonRoadVersion="2020a" '
                    f'benchmarkID="LINE" timeStepSize="{dt}"><lanelet {lanelet_id}>'
                    f"<leftBound>{pts(lane / 2)}</leftBound><rightBound>{pts(-lane / 2)}"
                    f"</rightBound></lanelet>{cars}</commonRoad>")
    return path


def test_a_physical_scene_imports(tmp_path, capsys):
    out = tmp_path / "line.npz"
    assert main(["import-commonroad", str(_scene(tmp_path / "ok.xml")), "--out",
                 str(out)]) == 0
    assert out.is_file() and "1 lanes of 3.50 m" in capsys.readouterr().out


@pytest.mark.parametrize("change,expect", [
    ({"length": "-4.0"}, "obstacle 7 <rectangle><length> is -4 m; allowed [0.5, 30] m"),
    ({"width": "0"}, "obstacle 7 <rectangle><width> is 0 m; allowed [0.3, 5] m"),
    ({"length": "4500"}, "<length> is 4500 m; allowed [0.5, 30] m"),
    ({"dt": "100"}, "timeStepSize> must be a number in [0.01, 1] s, got '100'"),
    ({"dt": "0.0001"}, "must be a number in [0.01, 1] s"),
    ({"scale": 1000.0}, "are 0.001 times the speed of the recorded positions"),
    ({"speed": 36.0}, "are 3.6 times the speed of the recorded positions"),
    ({"speed": 250.0}, "<velocity> at time step 0 is 250 m/s; allowed [0, 70] m/s"),
    ({"lane": 0.8}, "lanelet 1 is 0.8 m wide; allowed [2, 6] m"),
    ({"lane": 3502.7}, "lanelet 1 is 3503 m wide; allowed [2, 6] m"),
    ({"lanelet_id": ""}, "a lanelet <lanelet> needs an integer id=\"...\" (got None)"),
    ({"lanelet_id": 'id="one"'}, "needs an integer id=\"...\" (got 'one')"),
])
def test_physically_wrong_scenes_are_refused_naming_the_element(tmp_path, capsys, change,
                                                                expect):
    out = tmp_path / "x.npz"
    assert main(["import-commonroad", str(_scene(tmp_path / "bad.xml", **change)), "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err, err
    assert not out.exists()


def test_a_gzip_bomb_is_refused_while_reading(tmp_path, monkeypatch, capsys):
    import gzip

    from smpc_gym.obstacles import commonroad_xml

    monkeypatch.setattr(commonroad_xml, "MAX_XML_BYTES", 1_000_000)
    bomb = tmp_path / "bomb.xml.gz"
    with gzip.open(bomb, "wb") as f:  # 50 kB on disk, 5 MB inflated
        f.write(b'<?xml version="1.0"?><commonRoad timeStepSize="0.1"><!--')
        f.write(b" " * 5_000_000)
        f.write(b"--></commonRoad>")
    assert bomb.stat().st_size < 100_000
    assert main(["import-commonroad", str(bomb), "--out", str(tmp_path / "x.npz")]) == 2
    assert "the XML is larger than 1,000,000 bytes (after decompression)" in \
        capsys.readouterr().err


def test_an_import_too_large_for_memory_is_refused_before_allocating(tmp_path, monkeypatch):
    from smpc_gym.obstacles import commonroad
    from smpc_gym.obstacles.commonroad_xml import CommonRoadError

    monkeypatch.setattr(commonroad, "MAX_RECORDING_BYTES", 1000)
    with pytest.raises(CommonRoadError, match=r"would take .* GB \(\d+ episodes x \d+ steps "
                                              r"x 2 vehicles\); at most 1e-06 GB"):
        commonroad.import_commonroad(_scene(tmp_path / "ok.xml"))


@pytest.mark.parametrize("cmd", ["import-commonroad", "record-traffic"])
def test_out_is_the_file_named_or_a_named_refusal(tmp_path, capsys, cmd):
    pytest.importorskip("highway_env") if cmd == "record-traffic" else None
    folder = tmp_path / "somedir"
    folder.mkdir()
    head = ["import-commonroad", str(_scene(tmp_path / "ok.xml"))] if cmd != "record-traffic" \
        else ["record-traffic", "--episodes", "1", "--duration", "0.2"]
    assert main([*head, "--out", str(folder)]) == 2
    assert f"{folder} is a folder; name the recording file inside it" in capsys.readouterr().err
    assert main([*head, "--out", str(tmp_path / "o.txt")]) == 2
    assert "a recording file name must end in .npz (got '.txt')" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.xml", "somedir"] or \
        sorted(p.name for p in tmp_path.iterdir()) == ["somedir"]
    assert main([*head, "--out", str(tmp_path / "r.npz")]) == 0
    assert f"-> {tmp_path / 'r.npz'} (" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".npz") == ["r.npz"]
    assert not list(tmp_path.glob(".*lock"))


def _recording_with(tmp_path, **change):
    from smpc_gym.obstacles.commonroad import import_commonroad

    rec = import_commonroad(_scene(tmp_path / "ok.xml"))
    for k, v in change.items():
        if k in rec.meta:
            rec.meta[k] = v
        else:
            v(rec)
    path = tmp_path / "r.npz"
    from smpc_gym.benchmark.store import save_npz_atomic
    from smpc_gym.obstacles.recording import QUANTUM, RECORDING_FORMAT, _pack

    save_npz_atomic(path, format_version=np.int64(RECORDING_FORMAT),
                    meta=np.array(json.dumps(rec.meta)), seeds=rec.seeds,
                    n_steps=rec.n_steps, pos=_pack(rec.pos, QUANTUM["pos"]),
                    vel=_pack(rec.vel, QUANTUM["vel"]), half=rec.half, active=rec.active)
    return path


@pytest.mark.parametrize("change,expect", [
    ({"half": lambda r: r.half.__setitem__((..., 0), -2.0)},
     "half sizes must be finite and >= 0"),
    ({"half": lambda r: r.half.__setitem__((..., 0), 0.0)},
     "a vehicle's half length is 0 m; allowed [0.25, 15] m"),
    ({"lane_width": 3502.7}, "meta lane_width is 3502.7; allowed [2, 6] m"),
    ({"dt": 100.0}, "meta dt is 100.0; allowed [0.001, 1] s"),
    ({"vel": lambda r: r.vel.__setitem__((..., 0), 100.0)},
     "a vehicle's speed is 100 m/s; allowed [0, 70] m/s"),
])
def test_recordings_are_validated_on_load(tmp_path, change, expect):
    from smpc_gym.obstacles.recording import TrafficRecording

    path = _recording_with(tmp_path, **change)
    with pytest.raises(ValueError, match=f"traffic recording {path}: .*"):
        TrafficRecording.load(path)
    with pytest.raises(ValueError) as err:
        TrafficRecording.load(path)
    assert expect in str(err.value)


def test_an_env_refuses_a_recording_with_negative_lengths(tmp_path):
    import gymnasium as gym

    path = _recording_with(tmp_path, half=lambda r: r.half.__setitem__((..., 0), -2.0))
    with pytest.raises(ValueError, match="half sizes must be finite and >= 0"):
        gym.make("smpc_gym/NGSIM-v0", recording=str(path)).reset(seed=0)


def test_an_object_array_in_a_recording_names_the_file(tmp_path):
    from smpc_gym.obstacles.recording import TrafficRecording

    path = tmp_path / "obj.npz"
    np.savez(path, format_version=np.int64(2), meta=np.array("{}"), seeds=np.array(
        [{"a": 1}], dtype=object), n_steps=np.zeros(1), pos=np.zeros(1), vel=np.zeros(1),
             half=np.zeros(1), active=np.zeros(1))
    with pytest.raises(ValueError, match=f"traffic recording {path}: .*allow_pickle"):
        TrafficRecording.load(path)


# --- malformed input: a named error, never a traceback --------------------------------------
@pytest.mark.parametrize("fps", ["-5", "0", "nan", "1e9"])
def test_render_fps_outside_its_range_is_a_usage_error(tmp_path, capsys, fps):
    with pytest.raises(SystemExit) as exit_:
        main(["render", str(tmp_path), "--scenario", "a", "--agent", "b", "--fps", fps])
    assert exit_.value.code == 2
    assert f"argument --fps: must be a number > 0 and <= 240, got '{fps}'" in \
        capsys.readouterr().err


def test_render_of_a_folder_with_a_corrupt_manifest_is_named(tmp_path, capsys):
    (tmp_path / "manifest.json").write_text("[1, 2")
    assert main(["render", str(tmp_path), "--scenario", "a", "--agent", "b"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'manifest.json'} is not a bench manifest" in err
    assert "Traceback" not in err


@pytest.fixture(scope="module")
def smpc_and_obs():
    import gymnasium as gym

    from smpc_gym.agents import SMPCAgent

    env = gym.make("smpc_gym/StaticObstacle-v0")
    obs, _ = env.reset(seed=0)
    return SMPCAgent(env), obs, env


@pytest.mark.parametrize("bad,expect", [
    ("zeros0", "observation batch must hold 1 to 4096 rows, got 0"),
    ("huge", "observation values must be within +-1e+06"),
    ("text", "observation must hold numbers (bool, int or float), got a list"),
    ("ragged", "observation must be numeric"),
])
def test_predict_refuses_bad_input_by_name(smpc_and_obs, bad, expect):
    agent, obs, _ = smpc_and_obs
    x = {"zeros0": np.zeros((0, obs.size)), "huge": np.full(obs.size, 1e30),
         "text": [str(v) for v in obs], "ragged": [list(obs), [1.0, 2.0]]}[bad]
    with pytest.raises(ValueError) as err:
        agent.predict(x)
    assert expect in str(err.value)


@pytest.mark.parametrize("starts", [[True] * 5, "x", [[True]]])
def test_predict_refuses_an_episode_start_that_does_not_fit_the_batch(smpc_and_obs, starts):
    agent, obs, _ = smpc_and_obs
    with pytest.raises(ValueError, match=r"episode_start must be None or one bool per "
                                         r"observation row \(1\)"):
        agent.predict(obs, episode_start=starts)


def test_predict_takes_a_list(smpc_and_obs):
    agent, obs, _ = smpc_and_obs
    action, _ = agent.predict(list(map(float, obs)))
    assert action.shape == (2,) and np.all(np.isfinite(action))


class _NaNPolicy:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.full(2, np.nan, np.float32), state


def test_the_safety_filter_replaces_a_non_finite_proposal_and_counts_it(smpc_and_obs):
    from smpc_gym.agents import SafetyFilterAgent

    _, obs, env = smpc_and_obs
    agent = SafetyFilterAgent(_NaNPolicy(), env)
    action, _ = agent.predict(obs)
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
    assert agent.filter_counts == {"non_finite": 1} and agent.intervention_rate == 1.0


def test_a_checkpoint_with_a_huge_network_is_refused_before_allocating(tmp_path):
    import shutil

    from smpc_gym.agents.weights import load_checkpoint

    src = Path(smpc_gym.__file__).parent / "data" / "checkpoints" / "ppo_Crosswind"
    for suffix in (".json", ".pt", ".npz"):
        shutil.copy(src.with_suffix(suffix), tmp_path / f"big{suffix}")
    meta = json.loads((tmp_path / "big.json").read_text())
    meta["policy"]["kwargs"]["net_arch"] = [200000, 200000]
    (tmp_path / "big.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"net_arch layer sizes must be integers in \[1, "
                                         r"4096\], got 200000"):
        load_checkpoint(tmp_path / "big")


def test_estimate_noise_refuses_any_folder_of_the_package(tmp_path, capsys):
    presets = Path(smpc_gym.__file__).parent / "presets"
    before = sorted(p.name for p in presets.iterdir())
    assert main(["estimate-noise", "--vehicle", "car", "--samples", "100", "--out",
                 str(presets)]) == 2
    assert "is inside the installed package" in capsys.readouterr().err
    assert sorted(p.name for p in presets.iterdir()) == before


def test_estimate_noise_and_study_folders_have_one_writer(tmp_path, capsys):
    out = tmp_path / "noise"
    with store.FolderLock(out, "estimate-noise"):
        assert main(["estimate-noise", "--vehicle", "car", "--samples", "100", "--out",
                     str(out)]) == 2
    assert "is in use by another estimate-noise run" in capsys.readouterr().err
    assert not list(out.glob("*.json"))
    with store.FileLock(tmp_path / "st" / "risk", "study"):
        assert main(["study", "risk", "--quick", "--out", str(tmp_path / "st")]) == 2
    assert "is in use by another study run" in capsys.readouterr().err


@pytest.mark.parametrize("content,expect", [("[1, 2]\n", "holds a list, not a mapping"),
                                            ("a: [\n", "is not YAML")])
def test_a_study_config_that_is_not_a_mapping_is_named(tmp_path, capsys, content, expect):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(content)
    assert main(["study", "risk", "--quick", "--config", str(cfg), "--out",
                 str(tmp_path / "st")]) == 2
    err = capsys.readouterr().err
    assert f"study: config {cfg} {expect}" in err and "Traceback" not in err


# --- names ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["odd\nname", "tab\there", "nul\x00", "cr\r"])
def test_a_name_with_a_control_character_is_refused_before_any_row(tmp_path, capsys, name):
    from smpc_gym.benchmark import load_suite, run_suite

    data = {**TINY, "scenarios": [{name: TINY["scenarios"][0]["Short"]}]}
    path = tmp_path / "odd.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "o"
    assert main(["bench", str(path), "--out", str(out)]) == 2
    assert f"scenario name {name!r} holds a control character" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError, match="holds a control character"):
        run_suite(load_suite(path), out, progress=False)
    assert not out.exists()


@pytest.mark.parametrize("content,expect", [
    (b"name: x\nscenarios: 5\n", "'scenarios' must be a list, got 5"),
    (b"\x00\xff", "is not a text file"),
    (b"[1, 2]", "expected a mapping, got list"),
])
def test_a_malformed_suite_file_is_named(tmp_path, capsys, content, expect):
    suite = tmp_path / "s.yaml"
    suite.write_bytes(content)
    assert main(["bench", str(suite), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bench: " in err and expect in err and "Traceback" not in err


def test_plot_of_a_binary_results_file_is_named(tmp_path, capsys):
    (tmp_path / "episodes.csv").write_bytes(b"\xff\xfe\x00")
    assert main(["plot", str(tmp_path)]) == 2
    assert f"plot: {tmp_path} holds a results file that is not text" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["demo", "--seeds", "1"],
    ["bench", "--agents", "lane_keeping", "--envs", "StaticObstacle", "--episodes", "1"],
    ["estimate-noise", "--vehicle", "car", "--samples", "100"],
    ["study", "risk", "--quick"],
])
def test_an_out_that_is_a_file_is_named_before_any_work(tmp_path, capsys, argv):
    out = tmp_path / "afile"
    out.write_text("a user's file")
    assert main([*argv, "--out", str(out)]) == 2
    assert f"{out} is a file, not a folder" in capsys.readouterr().err
    assert out.read_text() == "a user's file"


def test_a_recording_file_has_one_writer(tmp_path, capsys):
    out = tmp_path / "r.npz"
    with store.FileLock(out, "import-commonroad"):
        assert main(["import-commonroad", str(_scene(tmp_path / "ok.xml")), "--out",
                     str(out)]) == 2
    assert f"{tmp_path} is in use by another import-commonroad run" in capsys.readouterr().err
    assert not out.exists()


def test_a_study_folder_belongs_to_one_study(tmp_path, fake_tune):
    out = tmp_path / "tu"
    fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 1, 512, out, log=lambda m: None)
    with pytest.raises(ValueError, match=f"{out} holds another study \\(algo: 'ppo' there, "
                                         "'sac' here"):
        fake_tune.tune("sac", "smpc_gym/StaticObstacle-v0", 1, 512, out, log=lambda m: None)
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("a user's file")
    with pytest.raises(ValueError, match="holds files tune did not write \\(thesis.tex\\)"):
        fake_tune.tune("ppo", "smpc_gym/StaticObstacle-v0", 1, 512, other, log=lambda m: None)


def test_the_reliability_table_lists_every_fault_test():
    """docs/reliability.md is the record of these faults: each test here has its row."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "reliability.md").read_text()
    names = [n for n, f in globals().items() if n.startswith("test_") and callable(f)
             and n != "test_the_reliability_table_lists_every_fault_test"]
    missing = [n for n in names if f"`{n}`" not in doc]
    assert not missing, f"docs/reliability.md lacks rows for {missing}"


def test_train_into_a_folder_of_other_files_is_refused(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "myproj"
    out.mkdir()
    (out / "final.txt").write_text("a user's file")
    assert main(["train", "--algo", "ppo", "--env", "StaticObstacle", "--timesteps", "64",
                 "--n-envs", "1", "--out", str(out), "--no-progress"]) == 2
    assert f"{out} is not a training run folder and holds files smpc-gym did not write " \
           "(final.txt)" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["final.txt"]


def test_plot_of_a_folder_with_a_corrupt_manifest_is_named(started_bench, capsys):
    (started_bench / "manifest.json").write_text("{ not json")
    assert main(["plot", str(started_bench)]) == 2
    err = capsys.readouterr().err
    assert f"plot: {started_bench / 'manifest.json'} is not valid JSON" in err


@pytest.mark.parametrize("change,expect", [
    ({"observation_shape": [100_000_000]}, "observation_shape must be positive integers"),
    ({"observation_shape": "161"}, "observation_shape must be positive integers"),
    ({"action_low": [float("nan"), -1.0]}, "action_low / action_high must be finite"),
    ({"kwargs": [1]}, "policy kwargs must be a mapping"),
    ({"kwargs": {"net_arch": [64, -1]}}, "net_arch layer sizes must be integers in [1, 4096]"),
    ({"kwargs": {"net_arch": {"pi": [4096] * 8, "vf": [4096] * 8}}}, "at most 50,000,000"),
])
def test_a_checkpoint_policy_of_impossible_sizes_is_refused(tmp_path, change, expect):
    import shutil

    from smpc_gym.agents.weights import load_checkpoint

    src = Path(smpc_gym.__file__).parent / "data" / "checkpoints" / "ppo_Crosswind"
    for suffix in (".json", ".pt", ".npz"):
        shutil.copy(src.with_suffix(suffix), tmp_path / f"c{suffix}")
    meta = json.loads((tmp_path / "c.json").read_text())
    meta["policy"].update(change)
    (tmp_path / "c.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError) as err:
        load_checkpoint(tmp_path / "c")
    assert expect in str(err.value) and "c.json" in str(err.value)


def test_a_scene_of_too_many_elements_is_refused_while_reading(tmp_path, monkeypatch, capsys):
    import gzip

    from smpc_gym.obstacles import commonroad_xml

    monkeypatch.setattr(commonroad_xml, "MAX_ELEMENTS", 10_000)
    many = tmp_path / "many.xml.gz"
    with gzip.open(many, "wb") as f:  # small on disk and in bytes, but 50,000 elements
        f.write(b'<?xml version="1.0"?><commonRoad timeStepSize="0.1">' + b"<a/>" * 50_000
                + b"</commonRoad>")
    assert main(["import-commonroad", str(many), "--out", str(tmp_path / "x.npz")]) == 2
    assert "more than 10,000 XML elements" in capsys.readouterr().err


@pytest.mark.parametrize("doctype,expect", [
    ('<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>', "external entity"),
    ('<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">' + "".join(
        f'<!ENTITY {c} "{("&" + p + ";") * 10}">' for p, c in zip("abcdefg", "bcdefgh",
                                                                   strict=True)) + "]>",
     "amplification"),
])
def test_external_entities_and_entity_expansion_are_refused(tmp_path, capsys, doctype, expect):
    body = '<lanelet id="&x;"/>' if "SYSTEM" in doctype else "<x>&h;</x>"
    f = tmp_path / "evil.xml"
    f.write_text(f'<?xml version="1.0"?>{doctype}<commonRoad timeStepSize="0.1">{body}'
                 "</commonRoad>")
    assert main(["import-commonroad", str(f), "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert "not an XML file" in err and expect in err and "root:" not in err


def test_fresh_never_deletes_outside_its_folder_whatever_written_txt_says(started_bench,
                                                                          tmp_path, suite_file):
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "data.csv").write_text("keep")
    (started_bench / "linked").symlink_to(elsewhere)
    with (started_bench / "written.txt").open("a") as f:
        f.write(f"../outside.txt\n{outside}\nlinked/data.csv\n/etc/hostname\n")
    from smpc_gym.benchmark.store import remove_written

    gone = remove_written(started_bench)
    assert outside.read_text() == "keep" and (elsewhere / "data.csv").read_text() == "keep"
    assert "episodes.csv" in gone and not any(".." in g or g.startswith("/") for g in gone)
