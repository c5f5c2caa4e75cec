"""What the prediction along the whole horizon costs per SMPC step, in this checkout.

    python benchmarks/bench_prediction.py [--rounds 3] [--steps 200] [--horizon 80]

Three variants of the same Crosswind stream (p = 0.9, the defaults otherwise), each round in
fresh processes, interleaved so that all see the same drift of a shared host:

* ``v0 guess``: layout v0 (forecast over 40 control steps, bounds at the ego), the LTV model
  linearised at the shifted previous plan;
* ``v1 guess``: layout v1 (forecast by position and bounds along the road ahead), same
  linearisation;
* ``v1 rollout``: layout v1, linearised along the nonlinear rollout (the default).

Prints the median and p99 of the step time over all rounds and the ratios to ``v0 guess``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

import numpy as np

CHILD = """
import os, sys, time
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"] = "1"
import gymnasium as gym, numpy as np
import smpc_gym
from smpc_gym.agents import SMPCAgent
version, lin, steps, horizon = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
env = gym.make(f"smpc_gym/Crosswind-{version}")
ag = SMPCAgent(env, p=0.9, horizon=horizon, linearisation=lin)
obs, _ = env.reset(seed=0)
ag.predict(obs)  # compile and set up outside the timing
obs, _ = env.reset(seed=0)
ts = []
for k in range(steps):
    t = time.perf_counter()
    a, _ = ag.predict(obs)
    ts.append(time.perf_counter() - t)
    obs, r, term, trunc, _ = env.step(a)
    if term or trunc:
        obs, _ = env.reset(seed=k + 1)
print(" ".join(f"{x:.6e}" for x in ts))
"""

VARIANTS = (("v0", "guess"), ("v1", "guess"), ("v1", "rollout"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--horizon", type=int, default=80)
    args = ap.parse_args()
    if args.rounds < 1 or args.steps < 1 or args.horizon < 2:
        raise SystemExit("--rounds and --steps must be >= 1 and --horizon >= 2")
    times: dict[tuple[str, str], list[float]] = {v: [] for v in VARIANTS}
    for _ in range(args.rounds):
        for v in VARIANTS:
            out = subprocess.run([sys.executable, "-c", CHILD, *v, str(args.steps),
                                  str(args.horizon)], capture_output=True, text=True,
                                 check=True).stdout
            times[v] += [float(x) for x in out.split()]
    base = np.array(times[VARIANTS[0]]) * 1e3
    print(f"SMPC step, Crosswind, T = {args.horizon}, {args.rounds} rounds x {args.steps} "
          "steps (ms)")
    print(f"{'variant':<12} {'median':>8} {'p99':>8} {'x median':>9} {'x p99':>7}")
    for v in VARIANTS:
        t = np.array(times[v]) * 1e3
        med, p99 = np.median(t), np.percentile(t, 99)
        print(f"{' '.join(v):<12} {med:8.3f} {p99:8.3f} {med / np.median(base):9.2f} "
              f"{p99 / np.percentile(base, 99):7.2f}")


if __name__ == "__main__":
    main()
