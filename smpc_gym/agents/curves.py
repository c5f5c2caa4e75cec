"""Learning curves of ``smpc-gym train`` runs: the columns of a run's ``curve.csv``, the SMPC
and MPC reference lines on the runs' evaluation seeds, and the figures of a folder of runs
(mean and range over seeds against env steps and wall time)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .. import registry
from .rl import evaluate_on_seeds

CURVE_SEEDS: tuple[int, ...] = tuple(range(20_000, 20_020))
"""Episode seeds of a training run's periodic evaluations (its learning curve and the SMPC and
MPC reference lines): 20 validation seeds. The hyperparameter search evaluates on the first ten
(:data:`~smpc_gym.agents.tuning.VALIDATION_SEEDS`). None is among the benchmark's evaluation
seeds (``EVAL_SEEDS`` and the RL suites, 10000-10049); on a replay env a seed picks a recorded
scene by ``seed mod N``, so there both sets play the same scenes with other noise."""
CURVE_FIELDS = ("timesteps", "wall_time", "return", "return_std", "cost", "collision_rate",
                "length", "train_return", "train_cost", "lagrange_multiplier")
"""The columns of a run's ``curve.csv``, one row per periodic evaluation: env steps, wall
time (s), the evaluation episodes' mean return, its standard deviation, mean cost (the env's
``info["cost"]`` summed over an episode: its violating steps), collision rate and length; the
mean return and cost of the latest training episodes (SB3's episode buffer, up to 100); the
Lagrange multiplier (PPO-Lagrangian, else NaN)."""


def reference_lines(env_id: str, eval_seeds: tuple[int, ...] = CURVE_SEEDS,
                    env_kwargs: dict | None = None) -> dict[str, dict[str, float]]:
    """SMPC (default p) and MPC evaluated on the training's evaluation seeds."""
    import gymnasium as gym

    from .smpc_agent import MPCAgent, SMPCAgent

    env = gym.make(env_id, **(env_kwargs or {}))
    out = {}
    for name, cls in (("SMPC", SMPCAgent), ("MPC", MPCAgent)):
        agent = cls(env)
        out[name] = evaluate_on_seeds(agent.predict, env_id, eval_seeds, env_kwargs,
                                      reset=agent.reset)
    env.close()
    return out


def seed_band(runs: list[dict[str, np.ndarray]], xkey: str, metric: str, points: int = 50
              ) -> tuple[np.ndarray, ...]:
    """(x grid, mean, min, max, number of seeds) of ``metric`` over seeds on a grid up to the
    longest run; each point uses the runs that reached it (a shorter run's seeds drop out)."""
    grid = np.linspace(0.0, max(r[xkey][-1] for r in runs), points)
    ys = np.array([np.where(grid <= r[xkey][-1], np.interp(grid, r[xkey], r[metric]), np.nan)
                   for r in runs])
    n = np.sum(~np.isnan(ys), axis=0)
    return grid, np.nanmean(ys, 0), np.nanmin(ys, 0), np.nanmax(ys, 0), n


def run_algorithm(run: str | Path) -> str:
    """The algorithm of a run folder, upper case (``"PPO_LAG"``): its checkpoint's ``algo``
    when ``checkpoint/model.json`` names one, else the longest registered algorithm name the
    folder's name (``<algo>_<scene>_s<k>``) starts with, else the folder's name."""
    run = Path(run)
    meta = run / "checkpoint" / "model.json"
    if meta.is_file():
        algo = json.loads(meta.read_text()).get("algo")
        if isinstance(algo, str) and algo:
            return algo.upper()
    known = sorted(registry.algorithm_names(), key=len, reverse=True)
    for name in known:
        if run.name.startswith(name + "_"):
            return name.upper()
    return run.name.upper()


def plot_learning_curves(folder: str | Path) -> list[Path]:
    """Figures of every ``*/curve.csv`` under ``folder``: return, cost and collision rate vs
    env steps and vs wall time, mean and range over the seeds that reached each point (up to
    the longest run, :func:`seed_band`), SMPC/MPC as horizontal lines
    (``references.json``). Also writes ``curves_summary.csv``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    from ..benchmark.figures import agent_color, legend_outside

    folder = Path(folder)
    groups: dict[str, list[dict[str, np.ndarray]]] = {}
    budgets: dict[str, float] = {}  # PPO-Lagrangian runs: the cost budget line
    for path in sorted(folder.glob("*/curve.csv")):
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            continue
        algo = run_algorithm(path.parent)
        meta = path.parent / "checkpoint" / "model.json"
        if meta.is_file():
            lag = json.loads(meta.read_text()).get("lagrangian")
            if lag:
                budgets[algo] = float(lag["settings"]["cost_budget"])
        groups.setdefault(algo, []).append(
            {k: np.array([float(r.get(k) or "nan") for r in rows]) for k in CURVE_FIELDS})
    refs = {}
    if (folder / "references.json").is_file():
        refs = json.loads((folder / "references.json").read_text())
    written = []
    metrics = (("return", "evaluation return"), ("cost", "episode cost (violating steps)"),
               ("collision_rate", "collision rate"))
    summary = []
    for xkey, xlabel in (("timesteps", "env steps"), ("wall_time", "wall time (s)")):
        fig, axes = plt.subplots(1, 3, figsize=(15, 4))
        for ax, (m, label) in zip(axes, metrics, strict=True):
            for algo, runs in groups.items():
                grid, mu, lo, hi, n = seed_band(runs, xkey, m)
                seeds = f"{len(runs)} seeds" + (f", {n[-1]} to the end" if n[-1] < len(runs)
                                                  else "")
                ax.plot(grid, mu, label=f"{algo} ({seeds})", color=agent_color(algo))
                ax.fill_between(grid, lo, hi, alpha=0.25, color=agent_color(algo), lw=0)
                if xkey == "timesteps":
                    summary.append({"algo": algo, "metric": m, "seeds": len(runs),
                                    "final_mean": float(np.mean([r[m][-1] for r in runs])),
                                    "final_min": float(np.min([r[m][-1] for r in runs])),
                                    "final_max": float(np.max([r[m][-1] for r in runs]))})
            for name, ref in refs.items():  # "SMPC" / "MPC": the benchmark's smpc / mpc
                ax.axhline(ref[m], color=agent_color(name), ls="--", label=name)
            if m == "cost":
                for algo, d in budgets.items():
                    ax.axhline(d, color=agent_color(algo), ls=":", lw=2,
                               label=f"{algo} cost budget")
                if budgets:
                    ax.legend(handles=[h for h in ax.get_lines()
                                       if "budget" in str(h.get_label())], fontsize=8)
            ax.set_xlabel(xlabel)
            if xkey == "timesteps":  # 200k, 1M: readable on every budget
                ax.xaxis.set_major_formatter(EngFormatter(sep=""))
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        legend_outside(axes[-1])
        fig.tight_layout()
        out = folder / f"learning_curves_vs_{'steps' if xkey == 'timesteps' else 'time'}.png"
        fig.savefig(out, dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(out)
    if summary:
        with (folder / "curves_summary.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(summary[0]))
            w.writeheader()
            w.writerows(summary)
    return written
