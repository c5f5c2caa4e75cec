"""Study: effect of the obstacle's location (single horizon, results "effect of obstacle
location"): the same obstacle placed at several distances along the horizon and lateral
offsets; with open-loop Sigma (eq. 3.14) growing along the horizon, the tightening gamma at
the obstacle and the planned margin grow with the obstacle's place in the horizon."""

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
class LocationConfig:
    distances: tuple[float, ...] = (25.0, 35.0, 45.0, 55.0, 65.0)
    offsets: tuple[float, ...] = (0.0, -0.5, -1.0)
    p: float = 0.95
    model: str = "lpv_euler"
    """The thesis's model (Euler LPV, its Sigma_w); the exact default is reported beside."""


def run(cfg: LocationConfig, out: Path) -> StudyResult:
    plt = figure()
    rows = []
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    margins = {}
    for off in cfg.offsets:
        gam, mar = [], []
        for d in cfg.distances:
            inp, scen = single_horizon_input(d, off)
            smpc, _ = plan_once(inp, scen, p=cfg.p, feedback=False, model=cfg.model)
            mpc, _ = plan_once(inp, scen, p=0.5, feedback=False, model=cfg.model)
            k = int(np.argmin(np.abs(smpc.states[1:, 5] - d)))
            g = float(smpc.gamma_obstacles[0, k])
            m = planned_clearance(smpc, inp) - planned_clearance(mpc, inp)
            gam.append(g)
            mar.append(m)
            rows.append({"distance_m": d, "offset_m": off, "p": cfg.p,
                         "step_at_obstacle": k + 1, "gamma_m": round(g, 4),
                         "margin_over_mpc_m": round(m, 4),
                         "sigma_ey_at_obstacle_m": round(float(np.sqrt(
                             smpc.sigma[k + 1, 4, 4])), 4), "status": smpc.status})
        margins[off] = mar
        ax.plot(cfg.distances, gam, "o-", label=f"offset {off:g} m")
        ax2.plot(cfg.distances, mar, "o-", label=f"offset {off:g} m")
    ax.set_xlabel("obstacle distance ahead (m)")
    ax.set_ylabel("tightening gamma at the obstacle (m)")
    ax2.set_xlabel("obstacle distance ahead (m)")
    ax2.set_ylabel(f"planned clearance, p = {cfg.p} minus MPC (m)")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("effect of the obstacle's place in the horizon (single horizon, open-loop "
                 "Sigma)")
    path = save_figure(fig, out, "location")
    g0 = [r["gamma_m"] for r in rows if r["offset_m"] == cfg.offsets[0]]
    exact = []  # the same sweep with the exact (default) model, offset 0
    for d in (cfg.distances[0], cfg.distances[-1]):
        inp, scen = single_horizon_input(d, cfg.offsets[0])
        pl, _ = plan_once(inp, scen, p=cfg.p, feedback=False)
        k = int(np.argmin(np.abs(pl.states[1:, 5] - d)))
        exact.append(float(pl.gamma_obstacles[0, k]))
    claims = {f"gamma grows with the distance (offset {o:g} m)": monotone(
        [r["gamma_m"] for r in rows if r["offset_m"] == o]) for o in cfg.offsets}
    for o in cfg.offsets:
        claims[f"the margin over the MPC is larger at the farthest place (offset {o:g} m)"] = \
            margins[o][-1] > margins[o][0] + 0.05
    text = (f"A static obstacle at {', '.join(f'{d:g}' for d in cfg.distances)} m ahead and "
            f"{', '.join(f'{o:g}' for o in cfg.offsets)} m lateral offsets, ego at 20 m/s, "
            f"p = {cfg.p}, single horizon with the thesis's open-loop Sigma and its model "
            f"({cfg.model}: Euler LPV, whose Sigma_w is mostly its own discretisation error). "
            f"The tightening at "
            f"the obstacle grows from {g0[0]:.2f} m to {g0[-1]:.2f} m (offset "
            f"{cfg.offsets[0]:g}) as the obstacle moves later into the horizon: Sigma_k "
            "accumulates the model-mismatch noise step by step, as the thesis observes. The "
            "planned margin over the deterministic MPC follows (not strictly step by step: "
            "the passing manoeuvre's geometry also changes with the distance). In receding "
            "horizon Sigma restarts from zero at every measurement, so the margin shrinks as "
            "the obstacle approaches. With the exact (default) model the one-step mismatch is "
            "100x smaller and the tightening is set by the detection std: "
            f"{exact[0]:.2f} m at {cfg.distances[0]:g} m and {exact[1]:.2f} m at "
            f"{cfg.distances[-1]:g} m.")
    return StudyResult("location", rows, [path], text, claims)
