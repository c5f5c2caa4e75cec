"""Layout v1 (the road ahead in the observation) and the prediction along the whole horizon:
the forecast by position, s-varying road bounds, the nonlinear-rollout linearisation, and
the share of plans below the requested p."""

from __future__ import annotations

import copy
import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import smpc_gym  # noqa: F401
from smpc_gym.agents import SMPCAgent
from smpc_gym.benchmark.report import below_p_shares
from smpc_gym.envs.actuators import input_to_command
from smpc_gym.envs.layout import DS_AHEAD, N_AHEAD, OBS_DIM, OBS_DIM_V1, layout_of, road_ahead

V1_IDS = ["smpc_gym/StaticObstacle-v1", "smpc_gym/Crosswind-v1", "smpc_gym/CurvedRoad-v1"]
EXACT_WIND = {"forecast_bias_std": 0.0, "forecast_location_std": 0.0,
              "forecast_error_growth": 0.0, "turbulence_std": 0.0}
# a two-lane road whose left lane ends: the left edge closes from 3.5 m to 0 over s = 100-150
LANE_END = {"n_lanes": 2, "lane_width": 3.5, "edges_s": [0.0, 100.0, 150.0],
            "edges_right": [-1.75, -1.75, -1.75], "edges_left": [5.25, 5.25, 1.75]}


@pytest.mark.parametrize("env_id", V1_IDS)
def test_v1_ids_pass_the_env_checkers(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    assert env.observation_space.shape == (OBS_DIM_V1,)
    check_env(env.unwrapped)
    sb3_check_env(gym.make(env_id).unwrapped)


def test_versions_give_their_layouts_of_the_same_episode():
    o0, i0 = gym.make("smpc_gym/Crosswind-v0").reset(seed=4)
    o1, i1 = gym.make("smpc_gym/Crosswind-v1").reset(seed=4)
    assert layout_of(o0).name == "v0" and o0.shape == (OBS_DIM,)
    assert layout_of(o1).name == "v1"
    np.testing.assert_array_equal(i0["state"], i1["state"])  # the same world
    np.testing.assert_array_equal(o0[:57], o1[:57])  # ego and obstacles


def test_an_ending_lane_is_visible_ahead_before_its_taper():
    env = gym.make("smpc_gym/StaticObstacle-v1", road=LANE_END, obstacles=[],
                   e_y0_jitter=0.0)
    obs, info = env.reset(seed=0)
    road = road_ahead(obs)
    s = info["state"][5] + DS_AHEAD * np.arange(N_AHEAD)
    spec = env.unwrapped.config.road
    right, left = spec.edges_at(s)
    margin = 0.5 * env.unwrapped.config.params.width + spec.margin
    np.testing.assert_allclose(road.ey_max, left - margin, atol=1e-5)
    np.testing.assert_allclose(road.ey_min, right + margin, atol=1e-5)
    assert s[-1] > 150.0 and info["state"][5] < 100.0  # seen from before the taper starts
    assert road.ey_max[0] - road.ey_max[-1] > 3.0


@pytest.mark.parametrize("road", ["lane_end", "straight"])
@pytest.mark.parametrize("s0", [-30.0, 0.0, 37.3, 100.0, 149.9, 400.0])
def test_bounds_along_the_grid_are_those_at_each_point(s0, road):
    from smpc_gym.envs import core
    from smpc_gym.envs.road_env import constants
    from smpc_gym.wind import WindState

    kw = {"road": LANE_END} if road == "lane_end" else {}
    config = gym.make("smpc_gym/StaticObstacle-v1", obstacles=[], **kw).unwrapped.config
    cfg = constants(config, WindState(spec=config.wind, dt=config.dt))
    etab = config.road.edge_table()
    assert (etab.shape[0] > 2) if road == "lane_end" else (etab.shape[0] == 1)
    lo, hi = np.empty(N_AHEAD), np.empty(N_AHEAD)
    core.bounds_along(s0, DS_AHEAD, cfg, etab, lo, hi)
    for j in range(N_AHEAD):  # bit for bit the point-wise bounds, inside and outside the table
        b_lo, b_hi, _, _ = core.bounds_at(s0 + j * DS_AHEAD, cfg, etab)
        assert (lo[j], hi[j]) == (b_lo, b_hi), j
    with pytest.raises(ValueError, match="ds must be >= 0"):
        core.bounds_along(s0, -DS_AHEAD, cfg, etab, lo, hi)


def test_the_forecast_by_position_is_the_wind_met_there():
    env = gym.make("smpc_gym/Crosswind-v1", wind=EXACT_WIND)
    obs, info = env.reset(seed=2)
    mean = obs[57:57 + N_AHEAD]
    wind = env.unwrapped._wind  # noqa: SLF001 - the truth, to compare with
    s = info["state"][5] + DS_AHEAD * np.arange(N_AHEAD)
    truth = np.array([wind.lateral(x) for x in s])
    np.testing.assert_allclose(mean, truth, atol=1e-4)


def _open_loop_gap(env_id: str, vehicle: str = "bus", seed: int = 98003, s_plan: float = 60.0,
                   **agent_kw) -> np.ndarray:
    """e_y of the plant minus the plan, with the plan's inputs plus its feedback, the forecast
    exact (every error and the turbulence off): the prediction model's error alone."""
    env = gym.make(env_id, vehicle=vehicle, wind=EXACT_WIND, obstacles=[])
    agent = SMPCAgent(env, p=0.99, **agent_kw)
    obs, info = env.reset(seed=seed)
    while info["state"][5] < s_plan:
        obs, *_, info = env.step(agent.predict(obs)[0])
    agent.predict(obs)
    plan, planner = agent.last_plan, agent.planners[0]
    gain = planner.feedback_gain(obs[0])
    twin = copy.deepcopy(env)
    x0 = info["state"].copy()
    offset = np.array([0, 0, 0, 0, 0, x0[5]])
    st, gaps = x0, []
    for k in range(planner.T):
        u = plan.inputs[k] + gain @ (st - (plan.states[k] + offset))
        *_, term, _, inf = twin.step(input_to_command(u, agent.params))
        st = inf["state"]
        gaps.append(st[4] - plan.states[k + 1, 4])
        assert not term
    return np.array(gaps)


def test_a_bus_plan_through_a_wind_edge_follows_the_plant_to_the_horizon():
    # the 9 m/s edge at s = 120 m lies 2-4 s ahead: on v0 (forecast over 40 steps) the plant
    # ends about 0.33 m below the plan at k = 80
    gaps = _open_loop_gap("smpc_gym/Crosswind-v1")
    assert gaps.size == 80
    assert np.abs(gaps).max() < 0.03, np.round(gaps[::10], 3)


def _lane_end_plan(env_id: str):
    env = gym.make(env_id, road=LANE_END, obstacles=[],
                   e_y0_jitter=0.0, target_lane=1, v0=25.0, v_ref=25.0)
    obs, info = env.reset(seed=0)
    for _ in range(30):  # from s ~ 40 m the horizon reaches past the taper
        obs, *_, info = env.step(np.zeros(2, np.float32))
    agent = SMPCAgent(env, p=0.9)
    agent.predict(obs)
    plan = agent.last_plan
    spec = env.unwrapped.config.road
    s = info["state"][5] + plan.states[1:, 5]
    _, left = spec.edges_at(s)  # the bounds table itself, at the plan's predicted s
    ey_max = left - (0.5 * env.unwrapped.config.params.width + spec.margin)
    return plan, ey_max


def test_a_plan_keeps_the_s_varying_bounds_at_every_step():
    plan, ey_max = _lane_end_plan("smpc_gym/StaticObstacle-v1")
    assert plan.status == "optimal"
    assert ey_max[-1] < 3.5 - 1.0  # the bound cuts well into the target lane's centre
    # the tightened bound at every step, within the solver's 1 cm tolerance
    assert np.all(plan.states[1:, 4] <= ey_max - plan.gamma_road + 0.011)


def test_below_p_shares_count_steps_and_episodes():
    rows = [{"scenario": "S", "agent": "a", "status": "ok",
             "plan_status": json.dumps({"optimal": 90, "lower_p": 10})},
            {"scenario": "S", "agent": "a", "status": "ok",
             "plan_status": json.dumps({"optimal": 98, "brake": 2})},
            {"scenario": "S", "agent": "a", "status": "ok",
             "plan_status": json.dumps({"optimal": 100})}]
    d = below_p_shares(rows)[("S", "a")]
    assert d["steps"] == pytest.approx(12 / 300)
    assert d["episodes"] == pytest.approx(2 / 3)
    assert d["lower_p_episodes"] == pytest.approx(1 / 3)
    assert d["brake_steps"] == pytest.approx(2 / 300)


def test_agent_below_p_share_follows_the_plan_statuses():
    env = gym.make("smpc_gym/Crosswind-v1")
    agent = SMPCAgent(env, p=0.9)
    obs, _ = env.reset(seed=1)
    for _ in range(40):
        obs, *_ = env.step(agent.predict(obs)[0])
    counts = agent.status_counts
    share = agent.below_p_share
    steps = sum(counts.values())
    assert steps == 40
    assert share["total"] == pytest.approx((counts.get("lower_p", 0) + counts.get("brake", 0))
                                           / steps)


@pytest.mark.slow
def test_lower_p_falls_to_the_highest_level_that_needs_no_slack():
    # beside the stopped car (seed 96000, step 93) a new raw detection (untracked: its
    # jitter moves the obstacle) makes the p = 0.9 problem need slack within the
    # steering-rate limit; p = 0.8 needs none
    def plan_at(levels):
        env = gym.make("smpc_gym/StaticObstacle-v1")
        agent = SMPCAgent(env, p=0.9, fallback_ps=levels, tracking=False)
        obs, _ = env.reset(seed=96000)
        for _ in range(93):
            obs, *_ = env.step(agent.predict(obs)[0])
        agent.predict(obs)
        return agent.last_plan

    graded = plan_at((0.8, 0.6, 0.5))
    assert graded.status == "lower_p" and graded.p_used == 0.8
    assert graded.max_slack <= 0.05
    straight = plan_at((0.5,))
    assert straight.status == "lower_p" and straight.p_used == 0.5
    with pytest.raises(ValueError, match="fallback_ps must be a non-empty tuple of risk "
                                         "levels in \\[0.5, 1\\)"):
        SMPCAgent(gym.make("smpc_gym/StaticObstacle-v1"), fallback_ps=(0.3,))


@pytest.mark.slow
@pytest.mark.parametrize("env_id,seed", [("smpc_gym/HighwayMergeReplay-v1", 96002),
                                         ("smpc_gym/HighwayLaneDropReplay-v1", 96009)])
def test_the_planner_stays_on_a_road_whose_lane_ends(env_id, seed):
    # seen only at the ego (the -v0 ids), these episodes leave the road at the taper
    # (s = 222.8 m and 202.7 m): with the bounds along the horizon they do not
    env = gym.make(env_id)
    agent = SMPCAgent(env, p=0.9)
    obs, _ = env.reset(seed=seed)
    offroad = False
    while True:
        obs, _, term, trunc, info = env.step(agent.predict(obs)[0])
        offroad |= bool(info["offroad"])
        if term or trunc:
            break
    assert not offroad and info["reason"] == "", info["reason"]


def test_the_vector_env_observes_the_single_envs_v1_episodes():
    venv = gym.make_vec("smpc_gym/Crosswind-v1", num_envs=2,
                        vectorization_mode="vector_entry_point")
    single = gym.make("smpc_gym/Crosswind-v1")
    o_v, _ = venv.reset(seed=[3, 4])
    o_s, _ = single.reset(seed=3)
    assert o_v.shape == (2, OBS_DIM_V1)
    for _ in range(20):
        np.testing.assert_array_equal(o_v[0], o_s)
        o_v, *_ = venv.step(np.full((2, 2), 0.1, np.float32))
        o_s, *_ = single.step(np.full(2, 0.1, np.float32))
