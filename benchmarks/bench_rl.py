"""RL baselines on this machine: training throughput (env steps per second of ``model.learn``
with 1 torch thread) for the shipped presets and for the SAC replay ratios the preset was
chosen from, and the plateau test of the training curves under a folder.

    python benchmarks/bench_rl.py                 # throughput table
    python benchmarks/bench_rl.py --plateau runs/rl   # plateau of every */*/curve.csv

Plateau: a run has plateaued when the mean evaluation return over the last 20% of
its budget is within 2% of its best evaluation (of the best's magnitude). The best of many
evaluations sits above the level the curve settles at, so the table also gives the gap in
units of the episodes' spread (return std / sqrt(episodes), averaged over the last 20%; every
evaluation uses the same seeds, so this is a scale, not the evaluation-to-evaluation noise),
and the mean of the 20% before the last (60-80% of the budget): a flat curve has the two
means equal. "To the final level": env steps and wall time of the first evaluation from which
every mean over the next 20% of the budget stays within 2% of the last 20%'s.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np
import torch

import smpc_gym  # noqa: F401
from smpc_gym.agents.training import EVAL_SEEDS, TrainingRun

SAC_RATIOS = ({"n_envs": 1, "train_freq": 1, "gradient_steps": 1},
              {"n_envs": 1, "train_freq": 8, "gradient_steps": 4},
              {"n_envs": 4, "train_freq": 4, "gradient_steps": 2},
              {"n_envs": 8, "train_freq": 4, "gradient_steps": 2})


def throughput(algo: str, steps: int, env_id: str = "smpc_gym/Crosswind-v0",
               **override) -> float:
    """Env steps/s of ``steps`` steps of learning (SAC: after its warm-up)."""
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(1)
    n_envs = override.pop("n_envs", None)
    run = TrainingRun(algo, env_id, seed=0, timesteps=steps, progress=False, n_envs=n_envs)
    venv = run.make_env()
    cls = {"ppo": PPO, "sac": SAC, "ppo_lag": PPO}[algo]
    kw = {**run.algo_kwargs, **override}
    if algo == "sac":
        kw["learning_starts"] = 0  # steady-state training, not the warm-up
    model = cls(run.policy, venv, seed=0, device="cpu", verbose=0, **kw)
    t = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - t)


def plateau(curve: Path, eval_episodes: int = len(EVAL_SEEDS)) -> dict[str, float]:
    """The plateau test of one ``curve.csv`` (evaluations of ``eval_episodes`` episodes)."""
    rows = list(csv.DictReader(curve.open()))
    ts = np.array([float(r["timesteps"]) for r in rows])
    ret = np.array([float(r["return"]) for r in rows])
    std = np.array([float(r["return_std"]) for r in rows])
    last = ts >= 0.8 * ts[-1]
    tail = ret[last]
    before = ret[(ts >= 0.6 * ts[-1]) & ~last]
    best = float(ret.max())
    gap = (best - tail.mean()) / max(abs(best), 1e-9)
    se = float(std[last].mean()) / np.sqrt(eval_episodes)
    # to the final level: the first evaluation from which every mean over the next 20% of
    # the budget stays within 2% of the last 20%'s mean
    wall = np.array([float(r["wall_time"]) for r in rows])
    level = tail.mean()
    near = [abs(ret[(ts >= t) & (ts <= t + 0.2 * ts[-1])].mean() - level) <= 0.02 * abs(level)
            for t in ts]
    reach = len(ts) - 1
    while reach > 0 and near[reach - 1]:
        reach -= 1
    return {"steps": ts[-1], "wall_s": float(rows[-1]["wall_time"]), "best": best,
            "last20": float(tail.mean()), "gap": float(gap),
            "prev20": float(before.mean()) if before.size else float("nan"),
            "plateau": bool(gap <= 0.02),
            "gap_se": float((best - tail.mean()) / se) if se > 0 else float("nan"),
            "steps_to_best": float(ts[int(np.argmax(ret))]),
            "steps_to_final": float(ts[reach]), "wall_to_final": float(wall[reach])}


def finished(run: Path) -> bool:
    """Whether a run folder's checkpoint has spent its budget (else no plateau verdict)."""
    meta = run / "checkpoint" / "model.json"
    if not meta.is_file():
        return (run / "final.json").is_file()
    m = json.loads(meta.read_text())
    return int(m.get("timesteps", 0)) >= int(m.get("budget", 1 << 62))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plateau", default=None, help="folder of <scenario>/<run>/curve.csv")
    args = ap.parse_args()
    if args.plateau:
        print("| folder / run | env steps | wall time (min) | best return | mean of last 20% | "
              "gap | plateau (gap <= 2%) | gap / (std / sqrt(n)) | mean of 60-80% | "
              "steps to best | "
              "to the final level: steps / min |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for c in sorted(Path(args.plateau).glob("*/*/curve.csv")):
            p = plateau(c)
            verdict = ("yes" if p["plateau"] else "no") if finished(c.parent) else "running"
            print(f"| {c.parent.parent.name} / {c.parent.name} | {p['steps']:,.0f} | "
                  f"{p['wall_s'] / 60:.0f} | {p['best']:.1f} | {p['last20']:.1f} | "
                  f"{p['gap']:.1%} | {verdict} | {p['gap_se']:.1f} | "
                  f"{p['prev20']:.1f} | {p['steps_to_best']:,.0f} | "
                  f"{p['steps_to_final']:,.0f} / {p['wall_to_final'] / 60:.0f} |")
        return
    print("| algorithm | settings | env steps/s (Crosswind-v0, 1 torch thread) |")
    print("|---|---|---|")
    print(f"| PPO | preset (8 envs, n_steps 256, batch 512, 20 epochs) | "
          f"{throughput('ppo', 32768):,.0f} |", flush=True)
    print(f"| PPO-Lagrangian | preset (as PPO) | {throughput('ppo_lag', 32768):,.0f} |",
          flush=True)
    for r in SAC_RATIOS:
        ratio = r["gradient_steps"] / (r["n_envs"] * r["train_freq"])
        print(f"| SAC | {r['n_envs']} envs, train_freq {r['train_freq']}, gradient_steps "
              f"{r['gradient_steps']} (ratio 1/{1 / ratio:.0f}) | "
              f"{throughput('sac', 4000, **dict(r)):,.0f} |", flush=True)


if __name__ == "__main__":
    main()
