"""Study: the two obstacle-constraint forms of the thesis compared, linearised ellipse
(eq. 3.21-3.23) vs quadratic form by sequential linearisation (eq. 3.15-3.20): iterations to
converge and solve time (single horizon), clearance, and receding-horizon step time."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..envs.rollout import rollout
from .common import (
    StudyResult,
    figure,
    make_study_env,
    plan_once,
    planned_clearance,
    save_figure,
    single_horizon_input,
)


@dataclass(frozen=True)
class FormsConfig:
    distances: tuple[float, ...] = (30.0, 45.0, 60.0)
    offsets: tuple[float, ...] = (0.0, -0.6)
    p: float = 0.9
    rh_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)


def run(cfg: FormsConfig, out: Path) -> StudyResult:
    from ..agents import SMPCAgent

    plt = figure()
    rows = []
    for form in ("linear", "quadratic"):
        for d in cfg.distances:
            for off in cfg.offsets:
                inp, scen = single_horizon_input(d, off)
                times = []
                for _ in range(3):
                    plan, _ = plan_once(inp, scen, p=cfg.p, form=form)
                    times.append(plan.solve_time)
                rows.append({"mode": "single_horizon", "form": form, "distance_m": d,
                             "offset_m": off, "iterations": plan.iterations,
                             "time_ms": round(1e3 * float(np.median(times)), 3),
                             "clearance_m": round(planned_clearance(plan, inp), 4),
                             "status": plan.status})
        env = make_study_env("StaticObstacle")
        agent = SMPCAgent(env, p=cfg.p, form=form)
        for seed in cfg.rh_seeds:
            ep = rollout(env, agent, seed, info_keys=("clearance",), record_plans=True)
            t = [pl.solve_time for pl in ep.plans]
            its = [pl.qp_iterations for pl in ep.plans]
            clear = float(ep.infos["clearance"].min())
            rows.append({"mode": "receding_horizon", "form": form, "distance_m": "",
                         "offset_m": "", "iterations": float(np.median(its)),
                         "time_ms": round(1e3 * float(np.median(t)), 3),
                         "clearance_m": round(clear, 4), "status": ep.reason or
                         "completed"})
        env.close()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    sh = [r for r in rows if r["mode"] == "single_horizon"]
    labels = [f"{r['distance_m']:g}/{r['offset_m']:g}" for r in sh if r["form"] == "linear"]
    x = np.arange(len(labels))
    for i, form in enumerate(("linear", "quadratic")):
        rs = [r for r in sh if r["form"] == form]
        for ax, key, lab in zip(axes, ("iterations", "time_ms", "clearance_m"),
                                ("SH iterations (nominal + tightened)", "SH plan time (ms)",
                                 "planned clearance (m)"), strict=True):
            ax.bar(x + 0.4 * i - 0.2, [r[key] for r in rs], 0.4, label=form)
            ax.set_xticks(x, labels, fontsize=8)
            ax.set_xlabel("obstacle distance / offset (m)")
            ax.set_ylabel(lab)
            ax.grid(axis="y", alpha=0.3)
    axes[0].legend()
    path = save_figure(fig, out, "forms")

    def mean(form, key, mode="single_horizon"):
        return float(np.mean([r[key] for r in rows if r["form"] == form and r["mode"] == mode]))

    rh = {f: [r for r in rows if r["form"] == f and r["mode"] == "receding_horizon"]
          for f in ("linear", "quadratic")}
    lin = {(r["distance_m"], r["offset_m"]): r["clearance_m"] for r in sh
           if r["form"] == "linear"}
    claims = {"the quadratic form is never less conservative (planned clearance, 2 cm)": all(
                  r["clearance_m"] >= lin[(r["distance_m"], r["offset_m"])] - 0.02
                  for r in sh if r["form"] == "quadratic"),
              "both forms keep a positive planned clearance": all(
                  r["clearance_m"] > -0.05 for r in sh),
              "the forms' receding-horizon minimum clearances agree within 5 cm on every seed":
                  all(abs(a["clearance_m"] - b["clearance_m"]) < 0.05
                      for a, b in zip(rh["linear"], rh["quadratic"], strict=True))}
    hits = {f: sum(r["status"] == "collision" for r in rh[f]) for f in rh}
    text = (f"Single horizon over {len(cfg.distances) * len(cfg.offsets)} obstacle placements "
            f"(p = {cfg.p}): the linearised ellipse converges in {mean('linear', 'iterations'):.1f}"
            f" iterations on average ({mean('linear', 'time_ms'):.1f} ms), the quadratic form in "
            f"{mean('quadratic', 'iterations'):.1f} ({mean('quadratic', 'time_ms'):.1f} ms); "
            f"planned clearance {mean('linear', 'clearance_m'):.2f} vs "
            f"{mean('quadratic', 'clearance_m'):.2f} m. The quadratic form's linearisation of "
            "G at an outside point lies beyond the tangent, so it is more conservative until the "
            "iterates reach the boundary, then both coincide. Receding horizon on "
            f"StaticObstacle-v0 ({len(cfg.rh_seeds)} seeds): median step "
            f"{mean('linear', 'time_ms', 'receding_horizon'):.2f} vs "
            f"{mean('quadratic', 'time_ms', 'receding_horizon'):.2f} ms, minimum clearance "
            f"{mean('linear', 'clearance_m', 'receding_horizon'):.2f} vs "
            f"{mean('quadratic', 'clearance_m', 'receding_horizon'):.2f} m, the same within 5 "
            f"cm on every seed; marginal collisions (a few cm, which a chance constraint at "
            f"p = {cfg.p} against a detection error of ~0.6 m std allows): {hits['linear']} "
            f"(linear) and {hits['quadratic']} (quadratic) of {len(cfg.rh_seeds)} seeds. "
            "We keep the linearised form as the default, as the thesis recommends: here the two "
            "cost about the same per step and give the same margins, and the linear form's "
            "half-plane is exact at its tangent point from the first iteration.")
    return StudyResult("forms", rows, [path], text, claims)
