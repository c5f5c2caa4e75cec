"""Shared pieces of the studies: a planner input from a real observation, planned clearance,
and the writer of each study's CSV, figure and write-up."""

from __future__ import annotations

import csv
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ..agents.smpc_agent import decode_observation
from ..obstacles.ellipse import signed_distance
from ..planning import PlannerInput, PlannerSettings, SMPCPlanner


def make_study_env(scenario: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make("smpc_gym/<scenario>-v0", **kwargs)``: the studies run the planners on
    the layout-v0 ids their write-ups were measured on (the planners read either layout), so
    gymnasium's notice that a -v1 id exists is not shown for them."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*is out of date", category=DeprecationWarning)
        return gym.make(f"smpc_gym/{scenario}-v0", **kwargs)


def single_horizon_input(distance: float, offset: float = 0.0, v: float = 20.0,
                         scenario: str = "StaticObstacle") -> tuple[PlannerInput, Any]:
    """The planner input of a real first observation with ONE static obstacle placed exactly
    at (distance, offset) ahead of the ego (its detection std as the env reports it)."""
    env = make_study_env(scenario, obstacles=[{"s0": distance, "e_y": offset}], v0=v,
                         v0_jitter=0.0, e_y0_jitter=0.0,
                         wind={"mean": 0.0, "turbulence_std": 0.0, "components": []})
    obs, _ = env.reset(seed=0)
    inp = decode_observation(obs)
    inp.obstacles[0, 1], inp.obstacles[0, 2] = distance, offset - inp.x0[4]
    cfg = env.unwrapped.config
    env.close()
    return inp, cfg


def plan_once(inp: PlannerInput, cfg, **settings: Any):
    """Single-horizon plan (thesis Algorithm 1) with the given planner settings."""
    planner = SMPCPlanner(cfg.params, cfg.dt, PlannerSettings(**settings), n_obstacles=5)
    plan = planner.plan_single_horizon(inp)
    return plan, planner


def planned_clearance(plan, inp: PlannerInput) -> float:
    """Smallest signed distance of the planned (s, e_y) to the detected obstacle's ellipse
    enclosing both bodies (m, the one the plan was made with, per step): the margin the plan
    keeps beyond its contact boundary."""
    o = inp.obstacles[0]
    so, eo = o[1], inp.x0[4] + o[2]
    ax = plan.obstacle_axes[0]
    return float(min(signed_distance(x[5], x[4], so, eo, ax[k, 0], ax[k, 1])
                     for k, x in enumerate(plan.states[1:])))


@dataclass
class StudyResult:
    """What a study writes: rows (CSV), figures, and a write-up in Markdown."""

    name: str
    rows: list[dict[str, Any]]
    figures: list[Path] = field(default_factory=list)
    text: str = ""
    claims: dict[str, bool] = field(default_factory=dict)

    def write(self, out: Path) -> Path:
        out.mkdir(parents=True, exist_ok=True)
        with (out / f"{self.name}.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(self.rows[0]))
            w.writeheader()
            w.writerows(self.rows)
        md = [f"# Study: {self.name}", "", self.text, ""]
        md += [f"![{p.stem}]({p.name})" for p in self.figures]
        md += ["", f"Numbers: [{self.name}.csv]({self.name}.csv). Claims checked:", ""]
        md += [f"- {k}: {'yes' if v else 'NO'}" for k, v in self.claims.items()]
        path = out / f"{self.name}.md"
        path.write_text("\n".join(md) + "\n")
        return path


def save_figure(fig, out: Path, name: str, dpi: int = 110) -> Path:
    """Lay out ``fig``, write it to ``out/<name>.png`` (creating ``out``) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def monotone(values, increasing: bool = True, tol: float = 1e-6) -> bool:
    d = np.diff(np.asarray(values, float))
    return bool(np.all(d >= -tol) if increasing else np.all(d <= tol))
