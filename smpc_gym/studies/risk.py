"""Study: effect of the risk parameter p (single horizon, thesis 3.2 / results "effect of
risk parameter"): planned trajectories and clearance for several p around one obstacle, and
the feasibility boundary (largest p planned without slack) against obstacle distance and
uncertainty level."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .common import (
    StudyResult,
    figure,
    monotone,
    plan_once,
    planned_clearance,
    save_figure,
    single_horizon_input,
)


@dataclass(frozen=True)
class RiskConfig:
    ps: tuple[float, ...] = (0.5, 0.7, 0.9, 0.95, 0.99)
    distance: float = 45.0
    offset: float = -0.5
    boundary_offset: float = 1.25
    boundary_distances: tuple[float, ...] = (20.0, 25.0, 30.0, 40.0, 50.0, 60.0)
    boundary_scales: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    boundary_ps: tuple[float, ...] = (0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 0.995)


def run(cfg: RiskConfig, out: Path) -> StudyResult:
    plt = figure()
    rows = []
    inp, scen = single_horizon_input(cfg.distance, cfg.offset)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 4.2))
    clear = []
    for p in cfg.ps:
        plan, _ = plan_once(inp, scen, p=p, feedback=False)
        c = planned_clearance(plan, inp)
        clear.append(c)
        k = int(np.argmin(np.abs(plan.states[1:, 5] - cfg.distance)))
        rows.append({"part": "p_sweep", "p": p, "distance_m": cfg.distance, "noise_scale": 1.0,
                     "status": plan.status, "planned_clearance_m": round(c, 4),
                     "gamma_at_obstacle_m": round(float(plan.gamma_obstacles[0, k]), 4),
                     "max_ey_m": round(float(plan.states[:, 4].max()), 4)})
        ax.plot(plan.states[:, 5], plan.states[:, 4], label=f"p = {p} ({c:.2f} m)")
    ea, eb = plan.obstacle_axes[0, k]
    t = np.linspace(0, 2 * np.pi, 100)
    ax.fill(cfg.distance + ea * np.cos(t), cfg.offset + eb * np.sin(t), color="0.7",
            label="ellipse enclosing both bodies")
    ax.set_xlabel("s (m)")
    ax.set_ylabel("e_y (m)")
    ax.set_title("planned trajectories (single horizon, open-loop Sigma)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    # feasibility boundary
    for scale in cfg.boundary_scales:
        best = []
        for d in cfg.boundary_distances:
            inp_d, scen_d = single_horizon_input(d, cfg.boundary_offset)
            inp_d.obstacles[0, 7:9] *= scale  # the obstacle's detection std too
            feasible = [p for p in cfg.boundary_ps if plan_once(
                inp_d, scen_d, p=p, feedback=False, noise_scale=scale,
                fallback=())[0].status == "optimal"]
            pmax = max(feasible) if feasible else float("nan")
            best.append(pmax)
            rows.append({"part": "boundary", "p": pmax, "distance_m": d, "noise_scale": scale,
                         "status": "largest feasible p" if feasible else "none feasible",
                         "planned_clearance_m": "", "gamma_at_obstacle_m": "", "max_ey_m": ""})
        ax2.plot(cfg.boundary_distances, best, "o-", label=f"uncertainty x {scale:g}")
    ax2.set_xlabel("obstacle distance ahead (m)")
    ax2.set_ylabel("largest p planned without slack")
    ax2.set_title(f"feasibility boundary (obstacle {cfg.boundary_offset:g} m left of centre)")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    path = save_figure(fig, out, "risk")
    b = [r for r in rows if r["part"] == "boundary"]
    by_scale = [np.nanmean(np.nan_to_num([r["p"] for r in b if r["noise_scale"] == sc],
                                         nan=0.0)) for sc in cfg.boundary_scales]
    nearest = [r["p"] for r in b if r["distance_m"] == min(cfg.boundary_distances)]
    claims = {"planned clearance increases with p": monotone(clear),
              "p = 0.5 plans to touch the enclosing ellipse (clearance ~ 0)": abs(clear[0]) < 0.1,
              "the largest feasible p falls as the uncertainty grows":
                  monotone(by_scale, increasing=False),
              "an obstacle too close is infeasible at every p (steering limits)":
                  bool(np.all(np.isnan(nearest)))}
    text = (f"One static obstacle {cfg.distance:g} m ahead, {abs(cfg.offset):g} m right of the "
            f"ego's lane centre, ego at 20 m/s, thesis Algorithm 1 (nominal then tightened), "
            f"open-loop Sigma (eq. 3.14). Planned clearance beyond the ellipse enclosing both "
            f"bodies: "
            + ", ".join(f"p = {p}: {c:.2f} m" for p, c in zip(cfg.ps, clear, strict=True))
            + ". Larger p widens the margin through gamma = Phi^-1(p) sqrt(n^T Sigma n) "
            "(eq. 3.19), as the thesis reports; p = 0.5 is the deterministic MPC that touches "
            "the enclosing ellipse. Right: the largest p planned without slack, for an obstacle "
            f"{cfg.boundary_offset:g} m left of the lane centre (less room to pass), with "
            "Sigma_w and the detection std scaled together: too close, no p is feasible (the "
            "steering-rate limit); farther, open-loop Sigma has grown and the feasible p falls "
            "again; more uncertainty lowers the whole boundary. Distances stop at 60 m so the "
            "obstacle lies inside the 80 m horizon: near its end, without a terminal "
            "constraint, the plan can leave the avoidance beyond the horizon and any p looks "
            "feasible.")
    return StudyResult("risk", rows, [path], text, claims)
