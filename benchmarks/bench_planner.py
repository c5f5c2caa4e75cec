"""Receding-horizon step time of the SMPC agent (decode, linearise, Sigma, tighten, update,
solve), and the ratio against rebuilding the same QP every step (scipy.sparse + OSQP setup).

    python benchmarks/bench_planner.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import osqp  # noqa: E402
import scipy.sparse as sp  # noqa: E402

import smpc_gym  # noqa: E402,F401
from smpc_gym.agents import SMPCAgent  # noqa: E402

OBST1 = [{"s0": 70.0}]
OBST5 = [{"s0": 70.0}, {"s0": 150.0, "e_y": 3.5, "v_s": 15.0}, {"s0": 40.0, "e_y": 3.5,
          "v_s": 21.0}, {"s0": 200.0}, {"s0": -20.0, "e_y": 3.5, "v_s": 24.0}]


def rebuild_cost(qp) -> float:
    """Time to assemble the same QP from triplets with scipy.sparse, set OSQP up afresh and
    solve it cold (the QP alone: the linearisation work of a step is not counted here)."""
    coo = qp.A.tocoo()
    rows, cols, vals = coo.row.copy(), coo.col.copy(), qp.Ax[np.arange(qp.Ax.size)].copy()
    t = time.perf_counter()
    A = sp.coo_matrix((vals, (rows, cols)), shape=qp.A.shape).tocsc()
    P = sp.triu(qp.P.tocoo()).tocsc()
    s = osqp.OSQP()
    s.setup(P, qp.q.copy(), A, qp.l.copy(), qp.u.copy(), verbose=False, polishing=False,
            eps_abs=1e-3, eps_rel=1e-3, check_termination=10)
    s.solve(raise_error=False)
    return time.perf_counter() - t


def run(T: int, obstacles, steps: int = 200, rebuild: bool = False):
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=obstacles)
    ag = SMPCAgent(env, p=0.9, horizon=T)
    obs, _ = env.reset(seed=0)
    times, rebuild_times = [], []
    for k in range(steps):
        t = time.perf_counter()
        a, _ = ag.predict(obs)
        times.append(time.perf_counter() - t)
        if rebuild and k % 4 == 0:
            rebuild_times.append(rebuild_cost(ag.planners[0].qp))
        obs, r, te, tr, info = env.step(a)
        if te or tr:
            obs, _ = env.reset(seed=k)
            ag.reset()
    ms = np.asarray(times[5:]) * 1e3
    return ms, np.asarray(rebuild_times) * 1e3


def main() -> None:
    print("| T | obstacles | median ms | p95 ms | p99 ms | max ms |")
    print("|---|---|---|---|---|---|")
    base40 = None
    for T in (20, 40, 80):
        for name, obst in (("1", OBST1), ("5", OBST5)):
            ms, rb = run(T, obst, rebuild=(T == 40 and name == "1"))
            if rb.size:
                base40 = (np.median(ms), np.median(rb))
            print(f"| {T} | {name} | {np.median(ms):.2f} | {np.percentile(ms, 95):.2f} | "
                  f"{np.percentile(ms, 99):.2f} | {ms.max():.2f} |", flush=True)
    if base40 is not None:
        print(f"\nT=40, 1 obstacle: in-place update step {base40[0]:.2f} ms vs rebuild "
              "(scipy.sparse assembly + fresh OSQP setup + cold solve, QP only) "
              f"{base40[1]:.2f} ms:"
              f" ratio {base40[1] / base40[0]:.1f}x")


if __name__ == "__main__":
    main()
