"""Receding-horizon step time of the SMPC agent (decode, linearise, Sigma, tighten, update,
solve) per QP solver (``PlannerSettings.solver``) with its plans' accuracy, the growth of the
step time with T (log-log slope over T = 20 .. 160), and the ratio against rebuilding the
same QP every step with scipy.sparse and a fresh OSQP setup: from the per-step model blocks
(block_diag / kron / vstack, as a step-by-step implementation does; checked to give the
identical matrix) and, as a lower bound, from precomputed triplets.

    python benchmarks/bench_planner.py [--rounds 3] [--steps 200] [--configs osqp,piqp,...]
        [--no-margin]
    python benchmarks/bench_planner.py --profile [--configs hybrid] [--steps 400]

Every configuration runs the same closed-loop stream once per round, rounds interleaved
(this shared host drifts by up to 2x within minutes); tables pool all rounds. A fixed OSQP
workload is timed per round as a host reference. Step times are wall clock and, beside
them, the thread's CPU time (``time.thread_time``: what the step costs when the planner is
not waiting for a core other processes hold).

``--profile`` instead runs the first configuration's T = 40 streams (1 and 5 obstacles) under
cProfile and prints where a step's time goes: per function, its own time per step (ms) and
share, largest first. cProfile's cost per Python call inflates the Python bookkeeping
against the compiled passes and the solvers' C code, so the shares are an upper bound for
the Python parts.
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


_CHECK = False


def block_rebuild_cost(qp) -> float:
    """Time to rebuild the same QP the way a step-by-step implementation does: stack the
    per-step model blocks (A_k, B_k), the input, rate, road, comfort and obstacle rows with
    scipy.sparse (block_diag / kron / bmat), set OSQP up afresh and solve cold."""
    from smpc_gym.planning.qp import YAW_SLACK_SCALE
    from smpc_gym.vehicle.dynamics import EY, NU, NX, R, S

    T, K = qp.T, qp.K
    Ak = np.zeros((T, NX, NX))
    Bk = np.zeros((T, NX, NU))
    ix = qp.index
    m = ix.a >= 0
    Ak[m] = -qp.Ax[ix.a[m]]
    mb = ix.b >= 0
    Bk[mb] = -qp.Ax[ix.b[mb]]
    ns = qp.Ax[ix.obstacle_s]
    ne = qp.Ax[ix.obstacle_ey]
    t = time.perf_counter()
    nx_all, nu_all = NX * (T + 1), NU * T
    # dynamics: x_{k+1} - A_k x_k - B_k u_k
    shift = sp.hstack([sp.csc_matrix((NX * T, NX)), sp.eye(NX * T)])
    ablk = sp.hstack([sp.block_diag(list(-Ak)), sp.csc_matrix((NX * T, NX))])
    x_rows = sp.vstack([sp.hstack([sp.eye(NX), sp.csc_matrix((NX, NX * T))]), shift + ablk])
    u_rows = sp.vstack([sp.csc_matrix((NX, nu_all)), sp.block_diag(list(-Bk))])
    e_cols = (T + K * T)
    dyn = sp.hstack([x_rows, u_rows, sp.csc_matrix((NX * (T + 1), e_cols))])
    box = sp.hstack([sp.csc_matrix((nu_all, nx_all)), sp.eye(nu_all),
                     sp.csc_matrix((nu_all, e_cols))])
    diff = sp.eye(T) - sp.eye(T, k=-1)
    rate = sp.hstack([sp.csc_matrix((nu_all, nx_all)), sp.kron(diff, sp.eye(NU)),
                      sp.csc_matrix((nu_all, e_cols))])
    pick = sp.eye(T, T + 1, k=1)  # selects x_1 .. x_T

    def twice(i):  # two rows per step on state i of x_{k+1}
        row = np.zeros((2, NX))
        row[:, i] = 1.0
        return sp.kron(pick, sp.csc_matrix(row))

    def slack_pair(a):
        return sp.kron(sp.eye(T), sp.csc_matrix(np.array([[-a], [a]])))

    road = sp.hstack([twice(EY), sp.csc_matrix((2 * T, nu_all)), slack_pair(1.0),
                      sp.csc_matrix((2 * T, K * T))])
    yaw = sp.hstack([twice(R), sp.csc_matrix((2 * T, nu_all)), slack_pair(YAW_SLACK_SCALE),
                     sp.csc_matrix((2 * T, K * T))])
    obs_blocks = []
    for j in range(K):
        rows = np.arange(T)
        nsel = sp.csc_matrix((np.r_[ns[j], ne[j]], (np.r_[rows, rows],
                              np.r_[NX * (rows + 1) + S, NX * (rows + 1) + EY])),
                             shape=(T, nx_all))
        eo = sp.csc_matrix((np.ones(T), (rows, j * T + rows)), shape=(T, K * T))
        obs_blocks.append(sp.hstack([nsel, sp.csc_matrix((T, nu_all)),
                                     sp.csc_matrix((T, T)), eo]))
    slack = sp.hstack([sp.csc_matrix((e_cols, nx_all + nu_all)), sp.eye(e_cols)])
    A = sp.vstack([dyn, box, rate, road, yaw, *obs_blocks, slack]).tocsc()
    if _CHECK:
        assert abs(A - qp.rebuild_matrices()[0]).max() < 1e-12, "block rebuild differs"
    s = osqp.OSQP()
    s.setup(qp.P.copy(), qp.q.copy(), A, qp.l.copy(), qp.u.copy(), verbose=False, polishing=False,
            eps_abs=1e-3, eps_rel=1e-3, check_termination=10)
    s.solve(raise_error=False)
    return time.perf_counter() - t


CONFIGS = {"hybrid": {"solver": "hybrid"}, "osqp": {"solver": "osqp"},
           "osqp_realtime": {"solver": "osqp", "refine_max_iter": 0}, "piqp": {"solver": "piqp"},
           "daqp": {"solver": "daqp"}}
"""The default (OSQP, then PIQP where a constraint is off by more than 1 cm), OSQP refined to
1 cm by ADMM, OSQP as it comes (the ``smpc_realtime`` preset), PIQP alone and DAQP on the
condensed QP (PIQP where a slack is needed). The first one
given is also the one compared against rebuilding the QP."""
HORIZONS, SLOPE_HORIZONS = (20, 40, 80), (20, 40, 80, 160)


def run(T: int, obstacles, steps: int = 200, rebuild: bool = False, **config):
    """Step times (ms) of one episode-stream of ``steps`` control steps, per-step (ADMM,
    interior-point) iterations and plan violations (m), plan statuses and solver events; with
    ``rebuild``, also the rebuild costs of every 4th step's QP."""
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=obstacles)
    ag = SMPCAgent(env, p=0.9, horizon=T, **config)
    obs, _ = env.reset(seed=0)
    times, rebuild_times, iters, viol = [], [], [], []
    for k in range(steps):
        t, c = time.perf_counter(), time.thread_time()
        a, _ = ag.predict(obs)
        times.append((time.perf_counter() - t, time.thread_time() - c))
        iters.append((ag.last_plan.qp_iterations, ag.last_plan.exact_iterations))
        viol.append(ag.last_plan.violation if ag.last_plan.status != "brake" else 0.0)
        if rebuild and k % 4 == 0:
            qp = ag.planners[0].qp
            rebuild_times.append((rebuild_cost(qp), block_rebuild_cost(qp)))
        obs, r, te, tr, info = env.step(a)
        if te or tr:
            obs, _ = env.reset(seed=k)
            ag.reset()
    ms = np.asarray(times[5:]) * 1e3  # (steps, 2): wall and this thread's CPU time
    return (ms, np.asarray(rebuild_times).reshape(-1, 2) * 1e3, iters[5:], viol[5:],
            {**ag.status_counts, **ag.solver_counts})


def _stream(ag, env, steps: int) -> None:
    # run()'s closed loop without its timers and checks (for the profile)
    obs, _ = env.reset(seed=0)
    ag.reset()
    for k in range(steps):
        a, _ = ag.predict(obs)
        obs, _, te, tr, _ = env.step(a)
        if te or tr:
            obs, _ = env.reset(seed=k)
            ag.reset()


def profile(config: dict, steps: int, top: int = 14) -> None:
    """Print the step's time by function (own time, ms per step) for T = 40, 1 and 5
    obstacles, under cProfile (the env and agent built and warmed up outside it)."""
    import cProfile
    import pstats

    for name, obst in (("1", OBST1), ("5", OBST5)):
        env = gym.make("smpc_gym/Crosswind-v0", obstacles=obst)
        ag = SMPCAgent(env, p=0.9, horizon=40, **config)
        _stream(ag, env, 20)  # compile and warm up
        pr = cProfile.Profile()
        pr.enable()
        _stream(ag, env, steps)
        pr.disable()
        rows = sorted(((v[2], v[1], k) for k, v in pstats.Stats(pr).stats.items()),
                      reverse=True)
        total = sum(r[0] for r in rows)
        print(f"\nT = 40, {name} obstacle(s), {steps} steps under cProfile: "
              f"{total / steps * 1e3:.3f} ms per step in all (the env's step included)")
        print("| function | calls per step | own ms per step | share |")
        print("|---|---|---|---|")
        for tt, calls, (path, line, func) in rows[:top]:
            where = f"{os.path.relpath(path) if path.startswith('/') else path}:{line}"
            print(f"| `{func}` ({where}) | {calls / steps:.1f} | {tt / steps * 1e3:.3f} | "
                  f"{tt / total:.0%} |")


def host_reference() -> float:
    """A fixed workload (ms): setup + 50 ADMM iterations of a seeded random sparse QP of the
    planner's size. Printed per round, so runs on this drifting shared host can be compared."""
    rng = np.random.default_rng(0)
    n, m = 400, 700
    A = sp.random(m, n, density=0.006, random_state=rng, format="csc") + sp.eye(m, n, format="csc")
    P = sp.diags(rng.uniform(0.1, 10.0, n), format="csc")
    q, lo = rng.normal(size=n), -rng.uniform(0.5, 1.0, m)
    ts = []
    for _ in range(9):
        t = time.perf_counter()
        s = osqp.OSQP()
        s.setup(P, q, A.tocsc(), lo, -lo, verbose=False, max_iter=50, check_termination=0,
                eps_abs=1e-12, eps_rel=1e-12, polishing=False, adaptive_rho=False)
        s.solve(raise_error=False)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


def _slope(Ts, ys) -> float:
    """Least-squares slope of log(y) against log(T)."""
    return float(np.polyfit(np.log(Ts), np.log(ys), 1)[0])


def main() -> None:
    import argparse

    from smpc_gym.envs.config import EVAL_SEEDS
    from smpc_gym.studies.accuracy import REFERENCE, closed_loop_margin

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    ap.add_argument("--steps", type=int, default=200, help="control steps per run")
    ap.add_argument("--configs", default=",".join(CONFIGS), help="comma-separated CONFIGS keys")
    ap.add_argument("--no-margin", action="store_true", help="skip the closed-loop margin table")
    ap.add_argument("--no-rebuild", action="store_true", help="skip the rebuild comparison")
    ap.add_argument("--profile", action="store_true",
                    help="where a step's time goes (cProfile), for the first of --configs")
    args = ap.parse_args()
    names = args.configs.split(",")
    unknown = [c for c in names if c not in CONFIGS]
    if unknown:
        raise SystemExit(f"unknown configs {unknown}; known: {sorted(CONFIGS)}")
    if args.profile:
        profile(CONFIGS[names[0]], args.steps)
        return
    configs = [(c, T, name, obst) for c in names for T in SLOPE_HORIZONS
               for name, obst in (("1", OBST1), ("5", OBST5))]
    samples = {k[:3]: [] for k in configs}
    its = {k[:3]: [] for k in configs}
    viols = {k[:3]: [] for k in configs}
    counts = {k[:3]: {} for k in configs}
    rb = {"1": [], "5": []}
    # rounds interleave every configuration, so the host's drift hits all of them alike
    for r in range(args.rounds):
        ref = host_reference()
        med = {}
        for c, T, name, obst in configs:
            ms, _, it, vi, st = run(T, obst, args.steps, **CONFIGS[c])
            samples[c, T, name].append(ms)
            its[c, T, name] += it
            viols[c, T, name] += vi
            for k, v in st.items():
                counts[c, T, name][k] = counts[c, T, name].get(k, 0) + v
            med[c, T, name] = np.median(ms, axis=0)
            if T == 40 and c == names[0] and not args.no_rebuild:  # off the clock
                _, rbt, _, _, _ = run(T, obst, args.steps, rebuild=True, **CONFIGS[c])
                rb[name].append(rbt)
        meds = ", ".join(f"{c} {med[c, 40, '1'][0]:.2f} / {med[c, 40, '5'][0]:.2f}"
                         for c in names)
        print(f"round {r + 1}: host reference {ref:.2f} ms; T=40 medians (1 / 5 obstacles) "
              f"{meds} ms", flush=True)
    print()
    print("| solver | T | obstacles | median ms | p95 ms | p99 ms | max ms | CPU median / p99 ms "
          "| max violation m | plans > 1 cm | ADMM / IP iterations median (p95) | "
          "refined / exact / lower p |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key in samples:
        c, T, name = key
        if T not in HORIZONS:
            continue
        ms, cpu = np.concatenate(samples[key]).T
        v = np.asarray(viols[key])
        it = np.asarray(its[key]).reshape(-1, 2)
        n = sum(v for k, v in counts[key].items() if k in ("optimal", "soft", "lower_p",
                                                           "brake"))
        ev = " / ".join(f"{counts[key].get(k, 0) / n:.0%}" for k in ("refined", "exact"))
        print(f"| {c} | {T} | {name} | {np.median(ms):.2f} | {np.percentile(ms, 95):.2f} | "
              f"{np.percentile(ms, 99):.2f} | {ms.max():.2f} | {np.median(cpu):.2f} / "
              f"{np.percentile(cpu, 99):.2f} | {v.max():.3f} | "
              f"{np.mean(v > 0.01):.1%} | {np.median(it[:, 0]):.0f} "
              f"({np.percentile(it[:, 0], 95):.0f}) / {np.median(it[:, 1]):.0f} "
              f"({np.percentile(it[:, 1], 95):.0f}) | {ev} / "
              f"{counts[key].get('lower_p', 0) / n:.1%} |")
    print("\nstep time against T (log-log least-squares slope of the median and the p99 of the "
          f"CPU time; T = {', '.join(map(str, SLOPE_HORIZONS))}; and from T = 40 to 160):\n")
    print("| solver | obstacles | CPU median ms at T = " + " / ".join(map(str, SLOPE_HORIZONS))
          + " | slope median (40-160) | slope p99 (40-160) |")
    print("|---|---|---|---|---|")
    for c in names:
        for name in ("1", "5"):
            pooled = [np.concatenate(samples[c, T, name])[:, 1] for T in SLOPE_HORIZONS]
            m50 = [float(np.median(x)) for x in pooled]
            m99 = [float(np.percentile(x, 99)) for x in pooled]
            Ts, hi = SLOPE_HORIZONS, slice(1, None)
            print(f"| {c} | {name} | {' / '.join(f'{x:.2f}' for x in m50)} | "
                  f"{_slope(Ts, m50):.2f} ({_slope(Ts[hi], m50[hi]):.2f}) | "
                  f"{_slope(Ts, m99):.2f} ({_slope(Ts[hi], m99[hi]):.2f}) |")
    print()
    for name in rb:
        if not rb[name]:
            continue
        step = float(np.median(np.concatenate(samples[names[0], 40, name])[:, 0]))
        r = np.concatenate(rb[name])
        trip, block = float(np.median(r[:, 0])), float(np.median(r[:, 1]))
        print(f"T=40, {name} obstacle(s): in-place step {step:.2f} ms (everything, {names[0]}) vs "
              f"rebuilding the same QP each step, QP only: from blocks with scipy.sparse "
              f"{block:.2f} ms ({block / step:.1f}x), from precomputed triplets {trip:.2f} ms "
              f"({trip / step:.1f}x)")
    if args.no_margin:
        return
    print("\nsolver accuracy against closed-loop margin, Crosswind-v0, p = 0.9, T = 80, "
          f"seeds {EVAL_SEEDS[0]}..{EVAL_SEEDS[4]}:\n")
    print("| planner | mean min clearance m | collisions | step median ms | step p99 ms |")
    print("|---|---|---|---|---|")
    for label, cfg in [*((c, CONFIGS[c]) for c in names),
                       ("reference (OSQP eps 1e-5, to convergence)", REFERENCE)]:
        r = closed_loop_margin("Crosswind", EVAL_SEEDS[:5], p=0.9, **cfg)
        print(f"| {label} | {r['mean_min_clearance_m']:.3f} | {r['collisions']}/5 | "
              f"{r['step_median_ms']:.2f} | {r['step_p99_ms']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
