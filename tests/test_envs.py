"""Gymnasium envs: checker, determinism, bad input, info contract, vector env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import smpc_gym  # noqa: F401
from smpc_gym.envs import RoadVectorEnv
from smpc_gym.envs.config import SCENARIOS
from smpc_gym.envs.layout import OBS_DIM, OBST0, WIND0, obstacle_slots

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
    done_seen, resets = False, 0
    pending = np.zeros(8, dtype=bool)
    for _ in range(200):
        prev = obs
        obs, r, te, tr, info = venv.step(np.zeros((8, 2), np.float32))
        # NEXT_STEP autoreset: the step after a termination starts a new episode: reward 0,
        # not done, the obstacle far ahead again (it was close when the ego hit it)
        for i in np.flatnonzero(pending):
            assert r[i] == 0.0 and not te[i] and not tr[i]
            assert prev[i, OBST0 + 1] < 10.0 < obs[i, OBST0 + 1]
            resets += 1
        pending = te | tr
        done_seen |= bool(np.any(te))
    assert done_seen and resets >= 8  # driving straight into the obstacle collides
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


def _single_env_episodes(scenario, seed, actions, max_steps):
    """(obs, reward, terminated, truncated) of a RoadEnv reset once with ``seed`` and then
    reset without a seed after every episode end, under the NEXT_STEP convention (the step
    after an end returns the reset observation, reward 0)."""
    from smpc_gym.envs import RoadEnv

    env = RoadEnv(SCENARIOS[scenario])
    obs, _ = env.reset(seed=seed)
    rows, done, steps = [], False, 0
    for a in actions:
        if done:
            obs, _ = env.reset()
            rows.append((obs, 0.0, False, False))
            done, steps = False, 0
            continue
        obs, r, te, _, _ = env.step(a)
        steps += 1
        tr = not te and steps >= max_steps
        rows.append((obs, r, te, tr))
        done = te or tr
    return rows


@pytest.mark.parametrize("threads", [1, 2])
def test_vector_sub_envs_run_the_single_env_episodes_across_autoresets(threads):
    # Sub-env i of a vector env reset with seed s runs the episodes of a RoadEnv reset once
    # with s + i, episode after episode (collisions and truncations, each next episode drawn
    # from the sub-env's own generator and started inside the compiled loop), bit for bit,
    # with the serial loop and with numba's threads alike.
    n, steps, max_steps = 70, 260, 60
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.3, 0.6, (steps, n, 2)).astype(np.float32)
    venv = RoadVectorEnv(n, SCENARIOS["StaticObstacle"], max_episode_steps=max_steps,
                         num_threads=threads)
    assert venv.threads.candidates == (threads,)
    v_obs, _ = venv.reset(seed=11)
    rows = [venv.step(acts[k]) for k in range(steps)]
    ends = sum(int(np.sum(r[2] | r[3])) for r in rows)
    assert ends > n  # several episodes per sub-env, both kinds of end
    assert any(r[2].any() for r in rows) and any(r[3].any() for r in rows)
    for i in (0, 37, n - 1):
        ref = _single_env_episodes("StaticObstacle", 11 + i, acts[:, i], max_steps)
        for k, (o, r, te, tr) in enumerate(ref):
            assert rows[k][0].dtype == np.float32
            np.testing.assert_array_equal(rows[k][0][i], o, err_msg=f"env {i} step {k}")
            assert (rows[k][1][i], rows[k][2][i], rows[k][3][i]) == (r, te, tr), (i, k)


def test_vector_thread_choice_is_serial_below_64_and_times_both_above():
    from smpc_gym.envs.threads import ThreadChoice

    assert RoadVectorEnv(63).threads.candidates == (1,)
    big = ThreadChoice(64)
    top = big.candidates[-1]
    assert big.candidates == ((1,) if top == 1 else (1, top))
    with pytest.raises(ValueError, match="num_threads must be None"):
        RoadVectorEnv(4, num_threads=0)
    if top == 1:
        return
    # the faster candidate by recent wall time is used, the other re-timed now and then
    seen = []
    for _ in range(120):
        k = big.next()
        seen.append(k)
        big.record(k, 1.0 if k == top else 3.0)  # as on a quiet host: threads win
    assert big.current == top and seen.count(1) >= 2 and seen[-8:].count(top) >= 7
    for _ in range(150):  # a busy process takes a core: threads now slower than 1
        k = big.next()
        big.record(k, 6.0 if k == top else 3.0)
    assert big.current == 1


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


# --- truth geometry: collisions on the bodies (oriented rectangles) -------------------------
def _independent_world(road, s, e_y, psi):
    """World pose by scipy quadrature of the centre line (independent of road.world_table)."""
    from scipy.integrate import quad

    ks, kv = road.knots()

    def theta(u):
        return quad(lambda z: np.interp(z, ks, kv), 0.0, u, limit=200)[0]

    x = quad(lambda u: np.cos(theta(u)), 0.0, s, limit=200)[0]
    y = quad(lambda u: np.sin(theta(u)), 0.0, s, limit=200)[0]
    th = theta(s)
    return x - np.sin(th) * e_y, y + np.cos(th) * e_y, th + psi


def _independent_clearance(info, ego_len, ego_wid, road=None):
    from test_geometry import _brute_signed_distance

    x = info["state"]
    best = np.inf
    ego = (x[5], x[4], x[3]) if road is None else _independent_world(road, x[5], x[4], x[3])
    for s_o, e_o, h_o, length, width in info["obstacles"]:
        obs = (s_o, e_o, h_o) if road is None else _independent_world(road, s_o, e_o, h_o)
        d, _ = _brute_signed_distance((*ego, ego_len, ego_wid), (*obs, length, width))
        best = min(best, d)
    return best


def test_corner_graze_is_a_collision_judged_on_the_bodies():
    """A vehicle just ahead drifts sideways into the ego's front corner. The bodies touch when
    the lateral gap of the rectangles closes (a 1.9 m offset at 4.2 m ahead), where the old
    ellipse inflated by the ego's half sizes (inscribed in the Minkowski sum) still read 0.9 m
    of room. Every step's clearance equals an independent rectangle computation."""
    env = gym.make("smpc_gym/StaticObstacle-v0", v0_jitter=0.0, e_y0_jitter=0.0,
                   obstacles=[{"s0": 4.2, "waypoints": [[0.0, 4.2, 2.5], [100.0, 2004.2, -17.5]]}])
    p = env.unwrapped.config.params
    env.reset(seed=0)
    hit = None
    for k in range(200):
        _, _, term, _, info = env.step(np.zeros(2))
        ref = _independent_clearance(info, p.length, p.width)
        assert info["clearance"] == pytest.approx(ref, abs=1e-9)
        if term:
            hit = k
            break
    assert hit is not None and info["collision"] and info["reason"] == "collision"
    s_o, e_o = info["obstacles"][0, :2]
    ds, de = s_o - info["state"][5], e_o - info["state"][4]
    assert ds == pytest.approx(4.2, abs=0.05) and 1.8 < de < 1.9  # touched at its corner
    old = (ds / (2.4 + 2.4)) ** 2 + (de / (0.95 + 0.95)) ** 2 < 1.0  # the old inscribed test
    assert not old


def test_rotated_bodies_and_curved_road_clearance_match_independent_geometry():
    """On the curved road, with the ego steering (rotated body), the clearance in info equals
    the rectangles' signed distance in the world placed by independent quadrature."""
    env = gym.make("smpc_gym/CurvedRoad-v0", wind={"mean": 0.0, "turbulence_std": 0.0},
                   obstacles=[{"s0": 120.0, "e_y": 1.2}])
    cfg = env.unwrapped.config
    env.reset(seed=3)
    checked = 0
    for k in range(300):
        steer = 0.02 * np.sin(0.08 * k)
        _, _, term, _, info = env.step(np.array([steer, 0.0]))
        if k % 10 == 0 or term or abs(info["clearance"]) < 1.0:
            ref = _independent_clearance(info, cfg.params.length, cfg.params.width, cfg.road)
            assert info["clearance"] == pytest.approx(ref, abs=2e-3)
            checked += 1
        if term:
            break
    assert checked > 10 and info["collision"]  # reached the obstacle in the bend


# --- the wind forecast: aligned with the plant, honest about every error it draws ------------
def _forecast_vs_applied(seeds, leads, **kw):
    from smpc_gym.agents import LaneKeepingAgent
    from smpc_gym.envs.layout import wind_forecast

    env = gym.make("smpc_gym/Crosswind-v0", v0_jitter=0.0, **kw)
    agent = LaneKeepingAgent(env)
    z, err = [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        obs_list, winds = [obs], []
        for _ in range(300):
            obs, _, term, trunc, info = env.step(agent.predict(obs)[0])
            winds.append(info["wind"])  # the wind applied during this step
            obs_list.append(obs)
            if term or trunc:
                break
        for t0 in range(0, len(winds) - max(leads) - 1, 25):
            mean, std = wind_forecast(obs_list[t0].astype(float))
            for j in leads:
                err.append(winds[t0 + j] - mean[j])
                z.append(err[-1] / std[j])
    return np.array(z), np.array(err)


def test_forecast_index_j_is_the_wind_applied_during_step_j():
    """With every forecast error off (and no turbulence), forecast mean j equals the wind the
    plant applies during step j (to the float32 observation and the constant-speed guess)."""
    _, err = _forecast_vs_applied(range(3), (0, 1, 10, 39), wind={
        "turbulence_std": 0.0, "forecast_bias_std": 0.0, "forecast_location_std": 0.0,
        "forecast_error_growth": 0.0})
    assert np.abs(err).max() < 0.05


def test_forecast_std_covers_every_error_the_env_draws():
    """Standardised forecast errors (truth applied later minus mean, over the reported std)
    have sd within [0.9, 1.1] with Crosswind's default errors (bias, trend, turbulence,
    gust location), at short and long leads."""
    z, _ = _forecast_vs_applied(range(120), (0, 5, 20, 39))
    assert 0.9 <= np.std(z) <= 1.1, np.std(z)
    assert np.mean(np.abs(z) > 3) < 0.02


def _profile_numpy(x, base, table, shift):
    # the mean profile of WindComponent's docstring, written again with numpy
    w = np.full_like(x, base, dtype=float)
    for kind, s0, length, amp, ramp in table:
        s0 = s0 + shift
        if kind == 0:
            inside = (x >= s0) & (x <= s0 + length)
            w += np.where(inside, 0.5 * amp * (1 - np.cos(2 * np.pi * (x - s0) / length)), 0.0)
        elif kind == 1:
            w += amp * np.clip((x - s0) / length, 0.0, 1.0)
        else:
            w += amp * np.minimum(np.clip((x - s0) / ramp, 0, 1),
                                  np.clip((s0 + length - x) / ramp, 0, 1))
    return w


def test_forecast_along_and_ahead_equal_the_formula_evaluated_point_by_point():
    """Both forecast layouts against the module docstring's formula evaluated with numpy at
    every point: the profile at each Gauss-Hermite node (numpy's nodes), the decay
    phi^(t / dt), every error term; random profiles of gusts, edges and zones."""
    from smpc_gym.wind import forecast_ahead, forecast_along

    z, wq = np.polynomial.hermite_e.hermegauss(5)
    wq = wq / wq.sum()
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(0, 5))
        table = np.array([[rng.integers(0, 3), rng.uniform(0, 300), rng.uniform(2, 60),
                           rng.normal(0, 8), rng.uniform(1, 10)] for _ in range(n)],
                         float).reshape(n, 5)
        base, sign, bias, shift, turb = rng.normal(0, 2), rng.choice([-1.0, 1.0]), \
            rng.normal(), rng.normal(0, 5), rng.normal()
        phi, su, bstd, growth, trend = np.exp(-0.05 / rng.uniform(0.5, 5)), rng.uniform(0, 2), \
            rng.uniform(0, 1), rng.uniform(0, 0.3), rng.normal(0, 0.3)
        loc_std = float(rng.choice([0.0, rng.uniform(0.5, 10)]))
        s, vx, dt, ds = rng.uniform(-20, 350), rng.uniform(0, 35), 0.05, 2.5
        for layout in ("along", "ahead"):
            if layout == "along":
                t = np.arange(40) * dt
                x = s + vx * t
                mean, std = np.zeros(40), np.zeros(40)
                forecast_along(mean, std, s, vx, dt, base, table, sign, bias, shift, turb, phi,
                               su, bstd, growth, trend, loc_std)
            else:
                x = s + np.arange(64) * ds
                t = np.arange(64) * ds / max(vx, 1.0)
                mean, std = np.zeros(64), np.zeros(64)
                forecast_ahead(mean, std, s, vx, ds, dt, base, table, sign, bias, shift, turb,
                               phi, su, bstd, growth, trend, loc_std)
            q = phi ** (t / dt)
            pf = sign * _profile_numpy(x, base, table, shift)
            nodes = np.stack([sign * _profile_numpy(x + loc_std * zi, base, table, shift)
                              for zi in z])
            loc = (wq[:, None] * (nodes - pf) ** 2).sum(axis=0)
            np.testing.assert_allclose(mean, pf + bias + trend * t + q * turb, atol=1e-9)
            np.testing.assert_allclose(
                std, np.sqrt(bstd ** 2 + (growth * t) ** 2 + su ** 2 * (1 - q ** 2) + loc),
                atol=1e-9)


def test_config_of_reads_envs_vector_envs_and_configs_and_names_anything_else():
    make_vec_env = pytest.importorskip("stable_baselines3.common.env_util").make_vec_env
    from smpc_gym.envs.config import ScenarioConfig, config_of

    env = gym.make("smpc_gym/Crosswind-v0", vehicle="bus")
    cfg = config_of(env)
    assert isinstance(cfg, ScenarioConfig) and cfg.params.name == "bus"
    assert config_of(cfg) is cfg
    venv = make_vec_env("smpc_gym/Crosswind-v0", n_envs=2, env_kwargs={"vehicle": "bus"})
    assert config_of(venv).params.name == "bus"
    for bad in (gym.make("CartPole-v1"), make_vec_env("CartPole-v1", n_envs=1), None):
        with pytest.raises(ValueError, match="smpc_gym env, a VecEnv of them or a ScenarioConfig"):
            config_of(bad)


def test_the_env_constants_are_named_fields_of_the_config():
    from smpc_gym.envs import core
    from smpc_gym.envs.road_env import constants
    from smpc_gym.wind import WindState

    cfg = SCENARIOS["Crosswind"].replace(vehicle="bus")
    c = constants(cfg, WindState(spec=cfg.wind, dt=cfg.dt))
    assert c.dtype == core.CONSTANTS and c.shape == (1,)
    p = cfg.params
    expected = {"dt": cfg.dt, "n_substeps": cfg.n_substeps, "delta_max": p.delta_max,
                "a_min": p.a_min, "a_max": p.a_max, "half_length": 0.5 * p.length,
                "half_width": 0.5 * p.width, "lane_width": cfg.road.lane_width,
                "wind_mean": cfg.wind.mean, "turbulence_std": cfg.wind.turbulence_std,
                "jitter_std_ey": cfg.detection.jitter_std_ey,
                "detection_std_s": cfg.detection.std[0], "w_ey": cfg.reward.w_ey,
                "crash_penalty": cfg.reward.crash_penalty}
    for name, value in expected.items():
        assert c[name][0] == value, name


def test_wind_state_reports_the_turbulence_the_forecast_decays_from():
    """``wind_state.turbulence`` is the present step's (the core advances it): the forecast's
    first value is the mean profile at the ego plus the bias plus that turbulence."""
    from smpc_gym.wind import mean_profile

    env = gym.make("smpc_gym/Crosswind-v1", wind={"forecast_location_std": 0.0})
    obs, _ = env.reset(seed=3)
    for _ in range(60):
        obs, *_ = env.step(np.zeros(2, np.float32))
    w = env.unwrapped.wind_state
    s = float(env.unwrapped.state[5])
    expected = w.sign * mean_profile(s, env.unwrapped.config.wind.mean, w.table, w.shift) \
        + w.bias + w.turbulence
    assert abs(float(obs[WIND0]) - expected) < 1e-4
    assert w.turbulence != 0.0
