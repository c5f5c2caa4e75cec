"""A/B of the env's throughput: this checkout against another git revision, interleaved.

    python benchmarks/bench_env_ab.py --ref 7096b6d [--rounds 5] [--ids Crosswind-v0 Crosswind-v1]

Each round measures every stream once under each tree, in fresh processes, so both see the
same drift of this shared host. Streams per env id: ``single``, one env through
``gymnasium.make`` (20,000 steps of zero actions, resets included); ``vector``, the vector
env at N = 1024 on one thread (450 steps, autoresets included). Prints the medians over the
rounds in env-steps/s and the ratio this / ref (above 1 this checkout is faster); a stream the
revision does not have (an id it does not register) is "n/a".
"""

from __future__ import annotations

import argparse

import numpy as np
from revision import ROOT, checkout, run_child

CHILD = """
import inspect, sys, time, warnings
warnings.filterwarnings("ignore")
import gymnasium as gym, numba, numpy as np
import smpc_gym
from smpc_gym.envs.vector import RoadVectorEnv
env_id, stream = "smpc_gym/" + sys.argv[1], sys.argv[2]
if env_id not in gym.registry:
    print("nan")
    raise SystemExit
if stream == "single":
    env = gym.make(env_id)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    t = time.perf_counter()
    for _ in range(20000):
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    print(20000 / (time.perf_counter() - t))
else:
    n = 1024
    kw = {}
    if "num_threads" in inspect.signature(RoadVectorEnv.__init__).parameters:
        kw["num_threads"] = 1
    else:
        numba.set_num_threads(1)
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    venv.reset(seed=0)
    a = np.zeros((n, 2), np.float32)
    for _ in range(20):
        venv.step(a)
    t = time.perf_counter()
    for _ in range(450):
        venv.step(a)
    print(n * 450 / (time.perf_counter() - t))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ref", required=True, help="git revision to compare against")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--ids", nargs="+", default=["Crosswind-v0", "Crosswind-v1"],
                    help="env ids without the smpc_gym/ namespace")
    args = ap.parse_args()
    if args.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {args.rounds}")
    streams = [(i, s) for i in args.ids for s in ("single", "vector")]
    with checkout(args.ref) as base:
        for tree in (base, ROOT):  # compile (and cache) every kernel before timing
            for i, s in streams:
                if run_child(tree, CHILD, i, s).split()[-1] == "nan" and tree == ROOT:
                    raise SystemExit(f"this checkout registers no smpc_gym/{i}")
        runs: dict[tuple, list[float]] = {}
        for r in range(args.rounds):
            for i, s in streams:
                for name, tree in (("ref", base), ("this", ROOT)):
                    runs.setdefault((name, i, s), []).append(
                        float(run_child(tree, CHILD, i, s).split()[-1]))
            print(f"round {r + 1}/{args.rounds} done", flush=True)
    print(f"| env id | stream | {args.ref} env-steps/s | this checkout | this / ref | "
          f"(medians of {args.rounds} rounds)")
    print("|---|---|---|---|---|")
    for i, s in streams:
        ref, this = (float(np.median(runs[(k, i, s)])) for k in ("ref", "this"))
        label = "one env, gymnasium.make" if s == "single" else "vector, N = 1024, 1 thread"
        cell = "n/a" if np.isnan(ref) else f"{ref:,.0f}"
        ratio = "n/a" if np.isnan(ref) else f"{this / ref:.2f}"
        print(f"| {i} | {label} | {cell} | {this:,.0f} | {ratio} |")


if __name__ == "__main__":
    main()
