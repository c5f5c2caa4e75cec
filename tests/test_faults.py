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
