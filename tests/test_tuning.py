"""The Optuna search (`smpc-gym tune`): trials sample the declared space, the study resumes
from its journal to the requested count, and best.yaml is the best trial's full entry."""

import json

import pytest
import yaml

pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")

from smpc_gym.agents.tuning import tune  # noqa: E402

ENV = "smpc_gym/StaticObstacle-v0"


def test_search_samples_the_space_resumes_and_reports_its_best_trial(tmp_path):
    out = tmp_path / "study"
    first = tune("ppo", ENV, trials=2, timesteps=2048, out=out)
    assert first["trials"] == 2
    again = tune("ppo", ENV, trials=3, timesteps=2048, out=out)  # one more, not three
    assert again["trials"] == 3 and sorted(p.name for p in out.glob("trial_*")) == [
        "trial_000", "trial_001", "trial_002"]
    entries = [yaml.safe_load((out / f"trial_{k:03d}" / "hyperparams.yaml").read_text())[ENV]
               for k in range(3)]
    for e in entries:  # sampled inside the declared space, on top of the preset
        assert 1e-4 <= e["learning_rate"] <= 1e-3 and e["n_epochs"] in (5, 10, 20)
        # 2048 rounded up to 8 envs x 512 steps, the largest update any trial samples
        assert e["n_timesteps"] == 4096 and e["policy"] == "MlpPolicy"
    assert len({e["learning_rate"] for e in entries}) == 3
    best = json.loads((out / "best.json").read_text())
    values = []
    for k in range(3):
        rows = (out / f"trial_{k:03d}" / "curve.csv").read_text().splitlines()[1:]
        rets = [float(r.split(",")[2]) for r in rows][-3:]
        values.append(sum(rets) / len(rets))  # the objective: mean of the last 3 evaluations
    assert best["best_trial"] == max(range(3), key=values.__getitem__)
    assert best["best_value"] == pytest.approx(max(values))
    assert yaml.safe_load((out / "best.yaml").read_text())[ENV] == entries[best["best_trial"]]
    table = (out / "trials.md").read_text().splitlines()
    assert len(table) == 2 + 3 and all("complete" in r for r in table[2:])


def test_sac_space_reaches_sb3_sac():
    """SAC choices build an SB3 SAC whose entropy target, exploration noise and network are the
    sampled ones (a key SB3 does not know would fail here too)."""
    import gymnasium as gym
    import optuna
    from stable_baselines3 import SAC

    from smpc_gym.agents.rl import load_hyperparams, split_hyperparams
    from smpc_gym.agents.tuning import sample_sac

    env = gym.make("smpc_gym/Crosswind-v0")
    for target, sde in (("auto", False), ("-4", True), ("-8", False)):
        hp = sample_sac(optuna.trial.FixedTrial({
            "target_entropy": target, "learning_rate": 3e-4, "batch_size": 128, "gamma": 0.98,
            "tau": 0.005, "ent_coef": "auto", "use_sde": sde, "width": 64,
            "log_std_init": -1.0}))
        entry = {**load_hyperparams("sac", "smpc_gym/Crosswind-v0"), **hp}
        kwargs = split_hyperparams(entry)[0]
        policy = kwargs.pop("policy")
        model = SAC(policy, env, device="cpu", **{**kwargs, "buffer_size": 1000})
        assert model.use_sde is sde and model.actor.use_sde is sde
        assert model.target_entropy == (-2.0 if target == "auto" else float(target))
        assert model.policy_kwargs["net_arch"] == [64, 64]
