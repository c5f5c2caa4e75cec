"""Study: how accurately the QP must be solved for the SMPC to keep its margin. Receding
horizon on the obstacle scenarios with OSQP at eps 1e-3 as it comes (``smpc_realtime``), with
the plans refined to 1 cm under growing ADMM budgets (``refine_max_iter``), by the exact QP
solvers (``solver`` "piqp", "hybrid", "daqp"), and solved to convergence at eps 1e-5 as the
reference: closed-loop minimum clearance against step time."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..envs.config import EVAL_SEEDS
from ..envs.rollout import rollout
from .common import StudyResult, figure, make_study_env, save_figure

REFERENCE = {"solver": "osqp", "eps": 1e-5, "receding_max_iter": 4000, "refine_max_iter": 0}


@dataclass(frozen=True)
class AccuracyConfig:
    scenarios: tuple[str, ...] = ("StaticObstacle", "Crosswind")
    refine_budgets: tuple[int, ...] = (0, 100, 250, 500)
    """refine_max_iter values (0: no refinement, the real-time preset; 500: the default)."""
    solvers: tuple[str, ...] = ("piqp", "hybrid", "daqp")
    """Exact QP paths run beside OSQP (PlannerSettings.solver), each with its defaults."""
    seeds: tuple[int, ...] = tuple(EVAL_SEEDS[:5])
    p: float = 0.9
    tracking: bool = True
    """Whether the agents track the detections (SMPCAgent's default) or plan on each one as it
    comes (False: the estimate jumps with the per-step jitter)."""


def closed_loop_margin(scenario: str, seeds, **config) -> dict:
    """SMPCAgent(**config) in closed loop on ``smpc_gym/<scenario>-v0`` over ``seeds``: mean and
    smallest minimum clearance (m), collisions, receding-horizon step median / p99 (ms, the
    episode's first, single-horizon plan left out) and the largest plan violation (m)."""
    from ..agents import SMPCAgent

    clear, times, viol, hits = [], [], [], 0
    for seed in seeds:
        env = make_study_env(scenario)
        ep = rollout(env, SMPCAgent(env, **config), seed, info_keys=("clearance",),
                     record_plans=True)
        env.close()
        clear.append(float(ep.infos["clearance"].min()))
        times.append(ep.step_times[1:] * 1e3)  # the first step is the single-horizon plan
        viol.append(max(pl.violation for pl in ep.plans[1:]))
        hits += ep.reason == "collision"
    t = np.concatenate(times)
    return {"mean_min_clearance_m": round(float(np.mean(clear)), 4),
            "min_clearance_m": round(float(np.min(clear)), 4), "collisions": hits,
            "step_median_ms": round(float(np.median(t)), 3),
            "step_p99_ms": round(float(np.percentile(t, 99)), 3),
            "max_violation_m": round(float(np.max(viol)), 4)}


def run(cfg: AccuracyConfig, out: Path) -> StudyResult:
    plt = figure()
    rows = []
    for scenario in cfg.scenarios:
        for budget in cfg.refine_budgets:
            label = "eps 1e-3, no refinement" if budget == 0 else f"refined, budget {budget}"
            margin = closed_loop_margin(scenario, cfg.seeds, p=cfg.p, solver="osqp",
                                        refine_max_iter=budget, tracking=cfg.tracking)
            rows.append({"scenario": scenario, "planner": label, "refine_max_iter": budget,
                         **margin})
        for solver in cfg.solvers:
            margin = closed_loop_margin(scenario, cfg.seeds, p=cfg.p, solver=solver,
                                        tracking=cfg.tracking)
            rows.append({"scenario": scenario, "planner": f"solver {solver}",
                         "refine_max_iter": "", **margin})
        margin = closed_loop_margin(scenario, cfg.seeds, p=cfg.p, tracking=cfg.tracking,
                                    **REFERENCE)
        rows.append({"scenario": scenario, "planner": "reference, eps 1e-5",
                     "refine_max_iter": "", **margin})
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for scenario in cfg.scenarios:
        rs = [r for r in rows if r["scenario"] == scenario]
        ax.plot([r["step_p99_ms"] for r in rs], [r["mean_min_clearance_m"] for r in rs], "o-",
                label=scenario)
        for r in rs:
            ax.annotate(r["planner"].replace("refined, budget ", "+").replace("solver ", ""),
                        (r["step_p99_ms"],
                        r["mean_min_clearance_m"]), fontsize=7, xytext=(4, -8),
                        textcoords="offset points")
    ax.set_xscale("log")
    ax.set(xlabel="receding-horizon step p99 (ms)", ylabel="mean minimum clearance (m)",
           title=f"SMPC p = {cfg.p}: solver accuracy vs closed-loop margin")
    ax.legend()
    path = save_figure(fig, out, "accuracy")

    def get(scenario, planner):
        return next(r for r in rows if r["scenario"] == scenario and r["planner"] == planner)

    full = max(cfg.refine_budgets)
    claims, parts = {}, []
    for s in cfg.scenarios:
        rt = get(s, "eps 1e-3, no refinement")
        ref = get(s, "reference, eps 1e-5")
        best = get(s, f"refined, budget {full}")
        claims[f"{s}: the unrefined eps-1e-3 planner keeps a smaller margin than the "
               "reference"] = rt["mean_min_clearance_m"] < ref["mean_min_clearance_m"] - 0.03
        claims[f"{s}: refined plans come within 5 cm of the reference's margin"] = abs(
            best["mean_min_clearance_m"] - ref["mean_min_clearance_m"]) < 0.05
        exact = [get(s, f"solver {v}") for v in cfg.solvers]
        for v, r in zip(cfg.solvers, exact, strict=True):
            claims[f"{s}: solver {v} keeps every plan within 1 cm and comes within 5 cm of "
                   "the reference's margin"] = (r["max_violation_m"] <= 0.0101 and abs(
                       r["mean_min_clearance_m"] - ref["mean_min_clearance_m"]) < 0.05)
        parts.append(f"{s}: {rt['mean_min_clearance_m']:.2f} m unrefined (p99 "
                     f"{rt['step_p99_ms']:.1f} ms, plans off by up to {rt['max_violation_m']:.2f}"
                     f" m), {best['mean_min_clearance_m']:.2f} m refined with budget {full} "
                     f"(p99 {best['step_p99_ms']:.1f} ms), {ref['mean_min_clearance_m']:.2f} m "
                     f"for the reference (p99 {ref['step_p99_ms']:.0f} ms)"
                     + "".join(f", {r['mean_min_clearance_m']:.2f} m with solver {v} (p99 "
                               f"{r['step_p99_ms']:.1f} ms, plans off by up to "
                               f"{r['max_violation_m']:.3f} m)"
                               for v, r in zip(cfg.solvers, exact, strict=True)))
    def gap(s: str) -> float:
        return (get(s, "reference, eps 1e-5")["mean_min_clearance_m"]
                - get(s, "eps 1e-3, no refinement")["mean_min_clearance_m"])

    gaps = ", ".join(f"{s}: {gap(s):.2f} m" for s in cfg.scenarios)
    detections = ("tracked (the agent's default, `smpc_gym.agents.tracking`)" if cfg.tracking
                  else "as they come (`tracking=False`: the estimate jumps with the per-step "
                  "jitter)")
    text = ("Receding-horizon SMPC (p = {p}, T = 80) over {n} evaluation seeds per scenario, "
            "detections {detections}. Mean minimum clearance in closed loop: {parts}. "
            "OSQP's tolerance at eps 1e-3 is relative to the largest row of the QP (positions "
            "of up to 100 m), so the plans it returns can break the tightened obstacle "
            "constraints by centimetres during an avoidance; the unrefined planner keeps "
            "less margin than the reference by {gaps}. Iterating ADMM on until every "
            "constraint holds to 1 cm (solver osqp, `refine_tolerance`) closes part of that "
            "gap, its budget trading the margin against the step time's tail; the exact paths "
            "(PIQP's interior point alone, the default hybrid: PIQP only where OSQP's answer "
            "is off by more than 1 cm, or DAQP's active set on the condensed QP) keep every "
            "plan within 1 cm. The gap is large on raw detections, whose jitter moves the "
            "obstacle rows at every step, and small on tracked ones (run the study with "
            "`tracking: false` in its config for the other case).").format(
                p=cfg.p, n=len(cfg.seeds), parts="; ".join(parts), gaps=gaps,
                detections=detections)
    return StudyResult("accuracy", rows, [path], text, claims)
