"""SMPC planner: QP correctness, chance-constraint calibration, monotonicity, fallbacks,
closed loop."""

import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.special import ndtri

import smpc_gym  # noqa: F401
from smpc_gym.agents import LaneKeepingAgent, MPCAgent, SMPCAgent, decode_observation
from smpc_gym.planning import PlannerSettings, SMPCPlanner, propagate_covariance
from smpc_gym.planning.qp import BIG
from smpc_gym.vehicle import VEHICLE_PRESETS, lpv_matrices


def _obs(env_id="smpc_gym/StaticObstacle-v0", seed=0, **kw):
    env = gym.make(env_id, **kw)
    obs, _ = env.reset(seed=seed)
    return env, obs


def _planner(**kw):
    return SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(**kw))


def test_qp_solution_equals_independent_solver():
    clarabel = pytest.importorskip("clarabel")
    env, obs = _obs(obstacles=[{"s0": 35.0}])
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(horizon=20, p=0.9, eps=1e-7,
                                                                   max_iter=200000))
    plan = pl.plan_single_horizon(decode_observation(obs))
    assert plan.status in ("optimal", "soft")
    qp = pl.qp
    A, lo, up, q = qp.rebuild_matrices()
    P = sp.triu(qp.P) + sp.triu(qp.P, 1).T
    # Clarabel form: A x + s = b, s in cones. Equalities, then two-sided rows as two inequalities.
    eq = np.isclose(lo, up)
    ineq_u = ~eq & (up < BIG / 2)
    ineq_l = ~eq & (lo > -BIG / 2)
    Aeq, Au, Al = A[eq], A[ineq_u], -A[ineq_l]
    Acl = sp.vstack([Aeq, Au, Al]).tocsc()
    b = np.r_[lo[eq], up[ineq_u], -lo[ineq_l]]
    cones = [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(ineq_u.sum()
                                                                               + ineq_l.sum()))]
    s = clarabel.DefaultSettings()
    s.verbose = False
    sol = clarabel.DefaultSolver(P.tocsc(), q, Acl, b, cones, s).solve()
    X_ref = qp.split(np.asarray(sol.x))[0]
    res = pl.backend.solve(eps=1e-7)
    X = qp.split(res.x)[0]
    np.testing.assert_allclose(X[:, [4, 5]], X_ref[:, [4, 5]], atol=2e-3)


def test_halfplane_chance_constraint_monte_carlo_rate():
    """Under the planner's own linear Gaussian model, a tightened half-plane g.x <= l - gamma
    (eq. 3.19) is violated by the true (noisy) state with probability 1 - p."""
    rng = np.random.default_rng(0)
    p_car = VEHICLE_PRESETS["car"].as_array()
    T = 30
    A, B, _ = lpv_matrices(np.full(T, 20.0), np.zeros(T), 0.05, p_car)
    W = np.repeat((np.diag([1e-4, 4e-3, 4e-4, 4e-6, 1e-5, 1e-5]))[None], T, 0)
    Sigma = propagate_covariance(A, B, np.zeros((2, 6)), W, np.zeros((T + 1, 6, 6)))
    g = np.array([0, 0, 0, 0, 1.0, 0.2])
    n = 20000
    e = np.zeros((n, 6))
    L = np.linalg.cholesky(W[0])
    for k in range(T):
        e = e @ A[k].T + rng.standard_normal((n, 6)) @ L.T
    std = np.sqrt(g @ Sigma[T] @ g)
    assert np.std(e @ g) == pytest.approx(std, rel=0.03)  # eq. 3.14 propagation is right
    for p in (0.8, 0.9, 0.95, 0.99):
        gamma = ndtri(p) * std
        rate = np.mean(e @ g > gamma)  # nominal at the tightened bound: z.g = l - gamma
        assert abs(rate - (1 - p)) < 4 * np.sqrt(p * (1 - p) / n) + 1e-3


def _clearance_of_plan(plan):
    X = plan.states[1:]
    c = plan.obstacle_centers[0]
    a, b = plan.obstacle_axes[0, :, 0], plan.obstacle_axes[0, :, 1]
    return float(np.min(np.hypot((X[:, 5] - c[:, 0]) / a, (X[:, 4] - c[:, 1]) / b)))


def test_p_half_reproduces_mpc_and_clearance_grows_with_p():
    env, obs = _obs(obstacles=[{"s0": 45.0}])
    inp = decode_observation(obs)
    mpc = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(p=0.5, noise_scale=0.0))
    smpc05 = _planner(p=0.5)
    a, b = mpc.plan_single_horizon(inp), smpc05.plan_single_horizon(inp)
    np.testing.assert_allclose(a.states, b.states, atol=1e-6)
    assert np.all(b.gamma_obstacles == 0) and np.all(b.gamma_road == 0)
    clear = [_clearance_of_plan(_planner(p=p).plan_single_horizon(inp))
             for p in (0.5, 0.7, 0.9, 0.99)]
    assert all(c2 > c1 for c1, c2 in zip(clear, clear[1:], strict=False)), clear
    assert clear[0] == pytest.approx(1.0, abs=0.03)  # MPC touches the enclosing ellipse


def test_margin_grows_with_obstacle_place_in_horizon():
    """Open-loop Sigma grows along the horizon (eq. 3.14): later obstacle, larger gamma."""
    gam = []
    for s0 in (25.0, 45.0, 65.0):
        env, obs = _obs(obstacles=[{"s0": s0}], detection={"offset_std_s": 0.0,
                        "offset_std_ey": 0.0, "jitter_std_s": 0.0, "jitter_std_ey": 0.0})
        plan = _planner(p=0.95, feedback=False).plan_single_horizon(decode_observation(obs))
        k = int(np.argmin(np.abs(plan.states[1:, 5] - plan.obstacle_centers[0, :, 0])))
        gam.append(plan.gamma_obstacles[0, k])
    assert gam[0] < gam[1] < gam[2], gam


def test_trace_of_sigma_and_gamma_available_and_sigma_bounded_with_feedback():
    env, obs = _obs()
    inp = decode_observation(obs)
    ol = _planner(p=0.9, feedback=False, horizon=80).plan_single_horizon(inp)
    cl = _planner(p=0.9, feedback=True, horizon=80).plan_single_horizon(inp)
    assert ol.sigma.shape == (81, 6, 6) and ol.gamma_road.shape == (80,)
    assert np.all(np.diff(ol.sigma[:, 4, 4]) >= -1e-12)  # grows open loop
    assert cl.sigma[-1, 4, 4] < ol.sigma[-1, 4, 4]


def test_quadratic_form_is_more_conservative_and_both_avoid():
    env, obs = _obs(obstacles=[{"s0": 45.0}])
    inp = decode_observation(obs)
    lin = _planner(p=0.9, form="linear").plan_single_horizon(inp)
    quad = _planner(p=0.9, form="quadratic").plan_single_horizon(inp)
    assert _clearance_of_plan(lin) > 1.0 and _clearance_of_plan(quad) > 1.0
    assert _clearance_of_plan(quad) >= _clearance_of_plan(lin) - 1e-3


def test_infeasible_setup_returns_fallback_status_not_exception():
    # obstacle across the whole road right in front: no way around
    env, obs = _obs(obstacles=[{"s0": 12.0, "e_y": 1.75, "width": 12.0}])
    pl = _planner(p=0.99)
    plan = pl.step(decode_observation(obs))
    assert plan.status in ("soft", "lower_p", "brake")
    assert np.all(np.isfinite(plan.inputs))
    assert sum(pl.counts.values()) == 1


def test_forecast_aware_planner_holds_lane_better_in_gust():
    def lateral_rms(wind_aware):
        env = gym.make("smpc_gym/Crosswind-v0", obstacles=[], wind={"random_sign": False,
                       "turbulence_std": 0.0, "forecast_bias_std": 0.0,
                       "forecast_location_std": 0.0})
        ag = SMPCAgent(env, p=0.9, wind_aware=wind_aware, horizon=40)
        obs, _ = env.reset(seed=0)
        ey = []
        for _ in range(220):
            a, _ = ag.predict(obs)
            obs, r, te, tr, info = env.step(a)
            ey.append(info["state"][4])
        return float(np.sqrt(np.mean(np.square(ey[80:]))))

    assert lateral_rms(True) < 0.8 * lateral_rms(False)


def _collisions(agent_cls, env_id, seeds, **kw):
    n = 0
    for seed in seeds:
        env = gym.make(env_id)
        ag = agent_cls(env, **kw)
        obs, _ = env.reset(seed=seed)
        for _ in range(400):
            a, _ = ag.predict(obs)
            obs, r, te, tr, info = env.step(a)
            if te or tr:
                break
        n += int(info["collision"])
    return n


@pytest.mark.parametrize("env_id", ["smpc_gym/StaticObstacle-v0", "smpc_gym/Crosswind-v0"])
def test_closed_loop_smpc_safer_than_mpc(env_id):
    seeds = range(6)
    smpc99 = _collisions(SMPCAgent, env_id, seeds, p=0.99)
    smpc = _collisions(SMPCAgent, env_id, seeds)
    mpc = _collisions(MPCAgent, env_id, seeds)
    assert smpc99 == 0
    assert smpc <= mpc


def test_evaluate_policy_runs_agents_unchanged():
    ev = pytest.importorskip("stable_baselines3.common.evaluation")
    env = gym.make("smpc_gym/StaticObstacle-v0")
    for ag in (SMPCAgent(env, horizon=40), LaneKeepingAgent(env)):
        mean, std = ev.evaluate_policy(ag, env, n_eval_episodes=1, deterministic=True)
        assert np.isfinite(mean)


def test_batched_predict_and_bad_settings():
    env, obs = _obs()
    ag = SMPCAgent(env, horizon=30)
    acts, _ = ag.predict(np.stack([obs, obs]), episode_start=np.array([True, True]))
    assert acts.shape == (2, 2) and np.allclose(acts[0], acts[1], atol=1e-4)
    with pytest.raises(ValueError, match="risk parameter p must be in"):
        SMPCAgent(env, p=1.0)
    with pytest.raises(ValueError, match="unknown planner option"):
        SMPCAgent(env, horizn=10)


def _drive(ag, env, seed, steps):
    obs, _ = env.reset(seed=seed)
    acts = []
    for _ in range(steps):
        a, _ = ag.predict(obs)
        acts.append(a)
        obs, r, te, tr, info = env.step(a)
        if te or tr:
            break
    return np.array(acts)


def test_shifted_primal_dual_warm_start_cuts_admm_iterations():
    """Receding steps warm-started from the shifted previous primal AND dual solution need far
    fewer ADMM iterations than cold starts (zero iterates, initial rho) of the same QPs."""
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=[{"s0": 70.0}])
    ag = SMPCAgent(env, p=0.9, horizon=40, solver="osqp", refine_max_iter=0)  # OSQP's own stop
    obs, _ = env.reset(seed=0)
    warm = cold = 0
    for k in range(60):
        a, _ = ag.predict(obs)
        obs, *_ = env.step(a)
        if k >= 10 and k % 5 == 0:
            be = ag.planners[0].backend
            warm += ag.last_plan.qp_iterations
            be.reset()
            be.push()
            cold += be.solve().iter
    assert warm <= 0.6 * cold


def test_admm_budget_gives_inexact_plans_never_an_exception():
    """A tiny receding-horizon iteration budget: unfinished solves are used only when every
    constraint holds to within slack_tolerance, the others go down the fallback chain."""
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=[{"s0": 60.0}])
    ag = SMPCAgent(env, p=0.9, horizon=40, solver="osqp", receding_max_iter=3,
                   refine_max_iter=0)
    acts = _drive(ag, env, 0, 120)
    assert len(acts) == 120 and np.all(np.isfinite(acts))
    counts = ag.solver_counts
    assert counts.get("inexact", 0) > 0
    with pytest.raises(ValueError, match="receding_max_iter must be an integer >= 1"):
        SMPCAgent(env, receding_max_iter=0)


def test_reset_makes_an_episode_independent_of_the_previous_one():
    """One seed fixes an episode: after reset() the solver's warm start is cold again, so an
    agent that drove another episode first acts exactly as a fresh one."""
    env = gym.make("smpc_gym/Crosswind-v0")
    used = SMPCAgent(env, horizon=40)
    _drive(used, env, 1, 60)
    used.reset()
    again = _drive(used, env, 3, 60)
    fresh = _drive(SMPCAgent(env, horizon=40), env, 3, 60)
    np.testing.assert_array_equal(again, fresh)


def test_ruiz_scaling_equilibrates_the_kkt_columns():
    """Our once-per-episode Ruiz scaling (OSQP's algorithm) brings every KKT column and row
    of the planner's QP to unit infinity norm, from a spread of about 1e4."""
    from smpc_gym.planning.scaling import ruiz_equilibration

    env = gym.make("smpc_gym/Crosswind-v0", obstacles=[{"s0": 70.0}])
    ag = SMPCAgent(env, p=0.9, horizon=40)
    _drive(ag, env, 0, 20)
    qp = ag.planners[0].qp
    A, *_ = qp.rebuild_matrices()
    P = qp.P + sp.triu(qp.P, 1).T

    def norms(P, A):
        col = np.maximum(abs(P).max(axis=0).toarray().ravel(), abs(A).max(axis=0).toarray().ravel())
        return col, abs(A).max(axis=1).toarray().ravel()

    col, row = norms(P, A)
    assert col.max() / col.min() > 1e3
    D, E, c = ruiz_equilibration(qp.P, A, qp.q)
    col, row = norms(c * sp.diags(D) @ P @ sp.diags(D), sp.diags(E) @ A @ sp.diags(D))
    np.testing.assert_allclose(col, 1.0, atol=0.01)
    np.testing.assert_allclose(row, 1.0, atol=0.01)
    assert np.abs(c * D * qp.q).max() == pytest.approx(1.0, rel=0.01)


def test_refinement_keeps_the_margin_of_an_accurately_solved_smpc():
    """OSQP at eps 1e-3 leaves centimetres of violation on the tightened obstacle rows during
    an avoidance, and the closed loop loses much of the SMPC's margin; refining the plans to
    1 cm recovers part of it (measured on the bodies: realtime 0.46 m, refined 0.51 m,
    converged 0.64 m on this seed); the exact hybrid path (OSQP, then PIQP where a row is
    off by more than 1 cm) keeps the converged margin with every plan within 1 cm. On the
    detections as they come (``tracking=False``): their per-step jitter moves the obstacle
    rows at every step, which is what OSQP's eps-1e-3 error shows on; tracked, the plans
    lose far less (docs/studies/accuracy.md)."""
    from smpc_gym.envs.rollout import rollout

    def run(**kw):
        env = gym.make("smpc_gym/Crosswind-v0")
        ag = SMPCAgent(env, p=0.9, tracking=False, **kw)
        ep = rollout(env, ag, 10003, info_keys=("clearance",), record_plans=True)
        return float(ep.infos["clearance"].min()), ep.plans, ag.solver_counts

    reference, _, _ = run(solver="osqp", eps=1e-5, receding_max_iter=4000, refine_max_iter=0)
    refined, plans, counts = run(solver="osqp")
    realtime, rt_plans, _ = run(solver="osqp", refine_max_iter=0)
    exact, ex_plans, ex_counts = run(solver="hybrid")
    assert abs(exact - reference) < 0.05 and exact > refined + 0.03
    assert max(pl.violation for pl in ex_plans if pl.status != "brake") <= 0.0101
    assert ex_counts.get("exact", 0) > 0
    assert realtime < refined - 0.03 and refined < reference + 0.02
    assert reference - refined < 0.16
    assert counts.get("refined", 0) > 0
    over = sum(pl.violation > 0.01 for pl in plans)
    # "inexact" counts solves, lower-p re-solves included
    assert over <= counts.get("inexact", 0) and over < 0.02 * len(plans)
    assert max(pl.violation for pl in rt_plans) > 0.02  # what the refinement removes


def test_correlated_forecast_error_propagation_matches_monte_carlo():
    """Sigma of the augmented recursion (bias, trend, AR(1) turbulence, location) equals the
    sample covariance of the linear model driven by sampled error paths; the independent-per-
    step model of the thesis underestimates it for a persistent bias."""
    from smpc_gym.planning.uncertainty import propagate_covariance_forecast

    rng = np.random.default_rng(1)
    p_bus = VEHICLE_PRESETS["bus"].as_array()
    T, dt = 60, 0.05
    A, B, E = lpv_matrices(np.full(T, 25.0), np.zeros(T), dt, p_bus, True)
    Ew = E * 0.5 * 1.225 * VEHICLE_PRESETS["bus"].side_area * VEHICLE_PRESETS["bus"].c_y_beta * 25
    K = np.zeros((2, 6))
    err = np.array([0.8, 0.3, 1.5, np.exp(-dt / 2.0)])
    c_loc = np.linspace(0.0, 2.0, T)
    sw = np.diag([1e-6, 1e-6, 1e-8, 1e-10, 1e-8, 1e-6])
    Sigma = propagate_covariance_forecast(A, B, K, sw, Ew, dt, err, c_loc,
                                          np.zeros((T + 1, 6, 6)))
    n = 20000
    b, g, z = (rng.standard_normal(n) * s for s in (err[0], err[1], 1.0))
    tau = np.zeros(n)
    x = np.zeros((n, 6))
    L = np.linalg.cholesky(sw)
    for k in range(T):
        omega = b + g * k * dt + tau + c_loc[k] * z
        x = x @ A[k].T + omega[:, None] * Ew[k] + rng.standard_normal((n, 6)) @ L.T
        tau = err[3] * tau + err[2] * np.sqrt(1 - err[3] ** 2) * rng.standard_normal(n)
    for i in (1, 4):  # vy, e_y
        assert np.std(x[:, i]) == pytest.approx(np.sqrt(Sigma[T, i, i]), rel=0.03)
    std_k = np.sqrt(err[0] ** 2 + (err[1] * dt * np.arange(T)) ** 2
                    + err[2] ** 2 * (1 - err[3] ** (2 * np.arange(T))) + c_loc ** 2)
    W = np.array([sw + s * s * np.outer(e, e) for s, e in zip(std_k, Ew, strict=True)])
    indep = propagate_covariance(A, B, K, W, np.zeros((T + 1, 6, 6)))
    assert indep[T, 4, 4] < 0.5 * Sigma[T, 4, 4]


def test_wind_forecast_std_enters_sigma():
    """Dropping the forecast's uncertainty shrinks the planned e_y spread on Crosswind: the
    wind term of Sigma is not negligible (it guards against deleting it)."""
    env, obs = _obs("smpc_gym/Crosswind-v0", seed=2, vehicle="bus")
    ag = SMPCAgent(env, p=0.9)
    inp = decode_observation(obs)
    inp.forecast_error = ag.forecast_error
    pl = SMPCPlanner(VEHICLE_PRESETS["bus"], 0.05, PlannerSettings(p=0.9))
    with_wind = pl.plan_single_horizon(inp).sigma[40, 4, 4]
    inp.wind_std = np.zeros_like(inp.wind_std)
    inp.forecast_error = None
    without = pl.plan_single_horizon(inp).sigma[40, 4, 4]
    assert with_wind > 2.0 * without
