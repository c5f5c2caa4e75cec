"""Where one env step's compiled time goes: each part of ``core.env_step`` timed alone.

    python benchmarks/bench_env_parts.py [--id Crosswind-v1] [--repeats 200000] [--rounds 3]

Builds a mid-episode state of the id: its constants, wind draw, obstacle stream and start
drawn from ``numpy.random.default_rng(0)`` (not the episode ``env.reset(seed=0)`` gives), zero
detection offsets, then 50 compiled env steps of zero actions. Times, in a compiled loop each,
with that state's arguments: the whole ``core.env_step``; the plant (``rk4_step`` with the
env's sub-steps, a fixed 1 m/s lateral wind); the observation (``core.observe``, with its
parts for layout v1: the wind forecast along the road-ahead grid, the e_y bounds along it);
the body clearance; the obstacle frame (``waypoint_positions``).
Prints the median over the rounds in microseconds per call. Parts overlap: ``observe``
contains the forecast, the bounds and the clearance, ``env_step`` the plant and ``observe``.
The bounds part needs ``core.bounds_along`` (absent from older revisions: skipped there).
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym
import numpy as np
from numba import njit

import smpc_gym  # noqa: F401
from smpc_gym.envs import core
from smpc_gym.envs.layout import DS_AHEAD, LAYOUT_V0, N_AHEAD, V1_ROAD0, WIND0
from smpc_gym.envs.road_env import constants, initial_state
from smpc_gym.obstacles.streams import ScriptedStream, waypoint_positions
from smpc_gym.vehicle.dynamics import rk4_step
from smpc_gym.wind import WindState, forecast_ahead


@njit
def _env_step(n, st0, a, c, p, ks, kv, wt, pos, vel, hd, half, act, rate, det, key, obs, lo,
              hi, out, rt, et, lay):
    st = st0.copy()
    for _ in range(n):
        st[:] = st0
        core.env_step(st, a, c, p, ks, kv, wt, pos, vel, hd, half, act, rate, det, key, obs,
                      lo, hi, out, rt, et, lay)


@njit
def _plant(n, st0, c, p, ks, kv):
    x, u, acc = st0[:6].copy(), np.zeros(2), 0.0
    for _ in range(n):
        acc += rk4_step(x, u, c[0].dt, int(c[0].n_substeps), ks, kv, 0.0, 1.0, p)[0]
    return acc


@njit
def _observe(n, st0, c, ks, kv, wt, pos, vel, hd, half, act, rate, det, key, obs, lo, hi, rt,
             et, lay):
    acc = 0.0
    for _ in range(n):
        acc += core.observe(st0, c, ks, kv, wt, pos, vel, hd, half, act, rate, det, key, obs,
                            lo, hi, rt, et, lay)
    return acc


@njit
def _forecast(n, st0, c, wt, obs):
    r = c[0]
    for _ in range(n):
        forecast_ahead(obs[WIND0:WIND0 + N_AHEAD], obs[WIND0 + N_AHEAD:V1_ROAD0],
                       st0[core.S_S], st0[core.S_VX], DS_AHEAD, r.dt, r.wind_mean, wt,
                       r.wind_sign, r.wind_bias, r.wind_shift, st0[core.S_TURB],
                       r.turbulence_phi, r.turbulence_std, r.forecast_bias_std,
                       r.forecast_error_growth, r.wind_trend, r.forecast_location_std)


@njit
def _bounds(n, st0, c, et, lo, hi):
    for i in range(n):
        core.bounds_along(st0[core.S_S] + 1e-9 * i, DS_AHEAD, c, et, lo, hi)


@njit
def _clearance(n, st0, c, pos, hd, half, act, rt):
    acc = 0.0
    for _ in range(n):
        acc += core.body_clearance(st0, c, pos, hd, half, act, rt)
    return acc


@njit
def _frame(n, t, table, n_wp, pos, vel):
    acc = 0.0
    for i in range(n):  # a new time each call: the call cannot be hoisted out of the loop
        waypoint_positions(t + 1e-9 * i, table, n_wp, pos, vel)
        acc += pos[0, 0]
    return acc


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--id", default="Crosswind-v1", help="env id without smpc_gym/")
    ap.add_argument("--repeats", type=int, default=200_000, help="calls per timing")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.rounds < 1:
        raise SystemExit("--repeats and --rounds must be >= 1")
    warnings.filterwarnings("ignore", category=DeprecationWarning)  # the -v0 ids
    env = gym.make("smpc_gym/" + args.id).unwrapped
    cfg, lay = env.config, env.layout.code
    rng = np.random.default_rng(0)
    c = constants(cfg, WindState.reset(cfg.wind, cfg.dt, rng))
    stream = ScriptedStream(cfg.obstacles)
    stream.reset(rng)
    ks, kv = cfg.road.knots()
    p, wt = cfg.params.as_array(), cfg.wind.table()
    rt, et = cfg.road.world_table(), cfg.road.edge_table()
    lo = env.observation_space.low.astype(float)
    hi = env.observation_space.high.astype(float)
    obs, out = np.zeros(env.observation_space.shape[0]), np.zeros(core.N_OUT)
    det, key = np.zeros((stream.max_obstacles, 2)), 12345
    st0 = initial_state(cfg, rng)
    for _ in range(50):  # to a mid-episode state, zero actions
        fr = stream.frame(st0[core.S_T] + cfg.dt)
        core.env_step(st0, np.zeros(2), c, p, ks, kv, wt, fr.pos, fr.vel, fr.heading, fr.half,
                      fr.active, fr.sigma_rate, det, key, obs, lo, hi, out, rt, et, lay)
    pos, vel = fr.pos.copy(), fr.vel.copy()
    table, n_wp = stream.table, stream.n_wp
    obst = (pos, vel, fr.heading, fr.half, fr.active, fr.sigma_rate, det, key)
    parts = {
        "env_step": lambda n: _env_step(n, st0, np.zeros(2), c, p, ks, kv, wt, *obst, obs, lo,
                                        hi, out, rt, et, lay),
        "plant (rk4_step)": lambda n: _plant(n, st0, c, p, ks, kv),
        "observe": lambda n: _observe(n, st0, c, ks, kv, wt, *obst, obs, lo, hi, rt, et, lay),
        "clearance": lambda n: _clearance(n, st0, c, pos, fr.heading, fr.half, fr.active, rt),
        "obstacle frame": lambda n: _frame(n, float(st0[core.S_T]), table, n_wp, pos.copy(),
                                           vel.copy()),
    }
    if lay != LAYOUT_V0:
        b_lo, b_hi = np.empty(N_AHEAD), np.empty(N_AHEAD)
        parts["forecast (v1 grid)"] = lambda n: _forecast(n, st0, c, wt, obs.copy())
        if hasattr(core, "bounds_along"):
            parts["bounds (v1 grid)"] = lambda n: _bounds(n, st0, c, et, b_lo, b_hi)
    times: dict[str, list[float]] = {k: [] for k in parts}
    for f in parts.values():
        f(10)  # compile
    for _ in range(args.rounds):
        for name, f in parts.items():
            t = time.perf_counter()
            f(args.repeats)
            times[name].append((time.perf_counter() - t) / args.repeats * 1e6)
    print(f"smpc_gym/{args.id}, one env at step 50; median of {args.rounds} rounds of "
          f"{args.repeats} calls")
    print("| part | us per call |")
    print("|---|---|")
    for name, ts in times.items():
        print(f"| {name} | {np.median(ts):.2f} |")


if __name__ == "__main__":
    main()
