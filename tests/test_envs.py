"""Gymnasium envs: checker, determinism, bad input, info contract, vector env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import smpc_gym  # noqa: F401
from smpc_gym.envs import RoadVectorEnv
from smpc_gym.envs.config import SCENARIOS
from smpc_gym.envs.layout import OBS_DIM, WIND0, obstacle_slots

IDS = ["smpc_gym/StaticObstacle-v0", "smpc_gym/Crosswind-v0", "smpc_gym/CurvedRoad-v0"]


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped)
    env.close()
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id):
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(gym.make(env_id).unwrapped, warn=True)


def _rollout(env_id, seed, n=120):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [obs]
    for _ in range(n):
        obs, r, te, tr, info = env.step(rng.uniform(-0.2, 0.2, 2).astype(np.float32))
        out.append(np.r_[obs, r, info["wind"]])
        if te or tr:
            break
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_episode_bit_for_bit(env_id):
    a, b = _rollout(env_id, 7), _rollout(env_id, 7)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    c = _rollout(env_id, 8)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=False))


def test_registration_is_idempotent():
    smpc_gym.register_envs()
    smpc_gym.register_envs()
    assert all(i in gym.registry for i in IDS)


def test_nan_action_raises_naming_env():
    env = gym.make(IDS[0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="StaticObstacle-v0.*finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))


def test_out_of_range_action_is_clipped_and_rate_limited():
    env = gym.make(IDS[0])
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, -9.0], dtype=np.float32))
    p = SCENARIOS["StaticObstacle"].params
    assert info["delta"] == pytest.approx(p.delta_rate_max * 0.05)  # rate limit, not 5*max
    assert info["a_x"] == pytest.approx(-p.a_rate_max * 0.05)


@pytest.mark.parametrize("kwargs, match", [
    ({"vehicle": "truck"}, "unknown vehicle"),
    ({"v_ref": -3.0}, "v_ref must be a speed"),
    ({"wind": {"mean": 1.0, "gusts": []}}, "unknown wind option"),
    ({"wind": {"components": [{"kind": "tornado", "s0": 0, "length": 1, "amplitude": 1}]}},
     "kind 'tornado' unknown"),
    ({"p": 1.2}, "unknown scenario option 'p'"),
    ({"obstacles": [{"s0": 10.0, "length": -1}]}, "length must be > 0"),
])
def test_bad_kwargs_fail_at_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(IDS[1], **kwargs)


def test_info_contract_and_collision_terminates():
    env = gym.make(IDS[0], obstacles=[{"s0": 40.0}], detection={"offset_std_s": 0.0})
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,)
    slots = obstacle_slots(obs)
    assert slots[0, 0] == 1.0 and 30 < slots[0, 1] < 50 and slots[1, 0] == 0.0
    for _ in range(200):
        obs, r, te, tr, info = env.step(np.zeros(2, np.float32))
        for k in ("cost", "collision", "offroad", "clearance", "wind", "delta", "a_x"):
            assert k in info
        if te:
            break
    assert te and info["collision"] and info["reason"] == "collision" and info["cost"] == 1.0
    assert info["clearance"] < 0 and r < -50


def test_offroad_terminates_with_reason():
    env = gym.make(IDS[0], obstacles=[])
    env.reset(seed=0)
    for _ in range(300):
        _, _, te, tr, info = env.step(np.array([1.0, 0.0], np.float32))
        if te or tr:
            break
    assert te and info["reason"] in ("offroad", "spun_out") and info["cost"] == 1.0


def test_detection_noise_in_observation_truth_in_clearance():
    env = gym.make(IDS[0], obstacles=[{"s0": 60.0}], e_y0_jitter=0.0,
                   detection={"offset_std_s": 2.0, "jitter_std_s": 0.0, "offset_std_ey": 0.0,
                              "jitter_std_ey": 0.0})
    errs = []
    for seed in range(40):
        obs, info = env.reset(seed=seed)
        ds = obstacle_slots(obs)[0, 1]
        errs.append(ds - 60.0)  # ego starts at s = 0
        assert obstacle_slots(obs)[0, 7] == pytest.approx(2.0)
    assert 1.2 < np.std(errs) < 2.8  # the per-episode offset has the documented std


def test_crosswind_pushes_downwind_and_forecast_is_reported():
    env = gym.make(IDS[0], obstacles=[], wind={"mean": 12.0}, detection={})
    obs, _ = env.reset(seed=0)
    assert np.allclose(obs[WIND0:WIND0 + 5], 12.0, atol=1e-5)
    ey0 = obs[4]
    for _ in range(40):
        obs, *_ = env.step(np.zeros(2, np.float32))
    assert obs[4] > ey0 + 0.1


def test_render_rgb_array():
    env = gym.make(IDS[1], render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.std() > 0
    env.close()


def test_vector_env_matches_batch_semantics_and_autoresets():
    venv = gym.make_vec(IDS[0], num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, RoadVectorEnv)
    obs, _ = venv.reset(seed=3)
    assert obs.shape == (8, OBS_DIM)
    done_seen = False
    for _ in range(200):
        obs, r, te, tr, info = venv.step(np.zeros((8, 2), np.float32))
        done_seen |= bool(np.any(te))
    assert done_seen  # driving straight into the obstacle collides
    assert np.all(np.isfinite(obs))
    # deterministic
    v2 = gym.make_vec(IDS[0], num_envs=8, vectorization_mode="vector_entry_point")
    o2, _ = v2.reset(seed=3)
    o1, _ = venv.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)


def test_vector_env_physics_equals_single_env_without_obstacles():
    single = gym.make(IDS[1], obstacles=[])
    venv = RoadVectorEnv(2, SCENARIOS["Crosswind"], obstacles=[])
    o_s, _ = single.reset(seed=5)
    o_v, _ = venv.reset(seed=[5, 6])
    np.testing.assert_allclose(o_v[0], o_s)
    for _ in range(30):
        o_s, *_ = single.step(np.array([0.02, 0.1], np.float32))
        o_v, *_ = venv.step(np.array([[0.02, 0.1], [0.0, 0.0]], np.float32))
    np.testing.assert_allclose(o_v[0], o_s)


def test_vector_and_single_env_infos_have_the_same_keys_and_types():
    single = gym.make(IDS[0])
    venv = gym.make_vec(IDS[0], num_envs=3, vectorization_mode="vector_entry_point")
    _, i_s = single.reset(seed=0)
    _, i_v = venv.reset(seed=0)
    pairs = [(i_s, i_v)]
    reasons = set()
    for _ in range(300):  # straight into the obstacle: a collision, a reason string
        *_, te, _, i_s = single.step(np.zeros(2, np.float32))
        *_, i_v = venv.step(np.zeros((3, 2), np.float32))
        pairs.append((i_s, i_v))
        reasons |= set(i_v["reason"].tolist())
        if te:
            break
    assert i_s["reason"] == "collision" and "collision" in reasons
    for i_s, i_v in pairs:
        assert set(i_s) == set(i_v)
        for k, v in i_s.items():
            v = np.asarray(v)
            assert i_v[k].shape == (3, *v.shape), k
            assert i_v[k].dtype.kind == v.dtype.kind, (k, i_v[k].dtype, v.dtype)
        if i_s.get("reason"):
            assert i_v["reason"][0] == i_s["reason"]


def test_rollout_records_the_same_episode_as_a_hand_written_loop():
    from smpc_gym.agents import LaneKeepingAgent
    from smpc_gym.envs.rollout import rollout

    env = gym.make("smpc_gym/StaticObstacle-v0")
    agent = LaneKeepingAgent(env)
    ep = rollout(env, agent, 7, info_keys=("clearance", "cost"))
    obs, info = env.reset(seed=7)
    states, rewards = [info["state"]], []
    while True:
        a, _ = agent.predict(obs, deterministic=True)
        obs, r, te, tr, info = env.step(a)
        states.append(info["state"])
        rewards.append(r)
        if te or tr:
            break
    np.testing.assert_array_equal(ep.states, np.array(states))
    np.testing.assert_array_equal(ep.rewards, np.array(rewards))
    assert ep.length == len(rewards) and ep.ret == pytest.approx(sum(rewards))
    assert ep.infos["clearance"].shape == (ep.length,) and ep.step_times.shape == (ep.length,)
    assert ep.reason == info["reason"] and (ep.step_times > 0).all()
