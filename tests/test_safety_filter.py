"""The SMPC as a predictive safety filter: unsafe proposals are modified into plans that meet
the planner's constraints, safe ones pass bit for bit, and a random policy behind the filter
collides no more often than the SMPC."""

import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp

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


# --- the modified step: a fixed P, the same plan as the re-weighted QP, one status per step ----
class _SpySolver:
    """piqp.SparseSolver that records which data each setup / update call passes."""

    calls: list[tuple[str, tuple[str, ...]]] = []

    def __init__(self, real):
        self._s = real()

    @property
    def settings(self):
        return self._s.settings

    @property
    def result(self):
        return self._s.result

    def setup(self, P, *args, **kw):
        _SpySolver.calls.append(("setup", ("P",)))
        return self._s.setup(P, *args, **kw)

    def update(self, **kw):
        _SpySolver.calls.append(("update", tuple(sorted(kw))))
        return self._s.update(**kw)

    def solve(self):
        return self._s.solve()


@pytest.fixture(scope="module")
def modified_run():
    """The lane keeper behind the filter on StaticObstacle-v0 (seed 10000) for 100 steps: it
    drives into the obstacle, so steps 65-100 hold filtered and fallback ones. Recorded: each
    step's outcome, what every OSQP matrix update and PIQP setup / update was handed, each
    QP's P at construction, and every solve of a re-weighted QP (its data, result and the
    proposal it was solved for)."""
    import piqp

    from smpc_gym.planning import smpc
    from smpc_gym.planning.backends import OSQPBackend
    from smpc_gym.planning.qp import HorizonQP

    rec = {"sent": [], "built": {}, "caps": [], "targets": []}
    real = piqp.SparseSolver
    update_mat, init = OSQPBackend.update_matrices, HorizonQP.__init__
    iterate, set_first = smpc.SMPCPlanner._iterate, smpc.SMPCPlanner.set_first_input

    def spy_mat(self, Px, Ax, **vectors):
        rec["sent"].append((id(self.qp), Px is not None))
        return update_mat(self, Px, Ax, **vectors)

    def keep(self, *args, **kw):
        init(self, *args, **kw)
        rec["built"][id(self)] = self.P.data.copy()

    def spy_solve(self, *args, **kw):
        res, extra = iterate(self, *args, **kw)
        if self._dist_on:
            qp = self.qp
            A, lo, up, q = qp.rebuild_matrices()
            rec["caps"].append((qp.K, A, lo, up, q, res, rec["targets"][-1]))
        return res, extra

    def spy_set(self, pin=None, target=None, weight=None):
        rec["targets"].append(None if target is None else np.array(target))
        return set_first(self, pin, target, weight)

    _SpySolver.calls = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(piqp, "SparseSolver", lambda: _SpySolver(real))
        mp.setattr(OSQPBackend, "update_matrices", spy_mat)
        mp.setattr(HorizonQP, "__init__", keep)
        mp.setattr(smpc.SMPCPlanner, "_iterate", spy_solve)
        mp.setattr(smpc.SMPCPlanner, "set_first_input", spy_set)
        env = gym.make("smpc_gym/StaticObstacle-v0")
        sf = SafetyFilterAgent(LaneKeepingAgent(env), env)
        obs, _ = env.reset(seed=10000)
        kinds = []
        for _ in range(100):
            before = dict(sf.stats)
            a, _ = sf.predict(obs)
            kinds.append(next(k for k in sf.stats if sf.stats[k] != before.get(k, 0)))
            obs, _, terminated, truncated, _ = env.step(a)
            assert not (terminated or truncated)
    assert "filtered" in kinds and "fallback" in kinds
    rec.update(sf=sf, kinds=kinds, piqp=list(_SpySolver.calls))
    return rec


@pytest.mark.slow
def test_a_modified_step_leaves_P_as_set_up(modified_run):
    """P is written once per QP and episode (the scaling's first push, PIQP's setup); the
    steps after it, filtered and fallback ones included, hand OSQP only A (and q, l, u) and
    PIQP no P. The re-weighted QPs' P is the planner's own with u_0's R replaced by W, from
    their set-up on, and no QP's P values change."""
    sf, sent, calls = modified_run["sf"], modified_run["sent"], modified_run["piqp"]
    pl = sf.planners[0]
    own = {k: be.qp for k, be in pl.backends().items()}
    dist = {k: be.qp for k, be in pl.backends(distance=True).items()}
    qps = [*own.values(), *dist.values()]
    assert {id(q) for q in dist.values()} & {i for i, _ in sent}  # they did solve
    for q in qps:  # P at most once per QP (one episode here): the calibration
        assert sum(p for i, p in sent if i == id(q)) <= 1
    assert sum(p for _, p in sent) < 0.1 * len(sent)
    assert calls and all("P" not in keys for what, keys in calls if what == "update")
    assert sum(what == "setup" for what, _ in calls) <= len(qps)
    w = np.asarray(sf.settings.weights.r)
    for k, dq in dist.items():  # the planner's P, u_0's R (only) replaced by W
        diff = (dq.P - own[k].P).tocoo()
        iu = dq.layout.inputs
        assert set(zip(diff.row, diff.col, strict=True)) == {(iu, iu), (iu + 1, iu + 1)}
        np.testing.assert_allclose(diff.data, 2 * sf.weight - 2 * w, rtol=1e-12)
    for q in qps:  # and the values stayed as built
        np.testing.assert_array_equal(q.P.data, modified_run["built"][id(q)])


def _clarabel_qp(P, q, A, lo, up) -> np.ndarray:
    """min 0.5 z'Pz + q'z s.t. lo <= Az <= up (P upper triangle) by Clarabel to 1e-9."""
    from smpc_gym.planning.qp import BIG

    clarabel = pytest.importorskip("clarabel")
    Pf = (sp.triu(P) + sp.triu(P, 1).T).tocsc()
    eq = np.isclose(lo, up)
    iu, il = ~eq & (up < BIG / 2), ~eq & (lo > -BIG / 2)
    Acl = sp.vstack([A[eq], A[iu], -A[il]]).tocsc()
    b = np.r_[lo[eq], up[iu], -lo[il]]
    cones = [clarabel.ZeroConeT(int(eq.sum())),
             clarabel.NonnegativeConeT(int(iu.sum() + il.sum()))]
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-9
    sol = clarabel.DefaultSolver(Pf, q, Acl, b, cones, s).solve()
    assert "Solved" in str(sol.status)
    return np.asarray(sol.x)


@pytest.mark.slow
def test_a_filtered_step_solves_the_reweighted_qp(modified_run):
    """Each solve of the re-weighted first input, captured in closed loop, has the optimum of
    the QP written as before: the planner's own P with u_0's diagonal moved by 2 (W - R) and
    q's u_0 entries -2 Rd u_prev - 2 W u_proposed (Clarabel on those matrices). PIQP's plans:
    u_0 to 1e-4 (rad, m/s^2; the states to 1 mm, the cost to 1e-8); OSQP's the cost to 1 %
    with every constraint met to 1 cm."""
    sf, kinds, caps = modified_run["sf"], modified_run["kinds"], modified_run["caps"]
    pl, w = sf.planners[0], sf.settings.weights
    assert len(caps) >= kinds.count("filtered") + kinds.count("fallback")
    checked = {"piqp": 0, "osqp": 0}
    for K, A, lo, up, q, res, target in caps:
        own = pl.backend_for(K).qp
        iu, r_rate = own.layout.inputs, own.layout.input_rate
        P_old = own.P.tolil()  # the formulation that moved P's u_0 entries at every such step
        for j in range(2):
            P_old[iu + j, iu + j] += 2.0 * (sf.weight[j] - w.r[j])
        # q: the stage values' u_0 entries (-2 Rd u_prev, u_prev the rate rows' centre)
        u_prev = 0.5 * (lo[r_rate:r_rate + 2] + up[r_rate:r_rate + 2])
        np.testing.assert_allclose(q[iu:iu + 2], -2 * np.asarray(w.rd) * u_prev
                                   - 2 * sf.weight * target, rtol=1e-9, atol=1e-9)
        if not np.isfinite(res.x).all() or not res.status.converged:
            continue
        Pf = sp.csc_matrix(P_old)
        ref = _clarabel_qp(Pf, q, A, lo, up)
        Pfull = Pf + sp.triu(Pf, 1).T
        cost = [0.5 * z @ (Pfull @ z) + q @ z for z in (res.x, ref)]
        gap = (cost[0] - cost[1]) / abs(cost[1])
        exact = res.exact_iter > 0
        if exact:
            np.testing.assert_allclose(res.x[iu:iu + 2], ref[iu:iu + 2], atol=1e-4)  # u_0
            np.testing.assert_allclose(res.x[:iu], ref[:iu], atol=1e-3)  # the states
            assert abs(gap) < 1e-8
        else:  # OSQP's answer, used where it meets every constraint to 1 cm: what ADMM at
            # eps 1e-3 guarantees is the cost, not u_0 (the cost can be flat in delta_f to
            # 5e-4 over 5 % of its range); the formulation is checked on the exact solves
            assert res.prim_res <= pl.cfg.refine_tolerance
            assert abs(gap) < 1e-2
        checked["piqp" if exact else "osqp"] += 1
    assert checked["piqp"] >= 5


@pytest.mark.slow
def test_status_counts_are_one_per_step_the_kept_plans(modified_run):
    """Trial plans (the pinned and the re-weighted solve of a modified step) are discarded
    with their counts: status_counts hold one plan per step, the one applied, as do
    filter_counts; a plan below p ("lower_p") comes only from the planner's own fallback."""
    sf, kinds = modified_run["sf"], modified_run["kinds"]
    counts = sf.status_counts
    assert sum(counts.values()) == len(kinds) == sum(sf.filter_counts.values())
    assert 0 < counts.get("lower_p", 0) <= kinds.count("fallback")


def test_trial_steps_and_first_input_arguments_are_checked():
    env = gym.make("smpc_gym/StaticObstacle-v0")
    sf = SafetyFilterAgent(LaneKeepingAgent(env), env)
    obs, _ = env.reset(seed=0)
    sf.predict(obs)
    pl = sf.planners[0]
    with pytest.raises(ValueError, match="pinned first input"):  # nothing to certify
        pl.step(sf.inputs[0], certify=True)
    with pytest.raises(ValueError, match="certify must be True or False"):
        SafetyFilterAgent(LaneKeepingAgent(env), env, certify="yes")
    with pytest.raises(ValueError, match="distance weight"):
        pl.set_first_input(target=np.zeros(2))
    with pytest.raises(ValueError, match="fallback"):
        pl.step(sf._planner_input(0, obs), fallback=("brakes",))
    with pytest.raises(ValueError, match="first_weight"):
        pl.backend_for(1).qp.set_first_input(target=np.zeros(2))
    pl.set_first_input()


def test_a_trial_step_is_undone_when_the_obstacle_count_changes():
    """A discarded trial on a step with one more obstacle slot (another QP size) leaves the
    planner on the QP its kept plan belongs to: the next attempt shifts that plan (a QP of
    the wrong size raised IndexError, or shifted a plan of another layout)."""
    env = gym.make("smpc_gym/StaticObstacle-v0")
    sf = SafetyFilterAgent(LaneKeepingAgent(env), env)
    obs, _ = env.reset(seed=0)
    sf.predict(obs)
    pl = sf.planners[0]
    inp = sf._planner_input(0, obs)
    pl.step(inp)
    more = sf._planner_input(0, obs)
    free = np.flatnonzero(more.obstacles[:, 0] < 0.5)[0]
    more.obstacles[free] = more.obstacles[np.flatnonzero(more.obstacles[:, 0] > 0.5)[0]]
    more.obstacles[free, 1] += 60.0  # a second obstacle, 60 m further on
    k_before = pl.qp.K
    start = pl.warm_state()
    pl.set_first_input(pin=inp.u_prev)
    pl.step(more, fallback=())
    assert pl.qp.K == k_before + 1
    pl.restore_warm_state(start)
    pl.set_first_input()
    assert pl.qp.K == k_before
    plan = pl.step(more)
    assert plan.status in ("optimal", "soft", "lower_p") and pl.qp.K == k_before + 1


def test_the_filter_runs_on_every_registered_solver():
    """The re-weighted QPs get the planner's backend kind (DAQP's condensed QP included): a
    lane keeper behind the filter on solver daqp gives finite actions, counted per step."""
    env = gym.make("smpc_gym/StaticObstacle-v1")
    sf = SafetyFilterAgent(LaneKeepingAgent(env), env, solver="daqp", horizon=30)
    obs, _ = env.reset(seed=10000)
    for _ in range(80):
        a, _ = sf.predict(obs)
        assert np.all(np.isfinite(a))
        obs, *_ = env.step(a)
    assert sum(sf.filter_counts.values()) == 80
    assert sf.planners[0].backends(distance=True)


@pytest.mark.slow
def test_a_step_known_soft_at_p_starts_below_p_with_the_plan_of_the_full_chain(monkeypatch):
    """``SMPCPlanner.step(..., soft_at_p=True)`` (the filter's fallback after a soft trial)
    on the steps where the full chain went below p: the same level and first input (to 1e-3
    rad, m/s^2); one QP solve fewer where a level is free of slack, as many where none is
    (the problem at p is then solved to compare). Steps of the lane keeper driving into the
    obstacle, three episodes."""
    from smpc_gym.agents import decode_observation
    from smpc_gym.planning import PlannerSettings, SMPCPlanner
    from smpc_gym.vehicle import VEHICLE_PRESETS

    solves = []
    iterate = SMPCPlanner._iterate
    monkeypatch.setattr(SMPCPlanner, "_iterate",
                        lambda self, *a, **kw: solves.append(1) or iterate(self, *a, **kw))
    env = gym.make("smpc_gym/StaticObstacle-v1")
    keeper = LaneKeepingAgent(env)
    pl = SMPCPlanner(VEHICLE_PRESETS["car"], 0.05, PlannerSettings(p=0.9))
    spared = []
    for seed in (10000, 10001, 10002):
        obs, _ = env.reset(seed=seed)
        pl.reset()
        for _ in range(110):
            inp = decode_observation(obs)
            start = pl.warm_state()
            n0 = len(solves)
            full = pl.step(inp)
            n_full = len(solves) - n0
            if full.status == "lower_p":
                after = pl.warm_state()
                pl.restore_warm_state(start)
                n0 = len(solves)
                short = pl.step(inp, soft_at_p=True)
                assert short.p_used == full.p_used and short.status == "lower_p"
                np.testing.assert_allclose(short.inputs[0], full.inputs[0], atol=1e-3)
                clean = short.max_slack <= pl.cfg.slack_tolerance
                assert len(solves) - n0 == n_full - clean
                spared.append(clean)
                pl.restore_warm_state(after)
            obs, _, term, trunc, _ = env.step(keeper.predict(obs)[0])
            if term or trunc:
                break
    assert len(spared) >= 30 and sum(spared) >= 2


def test_a_fallback_after_a_soft_trial_tells_the_planner_p_needs_slack(monkeypatch):
    """Behind the filter, the planner's own plan of a fallback step is asked with
    ``soft_at_p=True`` exactly when the closest-input trial before it was "soft", and no
    other solve of a step is."""
    from smpc_gym.planning import SMPCPlanner

    calls, depth = [], [0]
    step = SMPCPlanner.step

    def spy(self, inp, fallback=None, soft_at_p=False, certify=False):  # the filter's calls
        depth[0] += 1
        try:
            plan = step(self, inp, fallback=fallback, soft_at_p=soft_at_p, certify=certify)
        finally:
            depth[0] -= 1
        if depth[0] == 0:
            calls.append((fallback, soft_at_p, plan.status))
        return plan

    monkeypatch.setattr(SMPCPlanner, "step", spy)
    env = gym.make("smpc_gym/StaticObstacle-v1")
    sf = SafetyFilterAgent(LaneKeepingAgent(env), env)
    obs, _ = env.reset(seed=10000)
    told = 0
    for _ in range(110):
        n0, before = len(calls), sf.stats["fallback"]
        obs, _, term, trunc, _ = env.step(sf.predict(obs)[0])
        mine = calls[n0:]  # the step's attempts
        if sf.stats["fallback"] > before:
            (_, _, trial), (own_fallback, own_soft, _) = mine[-2], mine[-1]
            assert own_fallback is None and own_soft == (trial == "soft")
            told += own_soft
            mine = mine[:-1]
        assert not any(soft for _, soft, _ in mine)
        if term or trunc:
            break
    assert told >= 3
