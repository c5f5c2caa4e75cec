"""Inputs are validated where they enter: CLI numbers, mismatch files, agent settings,
observations, env options; nothing writes into the package or the docs by default."""

import json

import numpy as np
import pytest

import smpc_gym  # noqa: F401
from smpc_gym.cli import main
from smpc_gym.vehicle.noise import DATA_DIR, MismatchNoise


@pytest.mark.parametrize("argv,message", [
    (["estimate-noise", "--samples", "0"], "argument --samples: must be an integer >= 100, "
                                           "got '0'"),
    (["estimate-noise", "--dt", "nan"], "argument --dt: must be a number > 0 and <= 1"),
    (["record-traffic", "--duration", "-5"], "argument --duration: must be a number > 0, "
                                             "got '-5'"),
    (["record-traffic", "--dt", "0"], "argument --dt: must be a number > 0"),
    (["train", "--algo", "ppo", "--env", "x", "--timesteps", "0"],
     "argument --timesteps: must be an integer >= 1, got '0'"),
    (["train", "--algo", "ppo", "--env", "x", "--timesteps", "-5"], "got '-5'"),
    (["train", "--algo", "ppo", "--env", "x", "--n-envs", "0"], "argument --n-envs"),
    (["train", "--algo", "ppo", "--env", "x", "--eval-freq", "0"], "argument --eval-freq"),
    (["bench", "--workers", "0"], "argument --workers: must be an integer >= 1"),
    (["bench", "--episodes", "0"], "argument --episodes"),
    (["bench", "--episode-timeout", "-1"], "argument --episode-timeout: must be a number > 0"),
])
def test_cli_numbers_are_range_checked(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_training_budget_zero_is_refused_not_replaced_by_the_preset():
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import TrainingRun

    for kw in ({"timesteps": 0}, {"n_envs": 0}, {"eval_freq": 0}, {"timesteps": -5}):
        with pytest.raises(ValueError, match=f"{next(iter(kw))} must be an integer >= 1"):
            TrainingRun("ppo", "smpc_gym/Crosswind-v0", **kw)


def test_estimate_noise_writes_under_out_and_never_into_the_package(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shipped = {f.name: f.read_bytes() for f in DATA_DIR.glob("mismatch_*.json")}
    assert main(["estimate-noise", "--vehicle", "car", "--samples", "200"]) == 0
    assert (tmp_path / "out" / "noise" / "mismatch_car_dt0.05.json").is_file()
    assert main(["estimate-noise", "--vehicle", "car", "--samples", "200",
                 "--out", str(DATA_DIR)]) == 2
    assert {f.name: f.read_bytes() for f in DATA_DIR.glob("mismatch_*.json")} == shipped


def test_study_writes_under_out_by_default(monkeypatch, tmp_path):
    import smpc_gym.studies as studies

    seen = {}

    class Result:
        claims = {}

    def fake(name, out, quick=False, config=None):
        seen["out"] = out
        return Result()

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(studies, "run_study", fake)
    assert main(["study", "risk", "--quick"]) == 0
    assert seen["out"] == "out/studies"


@pytest.mark.parametrize("change,message", [
    (lambda d: d["sigma_w"][0].__setitem__(0, float("nan")), "must be finite"),
    (lambda d: d["sigma_w"][0].__setitem__(0, -1.0), "positive semidefinite"),
    (lambda d: d["sigma_w"][0].__setitem__(1, 1.0), "symmetric"),
])
def test_mismatch_file_with_bad_sigma_is_refused_naming_it(change, message):
    d = json.loads((DATA_DIR / "mismatch_car_dt0.05.json").read_text())
    change(d)
    with pytest.raises(ValueError, match=f"bad.json: not a mismatch-noise file.*{message}"):
        MismatchNoise.from_json(json.dumps(d), "bad.json")
    np.testing.assert_equal(len(d["mu"]), 6)
