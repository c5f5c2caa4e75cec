"""Env throughput: one env through gymnasium.make and the vector env at N = 1, 64, 1024, 4096,
on a quiet host and with one competing busy process, in one run.

    python benchmarks/bench_env.py                 # 3 interleaved rounds, medians
    python benchmarks/bench_env.py --rounds 5 --substeps 5 1 --id Crosswind-v0

Each round measures every configuration once in the same order, quiet and then loaded (a
``while True: pass`` child process at normal priority, started for the loaded half and stopped
after it). Vector rows: the thread choice as shipped (``num_threads=None``: serial below 64
sub-envs, else 1 thread or numba's threads by measured step time), and fixed at 1 and at
numba's maximum for comparison. A vector measurement runs long enough that every sub-env ends
episodes (autoresets are part of the figure): zero actions in ``--id`` (default
``Crosswind-v1``, the layout the presets use; 400-step episodes). Env-steps/s = sub-envs x
steps / wall time; the ratio column is the row over the same N with 1 thread in the same load
state."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import gymnasium as gym
import numba
import numpy as np

import smpc_gym  # noqa: F401

ENV = "smpc_gym/Crosswind-v1"
SIZES = (1, 64, 1024, 4096)
STEPS = {1: 4000, 64: 800, 1024: 450, 4096: 450}  # >= one 400-step episode per sub-env


def _busy() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def single(n_substeps: int, n_steps: int = 8000, env_id: str = ENV) -> float:
    env = gym.make(env_id, n_substeps=n_substeps)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    t = time.perf_counter()
    for _ in range(n_steps):
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    return n_steps / (time.perf_counter() - t)


def vector(venv, n_steps: int) -> float:
    n = venv.num_envs
    a = np.zeros((n, 2), np.float32)
    for _ in range(20):  # the thread choice follows the load it now sees
        venv.step(a)
    t = time.perf_counter()
    for _ in range(n_steps):
        venv.step(a)
    return n * n_steps / (time.perf_counter() - t)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--substeps", type=int, nargs="+", default=[5, 1])
    ap.add_argument("--id", default=ENV.split("/")[1],
                    help="env id without the smpc_gym/ namespace (default Crosswind-v1)")
    args = ap.parse_args(argv)
    env_id = f"smpc_gym/{args.id}"
    if env_id not in gym.registry:
        raise SystemExit(f"--id: smpc_gym/{args.id} is not registered; smpc_gym ids: "
                         + ", ".join(sorted(k for k in gym.registry if k.startswith("smpc_gym/"))))
    top = int(numba.config.NUMBA_NUM_THREADS)
    modes = [("auto", None), ("1 thread", 1)] + ([(f"{top} threads", top)] if top > 1 else [])
    envs = {}
    for nsub in args.substeps:
        for n in SIZES:
            for name, th in modes:
                if n < 64 and th not in (None, 1):
                    continue
                venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                                    n_substeps=nsub, num_threads=th).unwrapped
                venv.reset(seed=0)
                envs[(nsub, n, name)] = venv
    res: dict[tuple, list[float]] = {}
    for r in range(args.rounds):
        for load in ("quiet", "busy"):
            proc = _busy() if load == "busy" else None
            try:
                if proc is not None:
                    time.sleep(0.5)
                for nsub in args.substeps:
                    res.setdefault((load, nsub, "single", 1), []).append(
                        single(nsub, env_id=env_id))
                    for (s, n, name), venv in envs.items():
                        if s == nsub:
                            res.setdefault((load, nsub, name, n), []).append(
                                vector(venv, STEPS[n]))
            finally:
                if proc is not None:
                    proc.kill()
                    proc.wait()
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    print(f"{env_id}; host: {os.cpu_count()} cores, numba {numba.__version__} threading layer "
          f"{numba.threading_layer()}, load average before the run {os.getloadavg()[0]:.1f}")
    print(f"| RK4 sub-steps | configuration | N | quiet env-steps/s | busy env-steps/s | "
          f"quiet / 1 thread | busy / 1 thread | (medians of {args.rounds} rounds)")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for nsub in args.substeps:
        rows.append((nsub, "single", 1))
        rows += [(nsub, name, n) for n in SIZES for name, _ in modes if (nsub, n, name) in envs]
    for key in rows:
        nsub, name, n = key
        q = float(np.median(res[("quiet", *key)]))
        b = float(np.median(res[("busy", *key)]))
        if name == "single":
            label, rq, rb = "one env, gymnasium.make", "", ""
        else:
            ref = (nsub, "1 thread", n)
            label = f"vector, {name}"
            rq = f"{q / float(np.median(res[('quiet', *ref)])):.2f}"
            rb = f"{b / float(np.median(res[('busy', *ref)])):.2f}"
        print(f"| {nsub} | {label} | {n} | {q:,.0f} | {b:,.0f} | {rq} | {rb} |")

if __name__ == "__main__":
    main()
