"""Env throughput: one env through gymnasium.make (fine RK4 plant) and the vector env.

    python benchmarks/bench_env.py            # medians of 5 repeats, printed as a table
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import smpc_gym  # noqa: F401

ENV = "smpc_gym/Crosswind-v0"


def single(n_steps: int = 20000, n_substeps: int = 5) -> float:
    env = gym.make(ENV, n_substeps=n_substeps)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    for _ in range(200):
        env.step(a)
    t = time.perf_counter()
    for _ in range(n_steps):
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    return n_steps / (time.perf_counter() - t)


def vector(n_envs: int, n_steps: int, n_substeps: int = 5) -> float:
    venv = gym.make_vec(ENV, num_envs=n_envs, vectorization_mode="vector_entry_point",
                        n_substeps=n_substeps)
    venv.reset(seed=0)
    a = np.zeros((n_envs, 2), np.float32)
    for _ in range(5):
        venv.step(a)
    t = time.perf_counter()
    for _ in range(n_steps):
        venv.step(a)
    return n_envs * n_steps / (time.perf_counter() - t)


def main(repeats: int = 5) -> None:
    rows = []
    for nsub in (5, 1):
        rows.append((f"single env via gymnasium.make, RK4 {nsub} x {0.05 / nsub:.2f} s",
                     np.median([single(n_substeps=nsub) for _ in range(repeats)])))
        for n in (1, 64, 1024):
            steps = {1: 5000, 64: 400, 1024: 60}[n]
            rows.append((f"vector env N={n}, RK4 {nsub} sub-steps",
                         np.median([vector(n, steps, nsub) for _ in range(repeats)])))
    print(f"| configuration | env-steps/s (median of {repeats}) |")
    print("|---|---|")
    for name, v in rows:
        print(f"| {name} | {v:,.0f} |")


if __name__ == "__main__":
    main()
