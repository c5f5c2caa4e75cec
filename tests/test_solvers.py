"""QP solvers behind the backend protocol (PlannerSettings.solver): the same plans as a tight
independent reference (Clarabel at 1e-9) on captured closed-loop QPs, slack active included;
multipliers in one sign convention; named statuses; the fallback chain and reset determinism
per solver; a registered toy solver runs the planner and a suite."""

import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp
from test_planner import _drive  # one episode-driving helper for both files

import smpc_gym  # noqa: F401
from smpc_gym.agents import SMPCAgent, decode_observation
from smpc_gym.planning import PlannerSettings, SMPCPlanner
from smpc_gym.planning.backends import CheckedExact, QPBackend, QPResult, QPStatus
from smpc_gym.planning.backends.daqp import DAQPBackend
from smpc_gym.planning.backends.piqp import PIQPBackend
from smpc_gym.planning.qp import BIG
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
    """The planner's backend for the captured QP's size, its QP holding the captured values."""
    _, K, Ax, lo, up, q = cap
    be = pl.backend_for(K)
    qp = be.qp
    qp.Ax[:], qp.l[:], qp.u[:], qp.q[:] = Ax, lo, up, q
    return be


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_gives_the_reference_plan(captured, solver):
    """piqp: every captured QP to 1 mm of Clarabel's plan (states and slacks); hybrid: to 1 mm
    where OSQP's answer broke a constraint by more than 1 cm (PIQP solved it), otherwise
    every constraint within 1 cm; osqp at eps 1e-7: to 1 mm. The last QP has the slack
    active (> 0.5 m)."""
    eps = 1e-7 if solver == "osqp" else 1e-3
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(
        horizon=20, solver=solver, eps=eps, max_iter=200000))
    n_soft = n_exact = 0
    for i, cap in enumerate(captured):
        be = _load(pl, cap)
        qp, L = be.qp, be.qp.layout
        assert isinstance(be, QPBackend)
        ref = _clarabel(qp)
        n_soft += ref[L.road_slack:].max() > 1e-6
        be.reset()
        be.push()
        res = be.solve(budget=None if solver == "osqp" else 40, eps=eps)
        assert pl._usable(res), res.description
        X, Xr = res.x[:L.inputs], ref[:L.inputs]
        slack, slack_ref = res.x[L.road_slack:], ref[L.road_slack:]
        if i == len(captured) - 1:
            assert slack_ref.max() > 0.5  # the infeasible scene: the slack is active
        n_exact += "exact" in res.events
        if solver == "hybrid" and "exact" not in res.events:
            assert res.prim_res <= pl.cfg.refine_tolerance
            continue
        np.testing.assert_allclose(X.reshape(-1, 6)[:, 4:], Xr.reshape(-1, 6)[:, 4:], atol=1e-3)
        np.testing.assert_allclose(slack, slack_ref, atol=1e-3)
    if solver == "hybrid":
        assert n_exact >= 2  # PIQP did run (the slack-active QP at least)
    if solver == "daqp":  # DAQP's condensed optimum where no slack is active, else PIQP's
        assert n_exact == n_soft and 1 <= n_soft < len(captured)


def test_piqp_multipliers_in_osqp_convention(captured):
    """PIQP's duals mapped to OSQP's y satisfy OSQP's stationarity P z + q + A^T y = 0 (the
    hybrid's next OSQP solve is warm-started from them) and are deterministic."""
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(horizon=20, solver="piqp"))
    for cap in (captured[2], captured[-1]):
        qp = _load(pl, cap).qp
        ex = PIQPBackend(qp)
        r = ex.solve()
        assert r.status is QPStatus.SOLVED and r.exact_iter > 0 and r.prim_res < 1e-6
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


class _Scripted:
    """A backend whose solves succeed or fall short of 1 cm as a script says (True: a
    violation of 1 mm), counting its pushes and solves."""

    def __init__(self, script=None):
        self.qp, self.script, self.solves, self.pushes = None, script, 0, 0

    def push(self):
        self.pushes += 1

    def reset(self):
        pass

    def solve(self, warm_x=None, warm_y=None, budget=None, eps=None):
        good = True if self.script is None else self.script(self.solves)
        self.solves += 1
        return QPResult(x=np.zeros(3), y=np.zeros(2), status=QPStatus.SOLVED, iter=40,
                        prim_res=1e-3 if good else 0.5)


def _asked(be, first, n):
    """Run ``n`` solves; whether ``first`` was asked on each (and every answer usable)."""
    asked = []
    for _ in range(n):
        be.push()
        k = first.solves
        res = be.solve(budget=40)
        asked.append(first.solves > k)
        assert res.prim_res <= 0.01
        assert ("skipped_first" in res.events) == (not asked[-1])
    return asked


def test_the_hybrid_stops_asking_a_first_order_solver_that_keeps_falling_short():
    """OSQP's stand-in falls short on its first ten solves, then meets the tolerance: after
    eight misses the average of its success is below 0.2 and the exact solver answers alone,
    the first-order one asked on every 8th solve; its first success lifts the average above
    0.2 and it is asked on every solve again. The values reach it only when it is asked; a
    burst of five misses never stops it being asked; reset forgets the average."""
    first, exact = _Scripted(lambda k: k >= 10), _Scripted()
    be = CheckedExact(first, exact, refine_tolerance=0.01, slack_tolerance=0.05)
    asked = _asked(be, first, 60)
    probes = [i for i, a in enumerate(asked) if a]
    assert probes[:12] == [*range(8), 15, 23, 31, 32]
    assert all(asked[31:])
    assert first.pushes == first.solves  # pushed only when asked
    assert exact.solves == 31  # every solve before the first success
    stuck = _Scripted(lambda k: False)
    be = CheckedExact(stuck, _Scripted(), 0.01, 0.05)
    assert _asked(be, stuck, 10)[8:] == [False, False]  # skipping after eight misses
    be.reset()
    assert be.success_rate == 1.0 and _asked(be, stuck, 1) == [True]  # asked again at once
    burst = _Scripted(lambda k: not 10 <= k < 15)
    assert all(_asked(CheckedExact(burst, _Scripted(), 0.01, 0.05), burst, 40))


@pytest.mark.parametrize("solver", ("piqp", "hybrid"))
def test_a_piqp_failure_is_a_status_not_an_exception(solver, monkeypatch):
    """PIQP raising inside a control loop: the solve becomes status "unsolved" with a NaN
    solution and the plan brakes (or, in the hybrid, keeps a usable OSQP answer)."""
    import piqp

    calls = []

    def boom(self):
        calls.append(1)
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
    if solver == "piqp":
        assert ag.last_plan.solver_status.startswith(QPStatus.UNSOLVED.value)
    else:  # every exact attempt counted, also where OSQP's answer was kept
        assert ag.solver_counts["exact"] == len(calls) > 0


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


def test_the_hybrid_takes_its_skip_threshold_from_the_settings():
    from smpc_gym.planning.backends import hybrid_solver

    qp = _random_horizon_qp(np.random.default_rng(0))
    assert hybrid_solver(qp, PlannerSettings()).skip_below == 0.2
    assert hybrid_solver(qp, PlannerSettings(hybrid_skip_below=0.0)).skip_below == 0.0
    stuck = _Scripted(lambda k: False)  # at 0, a solver that always misses is still asked
    assert all(_asked(CheckedExact(stuck, _Scripted(), 0.01, 0.05, skip_below=0.0), stuck, 30))


def test_bad_solver_name():
    with pytest.raises(ValueError, match="solver must be one of"):
        PlannerSettings(solver="gurobi")


def _random_horizon_qp(rng, T=12, K=2):
    """A HorizonQP with random stable-ish stage matrices, costs and bounds (no slack needed:
    the obstacle rows are loose), filled through the same index maps as the planner."""
    from smpc_gym.planning.qp import HorizonQP, QPWeights

    qp = HorizonQP(T, K, QPWeights(), [-0.5, -6.0], [0.5, 3.0], [0.05, 0.5])
    L, ix = qp.layout, qp.index
    for k in range(T):
        A = np.eye(6) + 0.05 * rng.standard_normal((6, 6))
        B = 0.1 * rng.standard_normal((6, 2))
        qp.Ax[ix.a[k]] = -A
        qp.Ax[ix.b[k]] = -B
        c = 0.05 * rng.standard_normal(6)
        r = L.dynamics + 6 * k
        qp.l[r:r + 6] = qp.u[r:r + 6] = c
    x0 = rng.standard_normal(6)
    qp.l[L.block("initial")] = qp.u[L.block("initial")] = x0
    du = np.tile([0.05, 0.5], T)
    qp.l[L.block("input_rate")] = -du
    qp.u[L.block("input_rate")] = du
    qp.q[L.block("states")] = rng.standard_normal(L.inputs)
    qp.q[L.block("inputs")] = rng.standard_normal(L.road_slack - L.inputs)
    for j in range(K):
        qp.Ax[ix.obstacle_s[j]] = rng.standard_normal(T)
        qp.Ax[ix.obstacle_ey[j]] = rng.standard_normal(T)
        qp.l[L.obstacle + j * T:L.obstacle + (j + 1) * T] = -1e3
    return qp


def test_condensed_qp_has_the_sparse_qp_optimum_on_random_instances():
    """DAQP on the condensed QP (states eliminated by the compiled recursion) gives the
    optimum Clarabel (1e-9) finds on the full sparse QP, to 1e-4, on random instances; its states
    meet the dynamics rows to 1e-9; the input boxes are active somewhere (a real QP)."""
    rng = np.random.default_rng(0)
    n_active = 0
    for _ in range(8):
        qp = _random_horizon_qp(rng)
        be = DAQPBackend(qp, PIQPBackend(qp))
        res = be.solve()
        assert res.status is QPStatus.SOLVED and not res.events and be.fallbacks == 0
        ref = _clarabel(qp)
        np.testing.assert_allclose(res.x, ref, atol=1e-4)
        assert res.prim_res < 1e-9
        U = res.x[qp.layout.block("inputs")]
        n_active += int(np.sum(np.isclose(np.abs(U), np.tile([0.5, 6.0], qp.T))
                               | np.isclose(U, np.tile([0.5, 3.0], qp.T))))
    assert n_active > 0


def test_daqp_warm_start_from_the_shifted_active_set_gives_the_cold_optimum(captured):
    """The active set of the previous solve as DAQP's initial working set (what the planner
    hands it) changes the work, not the answer; a DAQP error falls back to PIQP."""
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(horizon=20, solver="daqp"))
    prev = None
    for cap in captured[:-1]:
        be = _load(pl, cap)
        qp = be.qp
        cold = be.solve()
        if "exact" in cold.events:
            continue
        if prev is not None:
            warm = be.solve(warm_y=qp.shifted_dual(prev.y, qp.K, True))
            np.testing.assert_allclose(warm.x, cold.x, atol=1e-7)
        prev = cold
    assert prev is not None

    def boom(*a, **k):
        raise RuntimeError("injected")

    qp = _load(pl, captured[0]).qp
    be = DAQPBackend(qp, PIQPBackend(qp))
    be._daqp = type("Broken", (), {"solve": staticmethod(boom)})
    r = be.solve()
    assert r.status is QPStatus.SOLVED and "injected" in r.detail and be.fallbacks == 1
    assert r.events == ("exact",)


def test_the_layout_names_every_block_where_the_matrix_has_it():
    """QPLayout against the assembled A: each named row block touches exactly the columns its
    rows are about (dynamics: x_k, x_{k+1}, u_k; road and comfort: e_y / r of x_{k+1} and the
    road slack; obstacles: s, e_y and their own slack; slack rows: one slack each), and the
    blocks tile A's rows and columns."""
    from smpc_gym.planning.layout import COLUMN_BLOCKS, ROW_BLOCKS
    from smpc_gym.planning.qp import HorizonQP, QPWeights
    from smpc_gym.vehicle.dynamics import EY, NX, R, S

    T, K = 7, 3
    qp = HorizonQP(T, K, QPWeights(), [-0.5, -6.0], [0.5, 3.0], [0.05, 0.5])
    L, A = qp.layout, qp.A.tocsr()
    assert A.shape == (L.n_rows, L.n_vars)
    rows = [L.block(b) for b in ROW_BLOCKS]
    cols = [L.block(b) for b in COLUMN_BLOCKS]
    for blocks, n in ((rows, L.n_rows), (cols, L.n_vars)):
        assert blocks[0].start == 0 and blocks[-1].stop == n
        assert all(a.stop == b.start for a, b in zip(blocks, blocks[1:], strict=False))

    def touched(r):
        return set(A.indices[A.indptr[r]:A.indptr[r + 1]])

    for i in range(NX):
        assert touched(L.initial + i) == {L.state(0, i)}
    for k in range(T):
        for i in range(NX):
            c = touched(L.dynamics + NX * k + i)
            assert L.state(k + 1, i) in c
            assert c <= {L.state(k + 1, i), *(L.state(k, j) for j in range(NX)),
                         L.input(k, 0), L.input(k, 1)}
        for j in range(2):
            assert touched(L.input_box + 2 * k + j) == {L.input(k, j)}
            assert touched(L.input_rate + 2 * k + j) == (
                {L.input(k, j)} | ({L.input(k - 1, j)} if k else set()))
        for r in (L.road + 2 * k, L.road + 2 * k + 1):
            assert touched(r) == {L.state(k + 1, EY), L.road_slack + k}
        for r in (L.comfort + 2 * k, L.comfort + 2 * k + 1):
            assert touched(r) == {L.state(k + 1, R), L.road_slack + k}
        for j in range(K):
            assert touched(L.obstacle + j * T + k) == {
                L.state(k + 1, S), L.state(k + 1, EY), L.obstacle_slack + j * T + k}
    for c in range(L.road_slack, L.n_vars):
        assert touched(L.slack + c - L.road_slack) == {c}
    X, U, er, eo = L.split(np.arange(L.n_vars, dtype=float))
    assert X[2, EY] == L.state(2, EY) and U[3, 1] == L.input(3, 1)
    assert er[0] == L.road_slack and eo[1, 0] == L.obstacle_slack + T
    with pytest.raises(ValueError, match="unknown QP block 'rows'; rows: "):
        L.block("rows")
    assert qp.index.rows == L.rows()


@pytest.mark.parametrize("solver", SOLVERS)
def test_solving_leaves_the_shared_matrices_as_built(solver):
    """P and A (shared by every QP of one shape) keep their values through set-up, matrix
    updates and solves of every backend. osqp-python keeps the matrices it is set up with and
    overwrites their data on each update; handed the shared ones it rescaled every other QP's
    P."""
    env = gym.make("smpc_gym/Crosswind-v1", obstacles=[{"s0": 45.0}])
    ag = SMPCAgent(env, horizon=20, solver=solver)
    obs, _ = env.reset(seed=0)
    ag.predict(obs)
    qp = ag.planners[0].qp
    P0, A0 = qp.P.data.copy(), qp.A.data.copy()
    for _ in range(15):
        a, _ = ag.predict(obs)
        obs, *_ = env.step(a)
    np.testing.assert_array_equal(qp.P.data, P0)
    np.testing.assert_array_equal(qp.A.data, A0)
    np.testing.assert_array_equal(qp.P.data, qp._build_P().data)


def test_statuses_are_named_and_a_failed_solve_is_a_result():
    """OSQP stopped by a budget of 1 iteration reports MAX_ITER; non-finite data makes every
    backend return UNSOLVED (or its fallback's result) with the solver's words, not raise."""
    from smpc_gym.planning.backends import OSQPBackend

    rng = np.random.default_rng(1)
    qp = _random_horizon_qp(rng)
    be = OSQPBackend(qp)
    be.push()
    assert be.solve(budget=1).status is QPStatus.MAX_ITER
    assert be.solve().status is QPStatus.SOLVED
    qp.q[0] = np.nan
    ex = PIQPBackend(qp).solve()
    assert ex.status is QPStatus.UNSOLVED and "non-finite" in ex.detail
    assert np.isnan(ex.x).all() and ex.description.startswith("unsolved (piqp error")


class CountingBackend:
    """A toy solver: PIQP, counting its solves (module level, so a benchmark worker process
    imports it by name)."""

    solves = 0

    def __init__(self, qp, settings):
        self.qp, self.inner = qp, PIQPBackend(qp, eps=settings.exact_eps)

    def push(self):
        self.inner.push()

    def reset(self):
        self.inner.reset()

    def solve(self, warm_x=None, warm_y=None, budget=None, eps=None):
        CountingBackend.solves += 1
        return self.inner.solve()


def counting_smpc(env, scenario, config):
    """Agent entry point: the SMPC on the toy solver (module level, for worker processes)."""
    return SMPCAgent(env, horizon=30, solver="counting")


def test_a_registered_solver_runs_the_planner_and_a_suite(tmp_path):
    """One registration makes a backend a PlannerSettings.solver: it drives the planner (the
    same plans as the solver it wraps) and a suite's SMPC agent in a benchmark worker
    process; unknown solver names list the registered ones."""
    import yaml

    from smpc_gym import registry
    from smpc_gym.benchmark import load_suite, run_suite

    with registry.isolated():
        registry.register_solver("counting", CountingBackend)
        assert "counting" in registry.solver_names()
        env = gym.make("smpc_gym/Crosswind-v1", obstacles=[{"s0": 50.0}])
        toy = _drive(SMPCAgent(env, horizon=30, solver="counting"), env, 2, 20)
        assert CountingBackend.solves >= 20
        np.testing.assert_array_equal(toy, _drive(SMPCAgent(env, horizon=30, solver="piqp"),
                                                  env, 2, 20))
        path = tmp_path / "suite.yaml"
        path.write_text(yaml.safe_dump({
            "name": "toy_solver", "seeds": [3],
            "scenarios": [{"Short": {"id": "smpc_gym/StaticObstacle-v1",
                                     "kwargs": {"max_episode_steps": 15}}}],
            "agents": ["smpc_counting"]}))
        registry.register_agent("smpc_counting", counting_smpc)
        rows = run_suite(load_suite(path), tmp_path / "run", workers=1, progress=False)
        assert [(r["status"], int(r["steps"])) for r in rows] == [("ok", 15)]
        with pytest.raises(ValueError, match=r"no solver registered as 'counting'"):
            registry.unregister_solver("counting")
            registry.unregister_solver("counting")
    with pytest.raises(ValueError, match=r"solver must be one of \['hybrid', 'osqp', 'piqp', "
                                         r"'daqp'\], got 'counting'"):
        PlannerSettings(solver="counting")
