"""The pinned first input's certificate (smpc_gym/planning/certificate.py): a plan of the
pinned QP found without a solve. Checked against the QP's own rows and against the pinned
solve it spares."""

import gymnasium as gym
import numpy as np
import pytest

import smpc_gym  # noqa: F401
from smpc_gym.agents import LaneKeepingAgent, SafetyFilterAgent, SMPCAgent
from smpc_gym.planning import smpc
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
        return np.clip(a, -1, 1), state


@pytest.fixture(scope="module")
def certified_steps():
    """A perturbed SMPC behind the filter on Crosswind-v0 (seed 10002, 160 steps). At each
    step the filter is asked, the same step's pinned problem is also solved from the same warm
    start (the formulation without the certificate), and the certificate's decision vector
    and QP are kept."""
    env = gym.make("smpc_gym/Crosswind-v0")
    sf = SafetyFilterAgent(Proposals(env, 3, 0.02), env)
    real = smpc.pinned_candidate
    seen: list = []

    def keep(qp, X, U, gain):
        z, slack = real(qp, X, U, gain)
        seen.append((qp, z.copy(), slack))
        return z, slack

    rows = []
    obs, _ = env.reset(seed=10002)
    sf.reset()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(smpc, "pinned_candidate", keep)
        for _ in range(160):
            pl = sf.planners[0] if sf.planners else None
            before = dict(sf.stats)
            n_cert = pl.solver_counts["certified"] if pl else 0
            start = pl.warm_state() if pl else None
            seen.clear()
            a, _ = sf.predict(obs)
            kind = next(k for k in sf.stats if sf.stats[k] != before.get(k, 0))
            pl = sf.planners[0]
            if kind == "pass" and pl.solver_counts["certified"] > n_cert:
                qp, z, slack = next(s for s in seen if s[2] <= pl.cfg.refine_tolerance)
                A, lo, up, _ = qp.rebuild_matrices()
                kept = pl.warm_state()  # solve the same pinned problem as before
                pl.restore_warm_state(start)
                u_prop = z[qp.layout.inputs:qp.layout.inputs + 2]
                pl.set_first_input(pin=u_prop)
                inp = sf._planner_input(0, obs)
                solved = pl.step(inp, fallback=())
                pl.set_first_input()
                pl.restore_warm_state(kept)
                rows.append(dict(z=z, slack=slack, A=A, lo=lo, up=up, layout=qp.layout,
                                 solved=solved, tol=pl.cfg))
            obs, _, terminated, truncated, _ = env.step(a)
            assert not (terminated or truncated)
    return sf, rows


@pytest.mark.slow
def test_a_certificate_meets_every_row_of_the_pinned_qp(certified_steps):
    """Each certified plan meets the pinned QP's rows (A z within [l, u]) to the QP's
    tolerance, its u_0 is the pin, and its slacks are the least that do: shrinking any
    positive one by 1 mm breaks a row."""
    sf, rows = certified_steps
    assert len(rows) >= 20
    for r in rows:
        z, A, lo, up, L, cfg = r["z"], r["A"], r["lo"], r["up"], r["layout"], r["tol"]
        Az = A @ z
        assert np.all(Az >= lo - 1e-9) and np.all(Az <= up + 1e-9)
        box = slice(L.input_box, L.input_box + 2)
        assert np.all(up[box] - lo[box] <= 2 * PIN_BAND + 1e-12)  # u_0 pinned ...
        np.testing.assert_allclose(z[L.inputs:L.inputs + 2], 0.5 * (lo[box] + up[box]))
        assert r["slack"] <= cfg.refine_tolerance
        for c in np.flatnonzero(z[L.road_slack:] > 1e-3)[:5] + L.road_slack:
            less = z.copy()
            less[c] -= 1e-3
            Az = A @ less
            assert np.any(Az < lo - 1e-6) or np.any(Az > up + 1e-6)


@pytest.mark.slow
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
    runs = {}
    for certify in (True, False):
        sf = SafetyFilterAgent(LaneKeepingAgent(env), env, certify=certify)
        obs, _ = env.reset(seed=10000)
        actions = []
        for _ in range(60):
            a, _ = sf.predict(obs)
            actions.append(a)
            obs, *_ = env.step(a)
        runs[certify] = (sf, np.array(actions))
    on, off = runs[True][0], runs[False][0]
    assert on.filter_counts == off.filter_counts == {"pass": 60}
    assert on.planners[0].solver_counts["certified"] >= 0.7 * 59  # the first step: no plan
    assert off.planners[0].solver_counts["certified"] == 0
    np.testing.assert_array_equal(runs[True][1], runs[False][1])
    assert sum(on.status_counts.values()) == 60


def test_certify_needs_a_pinned_first_input():
    env = gym.make("smpc_gym/StaticObstacle-v0")
    sf = SafetyFilterAgent(LaneKeepingAgent(env), env)
    obs, _ = env.reset(seed=0)
    sf.predict(obs)
    pl = sf.planners[0]
    with pytest.raises(ValueError, match="pinned first input"):
        pl.step(sf._planner_input(0, obs), certify=True)
    with pytest.raises(ValueError, match="certify must be True or False"):
        SafetyFilterAgent(LaneKeepingAgent(env), env, certify="yes")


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
