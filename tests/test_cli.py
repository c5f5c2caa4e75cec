"""The command line explains itself: defaults and a help line for every option, --version,
python -m smpc_gym, names in any spelling, a rerun that says what it reused, --fresh, empty
--agents / --envs refused, progress for multi-seed training."""

import argparse
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from smpc_gym import __version__
from smpc_gym.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
TINY = {"name": "tiny", "scenarios": [{"Short": {"id": "smpc_gym/StaticObstacle-v0",
                                                 "kwargs": {"max_episode_steps": 5}}}],
        "agents": ["lane_keeping"], "seeds": [1, 2]}


def _subparsers():
    ap = build_parser()
    act = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return act.choices


def test_every_option_has_help_and_every_help_shows_defaults():
    subs = _subparsers()
    assert set(subs) >= {"bench", "train", "study", "plot", "demo", "record-traffic",
                         "estimate-noise"}
    for name, sp in subs.items():
        text = sp.format_help()
        for a in sp._actions:
            if isinstance(a, argparse._HelpAction):
                continue
            assert a.help and a.help.strip(), (name, a.dest)
            if a.default is not None and a.default is not argparse.SUPPRESS:
                assert f"(default: {a.default})" in " ".join(text.split()), (name, a.dest)


def test_version_and_python_dash_m():
    out = subprocess.run([sys.executable, "-m", "smpc_gym", "--version"], capture_output=True,
                         text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""},
                         check=True)
    assert out.stdout.strip() == f"smpc-gym {__version__}"


def test_rerun_says_what_it_reused_and_fresh_starts_over(tmp_path, capsys):
    suite = tmp_path / "tiny.yaml"
    suite.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "out"
    assert main(["bench", str(suite), "--out", str(out)]) == 0
    first = capsys.readouterr()
    assert "0 reused, 2 run in" in first.out
    assert main(["bench", str(suite), "--out", str(out)]) == 0
    again = capsys.readouterr()
    assert f"2 of 2 episodes already in {out}; nothing to run; --fresh to start over" in again.err
    assert "2 reused, none run" in again.out
    (out / "trajectories" / "stale.npz").write_bytes(b"x")
    assert main(["bench", str(suite), "--out", str(out), "--fresh"]) == 0
    fresh = capsys.readouterr()
    assert "already in" not in fresh.err and "0 reused, 2 run in" in fresh.out
    assert (out / "trajectories" / "stale.npz").exists()  # not written by the tool: kept
    assert len((out / "episodes.csv").read_text().splitlines()) == 3


@pytest.mark.parametrize("flag", ["--agents", "--envs"])
def test_empty_agents_or_envs_are_refused(flag, tmp_path, capsys):
    assert main(["bench", flag, "", "--out", str(tmp_path)]) == 2
    assert f"{flag} is empty" in capsys.readouterr().err
    assert not (tmp_path / "episodes.csv").exists()


def test_suite_name_records_the_overrides(tmp_path, capsys):
    assert main(["bench", "--agents", "LANE_KEEPING", "--envs", "staticobstacle",
                 "--episodes", "1", "--out", str(tmp_path / "o")]) == 0
    assert "suite 'default[agents=lane_keeping; envs=StaticObstacle; episodes=1]'" in \
        capsys.readouterr().err


def test_train_takes_any_spelling_of_the_env(monkeypatch, capsys):
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents import training

    seen = {}

    class Fake:
        def __init__(self, algo, env_id, **kw):
            seen.update(algo=algo, env_id=env_id, **kw)
            self.out = kw["out"]

        def run(self):
            return {"return": 1.0, "return_std": 0.0, "cost": 0.0, "collision_rate": 0.0,
                    "steps_per_s": 1.0}

    monkeypatch.setattr(training, "TrainingRun", Fake)
    assert main(["train", "--algo", "ppo", "--env", "crosswind_BUS"]) == 0
    assert seen["env_id"] == "smpc_gym/Crosswind-v1" and seen["env_kwargs"] == {"vehicle": "bus"}
    assert seen["out"] == "runs/ppo_Crosswind_bus_s0"
    assert main(["train", "--algo", "ppo", "--env", "Crosswnd"]) == 2
    assert "unknown scenario 'Crosswnd'" in capsys.readouterr().err


def test_train_passes_extend_to_every_seed_of_a_multi_seed_run(monkeypatch):
    """`train --seeds 0,1 --extend` continues each seed's run (the flag reached only the
    single-seed form)."""
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents import training

    seen = {}
    monkeypatch.setattr(training, "train_many", lambda *a, **kw: seen.update(kw))
    assert main(["train", "--algo", "ppo", "--env", "Crosswind", "--seeds", "0,1",
                 "--timesteps", "4096", "--extend"]) == 0
    assert seen["extend"] is True and seen["timesteps"] == 4096
    assert main(["train", "--algo", "ppo", "--env", "Crosswind", "--seeds", "0,1"]) == 0
    assert seen["extend"] is False


def test_multi_seed_training_shows_progress(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import train_many

    hp = tmp_path / "ppo.yaml"
    hp.write_text(yaml.safe_dump({"default": {
        "n_timesteps": 512, "policy": "MlpPolicy", "n_envs": 2, "n_steps": 128,
        "batch_size": 128, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[16])"}}))
    train_many("ppo", "smpc_gym/StaticObstacle-v0", [0, 1], tmp_path / "c", workers=2,
               references=False, hyperparams=hp, eval_freq=256, eval_seeds=(1,),
               poll_s=0.2)
    err = capsys.readouterr().err
    assert "train ppo StaticObstacle x2 seeds" in err and "1.02k/1.02k" in err
    assert "seed 0: return" in err and "seed 1: return" in err


def test_demo_uses_p_0_9_and_prints_its_table_once(tmp_path, capsys):
    assert main(["demo", "--seeds", "1", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert text.count("| scenario | agent |") == 1
    assert text.count("| StaticObstacle | smpc_p0.9 |") == 1 and "p0.95" not in text
    assert (tmp_path / "demo_Crosswind.png").stat().st_size > 5000


def test_every_command_of_the_parser_has_one_handler(capsys):
    """`smpc_gym.cli.COMMANDS` runs exactly the parser's commands: a command added to one and
    not the other fails here, not at a user's first call."""
    import re

    from smpc_gym.cli import COMMANDS

    text = build_parser().format_help()
    listed = set(re.findall(r"^    (\S+)", text.split("positional arguments:")[1], re.M))
    assert listed == set(COMMANDS)
    for name in COMMANDS:  # each one parses as a command
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args([name, "--help"])
        assert exc.value.code == 0
    capsys.readouterr()
