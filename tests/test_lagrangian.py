"""PPO-Lagrangian: the multiplier rises while the episode cost exceeds the budget and falls
below it; a larger multiplier trains a policy of lower cost; the multiplier survives a resume."""

import json

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from smpc_gym.agents.lagrangian import (  # noqa: E402
    LagrangianSettings,
    PIDLagrangian,
    multiplier_callback,
    wrap_cost_penalty,
)
from smpc_gym.agents.rl import EpisodeCost  # noqa: E402
from smpc_gym.agents.training import TrainingRun  # noqa: E402

HORIZON = 10


class PushEnv(gym.Env):
    """A tiny constrained problem: reward -(a - 0.8)^2 per step, cost 1 when a > 0 (10 steps).
    The unconstrained optimum is a = 0.8 (cost 10 per episode); a multiplier above 0.64 moves
    the optimum to a <= 0 (the reward is smooth inside the action box, so the gradient never
    vanishes at a clipped action)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        a = float(np.clip(action[0], -1, 1))
        self.t += 1
        return (np.zeros(1, np.float32), -(a - 0.8) ** 2, False, self.t >= HORIZON,
                {"cost": float(a > 0)})


def _train(settings: LagrangianSettings, steps: int = 8192, seed: int = 0):
    venv = make_vec_env(lambda: EpisodeCost(PushEnv()), n_envs=4, seed=seed,
                        monitor_kwargs={"info_keywords": ("episode_cost",)})
    venv = wrap_cost_penalty(venv)
    mult = PIDLagrangian(settings)
    lambdas, costs = [], []
    orig = mult.update

    def update(jc):
        costs.append(jc)
        lambdas.append(orig(jc))
        return lambdas[-1]

    mult.update = update
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=10, learning_rate=1e-2,
                seed=seed, device="cpu", policy_kwargs={"net_arch": [16]})
    model.learn(steps, callback=multiplier_callback(mult, venv))
    acts = model.predict(np.zeros((200, 1), np.float32), deterministic=False)[0]
    return np.array(lambdas), np.array(costs), float(np.mean(acts > 0) * HORIZON)


def test_the_multiplier_update_rises_over_the_budget_and_falls_under_it():
    m = PIDLagrangian(LagrangianSettings(cost_budget=2.0, k_i=0.1))
    ups = [m.update(6.0) for _ in range(5)]
    assert np.all(np.diff(ups) > 0) and ups[-1] == pytest.approx(0.1 * 4 * 5)
    downs = [m.update(0.0) for _ in range(20)]
    assert np.all(np.diff(downs) <= 0) and downs[-1] == 0.0  # projected onto lambda >= 0
    pid = PIDLagrangian(LagrangianSettings(cost_budget=2.0, k_i=0.1, k_p=0.5, k_d=1.0))
    pid.update(2.0)
    assert pid.update(4.0) == pytest.approx(0.5 * 2 + 0.1 * 2 + 1.0 * 2)  # P + I + D
    with pytest.raises(ValueError, match="k_i must be a finite number >= 0"):
        LagrangianSettings(k_i=-1.0)


def test_training_raises_lambda_over_budget_and_the_cost_falls():
    lam, cost, final_cost = _train(LagrangianSettings(cost_budget=1.0, k_i=0.1))
    assert lam.size > 10
    early = cost[:3].mean()
    assert early > 1.0  # the random start pushes a > 0 half the time
    assert lam.max() > 1.0  # it rose while the cost was over the budget ...
    assert final_cost < 0.5 * early  # ... and the trained policy's cost came down
    free_lam, _, free_cost = _train(LagrangianSettings(cost_budget=1.0, k_i=0.0))
    assert np.all(free_lam == 0.0) and free_cost > 8.0  # unconstrained: a near 0.8


def test_lambda_falls_when_the_cost_is_under_the_budget():
    lam, cost, _ = _train(LagrangianSettings(cost_budget=20.0, k_i=0.05, lambda_init=3.0),
                          steps=2048)
    assert np.all(cost < 20.0)
    assert lam[0] < 3.0 and np.all(np.diff(lam) <= 0) and lam[-1] == 0.0


def test_a_larger_fixed_multiplier_trains_a_lower_cost_policy():
    costs = [_train(LagrangianSettings(k_i=0.0, lambda_init=lam, lambda_max=10.0))[2]
             for lam in (0.0, 1.5, 5.0)]  # above 0.64 a <= 0 is the optimum
    assert costs[0] > costs[1] >= costs[2] and costs[0] - costs[2] > 8.0, costs


def test_training_run_ppo_lag_checkpoints_and_resumes_its_multiplier(tmp_path):
    hp = {"default": {"n_timesteps": 2048, "policy": "MlpPolicy", "n_envs": 2,
                      "n_steps": 256, "batch_size": 256, "n_epochs": 2,
                      "lagrangian": "dict(cost_budget=0.0, k_i=0.5)"}}
    path = tmp_path / "ppo_lag.yaml"
    path.write_text(yaml.safe_dump(hp))
    kw = dict(out=tmp_path / "run", eval_freq=1024, eval_seeds=(1,), hyperparams=path,
              progress=False)
    TrainingRun("ppo_lag", "smpc_gym/StaticObstacle-v0", timesteps=1024, **kw).run()
    meta = json.loads((tmp_path / "run" / "checkpoint" / "model.json").read_text())
    first = meta["lagrangian"]
    assert first["updates"] >= 1 and first["value"] > 0.0  # the untrained policy violates
    TrainingRun("ppo_lag", "smpc_gym/StaticObstacle-v0", timesteps=2048, extend=True,
                **kw).run()
    second = json.loads((tmp_path / "run" / "checkpoint" / "model.json").read_text())
    # resumed, not restarted: the update count and the integral went on from the checkpoint
    assert second["lagrangian"]["updates"] == 2 * first["updates"]
    assert second["lagrangian"]["integral"] >= first["integral"]
    with pytest.raises(ValueError, match="cost_budget is for algo 'ppo_lag'"):
        TrainingRun("ppo", "smpc_gym/StaticObstacle-v0", cost_budget=1.0)
