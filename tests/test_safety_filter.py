"""The SMPC as a predictive safety filter: unsafe proposals are modified into plans that meet
the planner's constraints, safe ones pass bit for bit, and a random policy behind the filter
collides no more often than the SMPC."""

import gymnasium as gym
import numpy as np
import pytest

import smpc_gym  # noqa: F401
from smpc_gym.agents import LaneKeepingAgent, SafetyFilterAgent, SMPCAgent, rollout
from smpc_gym.envs.actuators import (
    actuate,
    command_to_input,
    input_to_command,
    inputs_to_commands,
)
from smpc_gym.envs.layout import EGO


class RandomPolicy:
    """Uniform actions from its own seeded generator (reset per episode)."""

    def __init__(self, seed: int):
        self.seed = seed
        self.reset()

    def reset(self):
        self.rng = np.random.default_rng(self.seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.rng.uniform(-1, 1, size=2).astype(np.float32), state


class Recorder:
    """Wraps a policy and keeps each proposal (the filter's input)."""

    def __init__(self, policy):
        self.policy, self.proposals = policy, []

    @property
    def last_plan(self):
        return self.policy.last_plan

    def reset(self):
        self.proposals = []
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        a, s = self.policy.predict(obs, state, episode_start, deterministic)
        self.proposals.append(np.array(a, copy=True))
        return a, s


def test_the_python_actuator_map_matches_the_env_actuators():
    env = gym.make("smpc_gym/StaticObstacle-v0")
    cfg = env.unwrapped.config
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):  # large commands: clipping and rate limits both act
        a = rng.uniform(-1.3, 1.3, size=2).astype(np.float32) * [0.05, 1.0]
        u = actuate(a, np.asarray(obs[EGO][5:7], float), cfg.params, cfg.dt)
        obs, _, terminated, _, _ = env.step(a)
        assert not terminated
        # the env's own record of the applied input (steering angle and a_x states)
        np.testing.assert_allclose(obs[EGO][5:7], u, atol=1e-6)
        # commanding the applied input back holds it: input_to_command inverts the env's map
        held = input_to_command(obs[EGO][5:7], cfg.params)
        np.testing.assert_allclose(command_to_input(held, cfg.params), obs[EGO][5:7], atol=1e-6)
    us = rng.uniform([-0.7, -12.0], [0.7, 6.0], size=(4, 3, 2))  # beyond the limits too
    np.testing.assert_array_equal(
        inputs_to_commands(us, cfg.params),
        np.reshape([input_to_command(u, cfg.params) for u in us.reshape(-1, 2)], us.shape))
    for _ in range(5):
        u0 = obs[EGO][5:7].copy()
        obs, _, _, _, _ = env.step(input_to_command(u0, cfg.params))
        np.testing.assert_allclose(obs[EGO][5:7], u0, atol=1e-6)


def test_an_action_into_the_obstacle_is_modified_into_a_feasible_plan():
    env = gym.make("smpc_gym/StaticObstacle-v0")
    lk = Recorder(LaneKeepingAgent(env))  # keeps its lane: drives into the obstacle
    sf = SafetyFilterAgent(lk, env)
    out = Recorder(sf)  # what the filter returns
    ep = rollout(env, out, 10000, info_keys=("collision", "delta", "a_x"), record_plans=True)
    assert not ep.infos["collision"].any()
    alone = rollout(env, LaneKeepingAgent(env), 10000, info_keys=("collision",))
    assert alone.infos["collision"].any()  # the proposals alone do collide
    modified = [k for k, (a, p) in enumerate(zip(out.proposals, lk.proposals, strict=True))
                if not np.array_equal(a, p)]
    assert len(modified) == sf.stats["filtered"] + sf.stats["fallback"] > 0
    # discarded trial plans leave no trace: one plan status per step, the kept plan's
    assert sum(sf.status_counts.values()) == ep.length
    assert sf.status_counts.get("optimal", 0) == sum(p.status == "optimal" for p in ep.plans)
    s, n_checked = sf.settings, 0
    for k in modified:
        plan = ep.plans[k]
        if plan.status != "optimal":
            continue
        n_checked += 1  # the filtered plan meets the tightened constraints ...
        assert plan.max_slack <= s.slack_tolerance and plan.violation <= s.refine_tolerance
        # ... and the env applies its first input (rate and box rows hold to the plan's
        # tolerance, so the env's clipping moves it by no more)
        applied = np.array([ep.infos["delta"][k], ep.infos["a_x"][k]])
        np.testing.assert_allclose(applied, plan.inputs[0], atol=plan.violation + 1e-6)
    assert n_checked >= 0.5 * len(modified)


def test_a_safe_action_passes_bit_for_bit():
    env = gym.make("smpc_gym/Crosswind-v0")
    smpc = Recorder(SMPCAgent(env))  # the planner's own action is feasible by construction
    sf = SafetyFilterAgent(smpc, env)
    out = Recorder(sf)
    ep = rollout(env, out, 10003)
    passed = [k for k, (a, p) in enumerate(zip(out.proposals, smpc.proposals, strict=True))
              if a.tobytes() == p.tobytes()]
    assert sf.stats["pass"] >= 0.95 * ep.length
    assert len(passed) == sf.stats["pass"]


@pytest.mark.parametrize("seed", [10000, 10001])
def test_a_random_policy_behind_the_filter_collides_no_more_than_the_smpc(seed):
    env = gym.make("smpc_gym/StaticObstacle-v0")
    keys = ("collision", "offroad")
    raw = rollout(env, RandomPolicy(seed), seed, info_keys=keys)
    assert raw.infos["collision"].any() or raw.infos["offroad"].any() or raw.length < 300
    filtered = rollout(env, SafetyFilterAgent(RandomPolicy(seed), env), seed, info_keys=keys)
    smpc = rollout(env, SMPCAgent(env), seed, info_keys=keys)
    assert filtered.infos["collision"].sum() <= smpc.infos["collision"].sum()
    assert not filtered.infos["offroad"].any()
    assert filtered.length == smpc.length  # the episode is driven to its end


def test_bad_arguments_are_refused():
    env = gym.make("smpc_gym/StaticObstacle-v0")
    with pytest.raises(ValueError, match="predict"):
        SafetyFilterAgent(object(), env)
    with pytest.raises(ValueError, match="filter_weight"):
        SafetyFilterAgent(LaneKeepingAgent(env), env, filter_weight=(1.0, -1.0))
    with pytest.raises(ValueError, match="receding"):
        SafetyFilterAgent(LaneKeepingAgent(env), env, algorithm="single")
