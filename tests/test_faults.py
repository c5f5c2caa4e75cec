"""Faults a hostile user tries, each with its named outcome (docs/reliability.md lists them):
destructive options that lock first and delete only the tool's own files, exclusive output
folders, --out taken literally, physically wrong imports refused, malformed input answered
by a one-line error instead of a traceback."""

from __future__ import annotations

from pathlib import Path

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


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".lock"}


# --- bench --fresh --------------------------------------------------------------------------
def test_fresh_on_a_folder_in_use_deletes_nothing(tmp_path, suite_file, capsys):
    out = tmp_path / "b4"
    assert main(["bench", str(suite_file), "--out", str(out)]) == 0
    before = _files(out)
    with ResultsFolder(out, COLUMNS):  # a run in progress holds the folder
        assert main(["bench", str(suite_file), "--out", str(out), "--fresh"]) == 2
    err = capsys.readouterr().err
    assert f"{out} is in use by another bench run (pid " in err and "Traceback" not in err
    assert _files(out) == before  # rows, manifest and trajectories all still there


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


def test_fresh_deletes_only_what_the_bench_wrote(tmp_path, suite_file, capsys):
    out = tmp_path / "b"
    assert main(["bench", str(suite_file), "--out", str(out)]) == 0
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


def test_a_corrupt_manifest_is_a_named_error(tmp_path, suite_file, capsys):
    out = tmp_path / "b"
    assert main(["bench", str(suite_file), "--out", str(out)]) == 0
    (out / "manifest.json").write_text("{ not json")
    capsys.readouterr()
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
