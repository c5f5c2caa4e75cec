"""QP solver paths (PlannerSettings.solver): the same plans as a tight independent reference
(Clarabel at 1e-9) on captured closed-loop QPs, slack active included; multipliers in OSQP's
convention; the fallback chain and reset determinism per solver."""

import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp
from test_planner import _drive  # one episode-driving helper for both files

import smpc_gym  # noqa: F401
from smpc_gym.agents import SMPCAgent, decode_observation
from smpc_gym.planning import PlannerSettings, SMPCPlanner
from smpc_gym.planning.qp import BIG
from smpc_gym.planning.solvers import PIQPBackend
from smpc_gym.vehicle import VEHICLE_PRESETS

SOLVERS = ("osqp", "piqp", "hybrid", "daqp")


def _clarabel(qp) -> np.ndarray:
    """The QP's present values solved by Clarabel to 1e-9."""
    clarabel = pytest.importorskip("clarabel")
    A, lo, up, q = qp.rebuild_matrices()
    P = sp.triu(qp.P) + sp.triu(qp.P, 1).T
    eq = np.isclose(lo, up)
    iu, il = ~eq & (up < BIG / 2), ~eq & (lo > -BIG / 2)
    Acl = sp.vstack([A[eq], A[iu], -A[il]]).tocsc()
    b = np.r_[lo[eq], up[iu], -lo[il]]
    cones = [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(iu.sum()
                                                                               + il.sum()))]
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-9
    sol = clarabel.DefaultSolver(P.tocsc(), q, Acl, b, cones, s).solve()
    assert "Solved" in str(sol.status)
    return np.asarray(sol.x)


@pytest.fixture(scope="module")
def captured():
    """QPs captured from a closed-loop avoidance (T = 20, Crosswind-v0, one obstacle) and an
    infeasible scene (an obstacle across the road: the obstacle slack is active)."""
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=[{"s0": 45.0}])
    ag = SMPCAgent(env, p=0.9, horizon=20)
    obs, _ = env.reset(seed=0)
    caps = []
    for k in range(70):
        a, _ = ag.predict(obs)
        qp = ag.planners[0].qp
        if k % 7 == 3:
            caps.append((obs, qp.K, qp.Ax.copy(), qp.l.copy(), qp.u.copy(), qp.q.copy()))
        obs, *_ = env.step(a)
    env2 = gym.make("smpc_gym/StaticObstacle-v0", obstacles=[{"s0": 12.0, "e_y": 1.75,
                                                              "width": 12.0}])
    obs2, _ = env2.reset(seed=0)
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(horizon=20, p=0.99,
                                                                   fallback=()))
    plan = pl.plan_single_horizon(decode_observation(obs2))
    assert plan.status == "soft"
    qp = pl.qp
    caps.append((obs2, qp.K, qp.Ax.copy(), qp.l.copy(), qp.u.copy(), qp.q.copy()))
    return caps


def _load(pl: SMPCPlanner, cap):
    _, K, Ax, lo, up, q = cap
    qp = pl._qp_for(K)
    qp.Ax[:], qp.l[:], qp.u[:], qp.q[:] = Ax, lo, up, q
    pl.qp = qp
    return qp


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_gives_the_reference_plan(captured, solver):
    """piqp: every captured QP to 1 mm of Clarabel's plan (states and slacks); hybrid: to 1 mm
    where OSQP's answer broke a constraint by more than 1 cm (PIQP solved it), otherwise
    every constraint within 1 cm; osqp at eps 1e-7: to 1 mm. The last QP has the slack
    active (> 0.5 m)."""
    eps = 1e-7 if solver == "osqp" else 1e-3
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(
        horizon=20, solver=solver, eps=eps, max_iter=200000))
    n_soft = 0
    for i, cap in enumerate(captured):
        qp = _load(pl, cap)
        ref = _clarabel(qp)
        n_soft += ref[qp.ier:].max() > 1e-6
        if solver not in ("piqp", "daqp"):
            qp.reset()
            qp.push()
        n_exact = pl.solver_counts["exact"]
        res = pl._solve(qp, None, None, None if solver == "osqp" else 40)
        assert pl._usable(res), res.status
        X, Xr = res.x[:qp.iu], ref[:qp.iu]
        slack, slack_ref = res.x[qp.ier:], ref[qp.ier:]
        if i == len(captured) - 1:
            assert slack_ref.max() > 0.5  # the infeasible scene: the slack is active
        if solver == "hybrid" and pl.solver_counts["exact"] == n_exact:
            assert res.prim_res <= pl.cfg.refine_tolerance
            continue
        np.testing.assert_allclose(X.reshape(-1, 6)[:, 4:], Xr.reshape(-1, 6)[:, 4:], atol=1e-3)
        np.testing.assert_allclose(slack, slack_ref, atol=1e-3)
    if solver == "hybrid":
        assert pl.solver_counts["exact"] >= 2  # PIQP did run (the slack-active QP at least)
    if solver == "daqp":  # DAQP's condensed optimum where no slack is active, else PIQP's
        assert pl.solver_counts["exact"] == n_soft and 1 <= n_soft < len(captured)


def test_piqp_multipliers_in_osqp_convention(captured):
    """PIQP's duals mapped to OSQP's y satisfy OSQP's stationarity P z + q + A^T y = 0 (the
    hybrid's next OSQP solve is warm-started from them) and are deterministic."""
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(horizon=20, solver="piqp"))
    for cap in (captured[2], captured[-1]):
        qp = _load(pl, cap)
        ex = PIQPBackend(qp)
        r = ex.solve()
        assert r.status_val == 1 and r.exact_iter > 0 and r.prim_res < 1e-6
        A, *_ = qp.rebuild_matrices()
        P = qp.P + sp.triu(qp.P, 1).T
        grad = P @ r.x + qp.q
        assert np.abs(grad + A.T @ r.y).max() < 1e-5 * max(1.0, np.abs(grad).max())
        ex.reset()
        np.testing.assert_array_equal(ex.solve().x, r.x)


@pytest.mark.parametrize("solver", SOLVERS)
def test_fallback_chain_with_each_solver(solver):
    """An obstacle across the whole road: every solver goes down the same chain (soft, then a
    lower-p re-solve, then braking) and gives finite inputs."""
    env = gym.make("smpc_gym/StaticObstacle-v0", obstacles=[{"s0": 12.0, "e_y": 1.75,
                                                             "width": 12.0}])
    obs, _ = env.reset(seed=0)
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(p=0.99, solver=solver))
    plan = pl.step(decode_observation(obs))
    assert plan.status in ("soft", "lower_p", "brake")
    assert np.all(np.isfinite(plan.inputs)) and sum(pl.counts.values()) == 1


@pytest.mark.parametrize("solver", ("piqp", "hybrid"))
def test_a_piqp_failure_is_a_status_not_an_exception(solver, monkeypatch):
    """PIQP raising inside a control loop: the solve becomes status "unsolved" with a NaN
    solution and the plan brakes (or, in the hybrid, keeps a usable OSQP answer)."""
    import piqp

    def boom(self):
        raise RuntimeError("injected")

    monkeypatch.setattr(piqp.SparseSolver, "solve", boom)
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=[{"s0": 60.0}])
    ag = SMPCAgent(env, p=0.9, horizon=20, solver=solver, receding_max_iter=2)
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        a, _ = ag.predict(obs)
        assert np.all(np.isfinite(a))
        obs, *_ = env.step(a)
    assert ag.status_counts.get("brake", 0) > 0
    assert "injected" in ag.last_plan.solver_status or solver == "hybrid"


@pytest.mark.parametrize("solver", SOLVERS)
def test_reset_determinism_per_solver(solver):
    """After reset() an agent that drove another episode acts exactly as a fresh one: OSQP's
    warm start and scaling and PIQP's preconditioner are all fixed by the episode."""
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=[{"s0": 50.0}])
    used = SMPCAgent(env, horizon=30, solver=solver)
    _drive(used, env, 1, 50)
    used.reset()
    again = _drive(used, env, 3, 50)
    fresh = _drive(SMPCAgent(env, horizon=30, solver=solver), env, 3, 50)
    np.testing.assert_array_equal(again, fresh)


def test_bad_solver_name():
    with pytest.raises(ValueError, match="solver must be one of"):
        PlannerSettings(solver="gurobi")


def _random_horizon_qp(rng, T=12, K=2):
    """A HorizonQP with random stable-ish stage matrices, costs and bounds (no slack needed:
    the obstacle rows are loose), filled through the same index maps as the planner."""
    from smpc_gym.planning.qp import HorizonQP, QPWeights

    qp = HorizonQP(T, K, QPWeights(), [-0.5, -6.0], [0.5, 3.0], [0.05, 0.5])
    for k in range(T):
        A = np.eye(6) + 0.05 * rng.standard_normal((6, 6))
        B = 0.1 * rng.standard_normal((6, 2))
        qp.Ax[qp.a_idx[k]] = -A
        qp.Ax[qp.b_idx[k]] = -B
        c = 0.05 * rng.standard_normal(6)
        r = qp.r_dyn + 6 * k
        qp.l[r:r + 6] = qp.u[r:r + 6] = c
    x0 = rng.standard_normal(6)
    qp.l[:6] = qp.u[:6] = x0
    du = np.tile([0.05, 0.5], T)
    qp.l[qp.r_rate:qp.r_road] = -du
    qp.u[qp.r_rate:qp.r_road] = du
    qp.q[:qp.iu] = rng.standard_normal(qp.iu)
    qp.q[qp.iu:qp.ier] = rng.standard_normal(qp.ier - qp.iu)
    for j in range(K):
        qp.Ax[qp.os_idx[j]] = rng.standard_normal(T)
        qp.Ax[qp.oe_idx[j]] = rng.standard_normal(T)
        qp.l[qp.r_obs + j * T:qp.r_obs + (j + 1) * T] = -1e3
    return qp


def test_condensed_qp_has_the_sparse_qp_optimum_on_random_instances():
    """DAQP on the condensed QP (states eliminated by the compiled recursion) gives the
    optimum Clarabel (1e-9) finds on the full sparse QP, to 1e-4, on random instances; its states
    meet the dynamics rows to 1e-9; the input boxes are active somewhere (a real QP)."""
    from smpc_gym.planning.solvers import DAQPBackend

    rng = np.random.default_rng(0)
    n_active = 0
    for _ in range(8):
        qp = _random_horizon_qp(rng)
        be = DAQPBackend(qp, PIQPBackend(qp))
        res = be.solve()
        assert res.status == "solved (daqp)" and be.fallbacks == 0
        ref = _clarabel(qp)
        np.testing.assert_allclose(res.x, ref, atol=1e-4)
        assert res.prim_res < 1e-9
        U = res.x[qp.iu:qp.ier]
        n_active += int(np.sum(np.isclose(np.abs(U), np.tile([0.5, 6.0], qp.T))
                               | np.isclose(U, np.tile([0.5, 3.0], qp.T))))
    assert n_active > 0


def test_daqp_warm_start_from_the_shifted_active_set_gives_the_cold_optimum(captured):
    """The active set of the previous solve as DAQP's initial working set (what the planner
    hands it) changes the work, not the answer; a DAQP error falls back to PIQP."""
    from smpc_gym.planning.solvers import DAQPBackend

    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(horizon=20, solver="daqp"))
    prev = None
    for cap in captured[:-1]:
        qp = _load(pl, cap)
        be = pl._condensed[qp.K]
        cold = be.solve()
        if cold.status != "solved (daqp)":
            continue
        if prev is not None:
            warm = be.solve(qp.shifted_dual(prev.y, qp.K, True))
            np.testing.assert_allclose(warm.x, cold.x, atol=1e-7)
        prev = cold
    assert prev is not None

    def boom(*a, **k):
        raise RuntimeError("injected")

    qp = _load(pl, captured[0])
    be = DAQPBackend(qp, PIQPBackend(qp))
    be._daqp = type("Broken", (), {"solve": staticmethod(boom)})
    r = be.solve()
    assert r.status_val == 1 and "injected" in r.status and be.fallbacks == 1
