"""highway-env traffic: step rates in one run, and the calibration of obstacle predictions.

    python benchmarks/bench_highway.py      # needs the highway extra

1. Step rate of highway-env's own env for the same scene (its ``step`` with a continuous
   action at one simulation frame per 0.05 s step, its default Kinematics observation), of
   its bare traffic update (``road.act(); road.step(dt)``, the floor of any co-simulation),
   of our live co-simulation (``HighwayTraffic-v0``: traffic + our RK4 plant + conversion +
   observation) and of the replay (``HighwayReplay-v0``). Medians of 3 repeats.
2. Calibration: over recorded scenes, the error of the constant-velocity prediction of every
   other vehicle at 1 s and 3 s lead (RMS and p95, per axis), skipping the first 3 s after
   reset, and the ``sigma_rate`` a linear-in-lead-time std fits at 3 s.
"""

from __future__ import annotations

import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import smpc_gym  # noqa: F401
from smpc_gym.obstacles.highway import HighwayScene, record_traffic

DT = 0.05
N_STEPS = 300


def highway_own(n: int = N_STEPS) -> tuple[float, float]:
    sc = HighwayScene()
    cfg = sc.highway_config(1) | {"simulation_frequency": 20, "policy_frequency": 20}
    env = gym.make("highway-fast-v0", config=cfg)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    t = time.perf_counter()
    for _ in range(n):
        env.step(a)
    own = n / (time.perf_counter() - t)
    road = env.unwrapped.road
    t = time.perf_counter()
    for _ in range(n):
        road.act()
        road.step(DT)
    return own, n / (time.perf_counter() - t)


def ours(env_id: str, n: int) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    t = time.perf_counter()
    done = 0
    while done < n:
        _, _, te, tr, _ = env.step(a)
        done += 1
        if te or tr:
            env.reset()
    return n / (time.perf_counter() - t)


def calibration(n_episodes: int = 12, duration: float = 30.0) -> dict[str, float]:
    rec = record_traffic(HighwayScene(), range(500, 500 + n_episodes), duration, DT)
    out: dict[str, float] = {}
    skip = int(3.0 / DT)
    for lead in (1.0, 3.0):
        k = int(round(lead / DT))
        pred = rec.pos[:, skip:-k] + lead * rec.vel[:, skip:-k]
        err = (rec.pos[:, skip + k:] - pred).reshape(-1, 2)
        ok = (rec.active[:, skip:-k] & rec.active[:, skip + k:]).reshape(-1)
        err = err[ok]
        norm = np.hypot(err[:, 0], err[:, 1])
        out[f"rms_s_{lead:g}"] = float(np.sqrt(np.mean(err[:, 0] ** 2)))
        out[f"rms_ey_{lead:g}"] = float(np.sqrt(np.mean(err[:, 1] ** 2)))
        out[f"p95_{lead:g}"] = float(np.percentile(norm, 95))
    out["sigma_rate_fit"] = max(out["rms_s_3"], out["rms_ey_3"]) / 3.0
    return out


def main(repeats: int = 3) -> None:
    own, floor, live, replay = [], [], [], []
    for _ in range(repeats):
        o, f = highway_own()
        own.append(o)
        floor.append(f)
        live.append(ours("smpc_gym/HighwayTraffic-v0", N_STEPS))
        replay.append(ours("smpc_gym/HighwayReplay-v0", 20000))
    o = float(np.median(own))
    print(f"| step (same scene: 3 lanes, 20 vehicles, dt {DT} s) | steps/s (median of "
          f"{repeats}) |")
    print("|---|---|")
    print(f"| highway-env's own env.step (continuous action, 1 frame/step) | {o:,.0f} |")
    print(f"| highway-env traffic only (road.act + road.step) | {np.median(floor):,.0f} |")
    print(f"| ours, HighwayTraffic-v0 (live) | {np.median(live):,.0f} "
          f"({np.median(live) / o:.2f}x highway-env) |")
    print(f"| ours, HighwayReplay-v0 | {np.median(replay):,.0f} |")
    cal = calibration()
    print("\nconstant-velocity prediction error of other vehicles (after the first 3 s):")
    for lead in ("1", "3"):
        print(f"  {lead} s: RMS along s {cal['rms_s_' + lead]:.2f} m, across "
              f"{cal['rms_ey_' + lead]:.2f} m, p95 of the distance {cal['p95_' + lead]:.2f} m")
    print(f"  linear std fit at 3 s: sigma_rate = {cal['sigma_rate_fit']:.2f} m/s "
          f"(HighwayScene.sigma_rate default {HighwayScene().sigma_rate})")


if __name__ == "__main__":
    main()
