"""The pinned first input's certificate (smpc_gym/planning/certificate.py): a plan of the
pinned QP found without a solve. Checked against the QP's own rows and against the pinned
solve it spares."""

import gymnasium as gym
import numpy as np
import pytest

import smpc_gym  # noqa: F401
from smpc_gym.agents import LaneKeepingAgent, SafetyFilterAgent, SMPCAgent
from smpc_gym.envs.actuators import actuate
from smpc_gym.envs.layout import EGO
from smpc_gym.planning import certificate as certificate_module
from smpc_gym.planning.certificate import CERTIFICATE_TOLERANCE
from smpc_gym.planning.qp import PIN_BAND


class Proposals:
    """The SMPC's own action, moved by a seeded steering offset on some steps (so that the
    filter sees passing, modified and certified steps)."""

    def __init__(self, env, seed: int, scale: float):
        self.inner, self.rng, self.scale = SMPCAgent(env), np.random.default_rng(seed), scale

    def reset(self):
        self.inner.reset()

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        a, _ = self.inner.predict(obs)
        a = np.array(a, dtype=np.float32)
        a[0] += self.scale * self.rng.standard_normal()
        self.last = np.clip(a, -1, 1)
        return self.last.copy(), state


@pytest.fixture(scope="module")
def certified_steps():
    """A perturbed SMPC behind the filter on Crosswind-v0 (seed 10002, 160 steps). At each
    step the filter is asked, the same step's pinned problem is also solved from the same warm
    start (the formulation without the certificate), and the certificate's decision vector
    and QP are kept."""
    env = gym.make("smpc_gym/Crosswind-v0")
    policy = Proposals(env, 3, 0.02)
    sf = SafetyFilterAgent(policy, env)
    real = certificate_module.pinned_candidate
    seen: list = []

    def keep(qp, X, U, gain):
        z, slack = real(qp, X, U, gain)
        seen.append((qp, z.copy(), slack))
        return z, slack

    rows = []
    obs, _ = env.reset(seed=10002)
    sf.reset()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(certificate_module, "pinned_candidate", keep)
        for _ in range(160):
            pl = sf.planners[0] if sf.planners else None
            before = dict(sf.stats)
            n_cert = pl.solver_counts["certified"] if pl else 0
            start = pl.warm_state() if pl else None
            seen.clear()
            u_applied = np.asarray(obs[EGO][5:7], float)
            a, _ = sf.predict(obs)
            kind = next(k for k in sf.stats if sf.stats[k] != before.get(k, 0))
            pl = sf.planners[0]
            if kind == "pass" and pl.solver_counts["certified"] > n_cert:
                qp, z, slack = next(s for s in seen if s[2] <= CERTIFICATE_TOLERANCE)
                A, lo, up, _ = qp.rebuild_matrices()
                kept = pl.warm_state()  # solve the same pinned problem as before
                pl.restore_warm_state(start)
                u_prop = actuate(policy.last, u_applied, sf.params, sf.dt)
                pl.set_first_input(pin=u_prop)
                solved = pl.step(sf.inputs[0], fallback=())
                pl.set_first_input()
                pl.restore_warm_state(kept)
                rows.append(dict(z=z, slack=slack, A=A, lo=lo, up=up, layout=qp.layout,
                                 solved=solved, u_prop=u_prop))
            obs, _, terminated, truncated, _ = env.step(a)
            assert not (terminated or truncated)
    return sf, rows


def test_a_certificate_meets_every_row_of_the_pinned_qp(certified_steps):
    """Each certified plan meets every row of the pinned QP (A z within [l, u], independently
    of the planner's own check) with no slack, and its u_0 is the proposal as the env applies
    it (to the pin's band)."""
    sf, rows = certified_steps
    assert len(rows) >= 20
    for r in rows:
        z, A, lo, up, L = r["z"], r["A"], r["lo"], r["up"], r["layout"]
        Az = A @ z
        assert np.all(Az >= lo - CERTIFICATE_TOLERANCE)
        assert np.all(Az <= up + CERTIFICATE_TOLERANCE)
        assert np.all(z[L.road_slack:] == 0.0) and r["slack"] == 0.0
        box = slice(L.input_box, L.input_box + 2)
        assert np.all(up[box] - lo[box] <= 2 * PIN_BAND + 1e-12)  # u_0 pinned ...
        np.testing.assert_allclose(z[L.inputs:L.inputs + 2], r["u_prop"], atol=PIN_BAND)


def test_least_slacks_are_the_least_that_meet_the_rows():
    """On a candidate that needs slack (the pinned QP of a step, its road bound moved into the
    plan), each positive slack is the least meeting its rows: 1 mm less breaks one."""
    from smpc_gym.planning.certificate import pinned_candidate

    env = gym.make("smpc_gym/StaticObstacle-v0")
    sf = SafetyFilterAgent(LaneKeepingAgent(env), env)
    obs, _ = env.reset(seed=10000)
    for _ in range(3):
        obs, *_ = env.step(sf.predict(obs)[0])
    pl = sf.planners[0]
    qp = pl.qp
    L = qp.layout
    X, U, _, _ = qp.split(pl.warm_state()[1])
    qp.set_first_input(pin=U[0])  # the plan's own first input: it meets the rate rows
    road = slice(L.road, L.road + 2 * qp.T, 2)  # the upper e_y rows: 0.3 m below the plan
    qp.u[road] = X[1:, 4] - 0.3
    z, slack = pinned_candidate(qp, X, U, np.zeros((2, 6)))
    assert slack == pytest.approx(0.3, abs=1e-3)
    A, lo, up, _ = qp.rebuild_matrices()
    assert np.all(A @ z >= lo - 1e-9) and np.all(A @ z <= up + 1e-9)
    positive = np.flatnonzero(z[L.road_slack:] > 1e-3) + L.road_slack
    assert positive.size >= qp.T - 1
    for c in positive[:10]:
        less = z.copy()
        less[c] -= 1e-3
        assert np.any(A @ less < lo - 1e-6) or np.any(A @ less > up + 1e-6)


def test_the_pinned_solve_agrees_where_a_certificate_spared_it(certified_steps):
    """Where the certificate passed a proposal, solving the pinned QP (the formulation without
    it, same step, same warm start) passes it too: the certificate is a sufficient test."""
    sf, rows = certified_steps
    assert rows and all(r["solved"].status == "optimal" for r in rows)


def test_the_certificate_spares_most_solves_of_passing_steps():
    """The lane keeper behind the filter on StaticObstacle-v0 (seed 10000, 60 steps, before
    the obstacle): most passing steps are certified, so no QP is solved there; without the
    certificate none is, and the applied actions are the same (passes are bit for bit)."""
    env = gym.make("smpc_gym/StaticObstacle-v0")
    runs, first = {}, {}
    for certify in (True, False):
        sf = SafetyFilterAgent(LaneKeepingAgent(env), env, certify=certify)
        obs, _ = env.reset(seed=10000)
        actions = []
        for i in range(60):
            a, _ = sf.predict(obs)
            if i == 0:  # the single-horizon plan of the first step
                first[certify] = sf.planners[0].solves
            actions.append(a)
            obs, *_ = env.step(a)
        runs[certify] = (sf, np.array(actions))
    on, off = runs[True][0], runs[False][0]
    assert on.filter_counts == off.filter_counts == {"pass": 60}
    assert on.planners[0].solver_counts["certified"] >= 0.4 * 59  # the first step: no plan
    assert off.planners[0].solver_counts["certified"] == 0
    # one QP solve per pass step without the certificate, none where it passed
    assert first[True] == first[False] >= 2
    assert off.planners[0].solves - first[False] == 59
    assert on.planners[0].solves - first[True] == 59 - on.planners[0].solver_counts["certified"]
    np.testing.assert_array_equal(runs[True][1], runs[False][1])
    assert sum(on.status_counts.values()) == 60


def test_a_failed_certificate_hands_its_qp_values_to_the_solve(monkeypatch):
    """A pass step the certificate cannot pass solves the values the check wrote: one stage
    pass per step either way (the lane keeper on StaticObstacle-v0, seed 10000, 60 steps)."""
    from smpc_gym.planning import smpc as planner_module

    calls = [0]
    real = planner_module.stage_values

    def count(*args):
        calls[0] += 1
        return real(*args)

    monkeypatch.setattr(planner_module, "stage_values", count)
    env = gym.make("smpc_gym/StaticObstacle-v0")
    sf = SafetyFilterAgent(LaneKeepingAgent(env), env)
    obs, _ = env.reset(seed=10000)
    sf.predict(obs)  # the first step: the single-horizon plan
    solved = 0
    for _ in range(60):
        pl = sf.planners[0]
        n0, c0 = calls[0], pl.solver_counts["certified"]
        obs, *_ = env.step(sf.predict(obs)[0])
        assert sf.stats["pass"] == sum(sf.stats.values())
        assert calls[0] - n0 == pl.cfg.iterations
        solved += pl.solver_counts["certified"] == c0
    assert solved >= 3  # steps whose certificate failed were among them
