"""The input-rate action (envs.wrappers.InputRateAction): its physics (every action moves the
applied input by exactly action x rate limit x dt, 0 holds it), the reward untouched, the
agent applying the same conversion outside the wrapper, and the checkpoint round trip."""

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
import yaml

import smpc_gym  # noqa: F401
from smpc_gym.envs.wrappers import (
    AX_OBS,
    DELTA_OBS,
    InputRateAction,
    InputRates,
    rate_to_command,
)
from smpc_gym.vehicle.params import VehicleParams

ENV = "smpc_gym/Crosswind-v0"


def test_rate_action_moves_the_applied_input_by_the_rate_limit():
    env = InputRateAction(gym.make(ENV))
    p = env.unwrapped.config.params
    dt = env.unwrapped.config.dt
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):  # random rates pulled back towards straight keep the car on the road
        a = np.clip(rng.uniform(-1.0, 1.0, 2) - [30.0 * obs[DELTA_OBS], obs[AX_OBS]], -1, 1)
        new, _, term, _, _ = env.step(a)
        assert not term
        # the car's limits (vehicle/params.py): 0.6 rad/s steering, 5 m/s^3 jerk
        np.testing.assert_allclose(new[DELTA_OBS] - obs[DELTA_OBS], a[0] * 0.6 * dt, atol=2e-6)
        np.testing.assert_allclose(new[AX_OBS] - obs[AX_OBS], a[1] * 5.0 * dt, atol=2e-6)
        assert abs(new[DELTA_OBS]) <= p.delta_max + 1e-6
        obs = new
    held = obs
    for _ in range(10):
        obs, *_ = env.step(np.zeros(2))
    assert obs[DELTA_OBS] == held[DELTA_OBS] and obs[AX_OBS] == held[AX_OBS]
    # saturates at the input limits, not beyond
    near = obs.copy()
    near[DELTA_OBS], near[AX_OBS] = p.delta_max - 0.01, p.a_min + 0.1
    np.testing.assert_allclose(rate_to_command(near, np.array([1.0, -1.0]), env.rates),
                               [1.0, -1.0])


def test_rate_action_keeps_the_plant_and_reward():
    """The same physical inputs, computed by hand from the rate, given to the raw env give
    the same observations and rewards."""
    wrapped, raw = InputRateAction(gym.make(ENV)), gym.make(ENV)
    o1, _ = wrapped.reset(seed=5)
    o2, _ = raw.reset(seed=5)
    rng = np.random.default_rng(1)
    delta, ax = float(o2[DELTA_OBS]), float(o2[AX_OBS])
    for _ in range(60):
        a = np.clip(rng.uniform(-1.0, 1.0, 2) - [30.0 * o2[DELTA_OBS], o2[AX_OBS]], -1, 1)
        delta = float(np.clip(delta + a[0] * 0.6 * 0.05, -0.4, 0.4))
        ax = float(np.clip(ax + a[1] * 5.0 * 0.05, -6.0, 2.0))
        cmd = np.array([delta / 0.4, ax / 2.0 if ax >= 0 else ax / 6.0])
        o1, r1, t1, _, _ = wrapped.step(a)
        o2, r2, t2, _, _ = raw.step(cmd)
        np.testing.assert_allclose(o1, o2, atol=1e-5)
        assert r1 == pytest.approx(r2, abs=1e-6) and t1 == t2  # float32 commands
        if t1:
            break


def test_input_rates_of_another_vehicle_and_bad_metadata():
    bus = InputRates.of_env(gym.make(ENV, vehicle="bus"))
    assert (bus.delta_max, bus.delta_rate_max, bus.a_min) == (0.5, 0.3, -4.0)
    with pytest.raises(ValueError, match="keys .*'a_max'.*got"):
        InputRates.from_dict({"delta_max": 0.4})
    with pytest.raises(RuntimeError, match="reset"):
        InputRateAction(gym.make(ENV)).step(np.zeros(2))
    with pytest.raises(ValueError, match="observation's bounds .*a_min -12"):
        InputRates.of_env(gym.make(ENV, vehicle=VehicleParams(a_min=-12.0)))
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():  # "different from the unwrapped version": intended
        warnings.simplefilter("ignore")
        check_env(InputRateAction(gym.make(ENV)), skip_render_check=True)


def test_unknown_env_wrapper_is_refused(tmp_path):
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import TrainingRun

    path = tmp_path / "sac.yaml"
    path.write_text(yaml.safe_dump({"default": {"n_timesteps": 100, "policy": "MlpPolicy",
                                                "env_wrapper": "gymnasium.wrappers.ClipAction"}}))
    with pytest.raises(ValueError, match="env_wrapper 'gymnasium.wrappers.ClipAction' is not "
                                         "supported; allowed: .*InputRateAction"):
        TrainingRun("sac", ENV, hyperparams=path, out=tmp_path / "run", progress=False)


def test_rate_policy_checkpoint_round_trip(tmp_path):
    """A SAC trained on rate actions: the loaded agent returns env commands equal to the
    wrapper's conversion of the policy's rate, with the loading env's limits."""
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents import SafetyFilterAgent
    from smpc_gym.agents.rl import load_rl_agent
    from smpc_gym.agents.training import TrainingRun

    hp = {"default": {"n_timesteps": 600, "policy": "MlpPolicy", "n_envs": 2,
                      "learning_starts": 200, "batch_size": 64, "train_freq": 4,
                      "gradient_steps": 1, "buffer_size": 2000,
                      "env_wrapper": "smpc_gym.envs.wrappers.InputRateAction",
                      "normalize": "dict(norm_obs=True, norm_reward=False)",
                      "policy_kwargs": "dict(net_arch=[32, 32])"}}
    path = tmp_path / "sac.yaml"
    path.write_text(yaml.safe_dump(hp))
    TrainingRun("sac", ENV, timesteps=600, out=tmp_path / "run", eval_freq=600,
                eval_seeds=(1,), hyperparams=path, progress=False).run()
    agent = load_rl_agent(tmp_path / "run" / "final", env_id=ENV)
    assert agent.input_rates == InputRates(0.4, 0.6, -6.0, 2.0, 5.0, 0.05)
    env = gym.make(ENV)
    obs, _ = env.reset(seed=2)
    for _ in range(8):  # drive to a state with a non-zero input
        obs, *_ = env.step(np.array([0.05, 0.4]))
    assert obs[DELTA_OBS] != 0.0 and obs[AX_OBS] > 0.0
    cmd, _ = agent.predict(obs)
    rate, _ = agent.model.predict(agent.normalize(obs), deterministic=True)
    # the command is the last input moved by rate x limit x dt, in the env's normalisation
    np.testing.assert_allclose(cmd[0] * 0.4, obs[DELTA_OBS] + rate[0] * 0.6 * 0.05, atol=1e-6)
    ax = obs[AX_OBS] + rate[1] * 5.0 * 0.05
    np.testing.assert_allclose(cmd[1], ax / 2.0 if ax >= 0 else ax / 6.0, atol=1e-6)
    # batched observations convert row by row
    batch, _ = agent.predict(np.stack([obs, obs]))
    np.testing.assert_allclose(batch, np.stack([cmd, cmd]), atol=1e-6)
    bus = gym.make(ENV, vehicle="bus")
    on_bus = load_rl_agent(tmp_path / "run" / "final", env=bus)
    assert on_bus.input_rates.delta_rate_max == 0.3 and on_bus.input_rates.delta_max == 0.5
    # the safety filter binds a policy loaded without an env to its own env's limits
    filtered = SafetyFilterAgent(load_rl_agent(tmp_path / "run" / "final"), bus)
    assert filtered.policy.input_rates == InputRates.of_env(bus)
    # a checkpoint that names the wrapper but lost its rates is refused
    meta = json.loads((tmp_path / "run" / "final.json").read_text())
    del meta["input_rates"]
    (tmp_path / "run" / "final.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="trained on input rates .* no 'input_rates'"):
        load_rl_agent(tmp_path / "run" / "final")
