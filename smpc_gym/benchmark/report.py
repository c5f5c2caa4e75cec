"""The benchmark report: Markdown tables with 95% intervals and figures, from a results
folder (``episodes.csv``, ``manifest.json``, ``trajectories/``). ``smpc-gym plot DIR``
regenerates it without re-running anything. Figures: :mod:`smpc_gym.benchmark.figures`."""

from __future__ import annotations

import csv
import io
import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from .figures import benchmark_figures, executed_violations
from .metrics import INTERVAL_KIND, METRICS, aggregate
from .runner import manifest_rule, read_rows
from .store import safe_name

TABLE_METRICS = ("collision_at_fault", "collision", "traffic_collisions", "offroad",
                 "between_lanes_max",
                 "any_violation", "violation_rate", "min_clearance",
                 "ey_rms", "extra_length", "a_lat_max", "jerk_rms", "steer_rate_max",
                 "return", "step_time_median", "step_time_p95", "step_time_max",
                 "real_time_factor")


LEAD_METRICS = ("collision_at_fault", "offroad", "return", "min_clearance", "step_time_p95")
"""The short table that leads each scenario of the report: at-fault collision rate, off-road
rate, return, minimum clearance (m) and the 95th percentile of the control-step time (ms)."""


def _fmt(m: float, lo: float, hi: float) -> str:
    if not np.isfinite(m):
        return "-"
    digits = 2 if abs(m) < 100 else 0
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _groups(rows: list[dict[str, Any]]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """ok rows by scenario, then agent; a metric missing from an older file reads as NaN."""
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        if r["status"] == "ok":
            r = {**{m: "nan" for m in METRICS}, **{k: v for k, v in r.items() if v != ""},
                 "nominal_risk": r.get("nominal_risk", "")}
            out.setdefault(r["scenario"], {}).setdefault(r["agent"], []).append(r)
    return out


def at_fault_rule(folder: Path) -> int:
    """The at-fault rule a results folder's collisions were judged by (its manifest's
    ``at_fault_rule``; 1 for a folder written before rules were numbered)."""
    path = Path(folder) / "manifest.json"
    manifest = json.loads(path.read_text()) if path.is_file() else {}
    return manifest_rule(manifest) if isinstance(manifest, dict) else 1


def cells_of(folders: list[Path]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The finished episodes (status ``ok``) of several results folders by (scenario,
    agent); a later folder's cell replaces an earlier folder's (a re-run of some agents).
    Folders judged by different at-fault rules are refused, naming each folder's rule."""
    rules = {str(f): at_fault_rule(Path(f)) for f in folders}
    if len(set(rules.values())) > 1:
        raise ValueError("these results folders were judged by different at-fault rules "
                         f"({', '.join(f'{f}: rule {r}' for f, r in rules.items())}): "
                         "their at-fault rates cannot be compared; merge folders of one rule")
    cells: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for folder in folders:
        path = Path(folder) / "episodes.csv"
        if not path.is_file():
            raise FileNotFoundError(f"{path} not found: give `smpc-gym bench --out` folders")
        here: dict[tuple[str, str], list[dict[str, Any]]] = {}
        for r in read_rows(path):
            if r.get("status") == "ok":
                here.setdefault((r["scenario"], r["agent"]), []).append(r)
        cells.update(here)
    return cells


def results_table(rows: list[dict[str, Any]], metrics=TABLE_METRICS) -> str:
    """Markdown: one table per scenario, agents as rows ranked by their at-fault collision
    rate (then the total collision rate), mean [95% interval] per metric; each header names
    its interval (Wilson or bootstrap)."""
    lines = []
    head = " | ".join(f"{m} ({INTERVAL_KIND.get(m, 'bootstrap')})" for m in metrics)
    for scen, agents in _groups(rows).items():
        lines += [f"### {scen}", "", "| agent | n | " + head + " |",
                  "|---|---|" + "---|" * len(metrics)]
        ranked = sorted(agents.items(), key=lambda kv: (
            np.nan_to_num(aggregate(kv[1], "collision_at_fault")[0], nan=2.0),
            np.nan_to_num(aggregate(kv[1], "collision")[0], nan=2.0)))
        for agent, rs in ranked:
            cells = [_fmt(*aggregate(rs, m)) for m in metrics]
            lines.append(f"| {agent} | {len(rs)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _ranked(agents: dict[str, list[dict[str, Any]]]) -> list[tuple[str, list[dict[str, Any]]]]:
    return sorted(agents.items(), key=lambda kv: (
        np.nan_to_num(aggregate(kv[1], "collision_at_fault")[0], nan=2.0),
        np.nan_to_num(aggregate(kv[1], "collision")[0], nan=2.0)))


def lead_tables(rows: list[dict[str, Any]], figures: dict[str, str] | None = None) -> str:
    """Markdown: per scenario the short table of :data:`LEAD_METRICS` (mean [95% interval],
    agents ranked as in :func:`results_table`) and the scenario's trajectory figure, if any
    (``figures``: scenario -> file name)."""
    names = {"collision_at_fault": "at-fault collisions", "offroad": "off road",
             "return": "return", "min_clearance": "min clearance m",
             "step_time_p95": "step time p95 ms"}
    lines = []
    for scen, agents in _groups(rows).items():
        lines += [f"### {scen}", "", "| agent | n | " + " | ".join(
            names[m] for m in LEAD_METRICS) + " |", "|---|---|" + "---|" * len(LEAD_METRICS)]
        for agent, rs in _ranked(agents):
            lines.append(f"| {agent} | {len(rs)} | " + " | ".join(
                _fmt(*aggregate(rs, m)) for m in LEAD_METRICS) + " |")
        lines.append("")
        if figures and scen in figures:
            lines += [f"![trajectories of {scen}]({figures[scen]})", ""]
    return "\n".join(lines)


def summary_csv(rows: list[dict[str, Any]], metrics=TABLE_METRICS) -> str:
    """CSV of the full table: one row per (scenario, agent) with the episode count and, per
    metric, its mean and 95% interval (``<metric>``, ``<metric>_lo``, ``<metric>_hi``)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["scenario", "agent", "n", *[f"{m}{s}" for m in metrics
                                            for s in ("", "_lo", "_hi")]])
    for scen, agents in _groups(rows).items():
        for agent, rs in _ranked(agents):
            w.writerow([scen, agent, len(rs), *[f"{v:.6g}" for m in metrics
                                               for v in aggregate(rs, m)]])
    return out.getvalue()


def status_counts(rows: list[dict[str, Any]]) -> dict[tuple[str, str], tuple[int, Counter]]:
    """Planner status and solver counts summed over every ok episode of each (scenario,
    agent): {(scenario, agent): (episodes, counts)}."""
    out: dict[tuple[str, str], tuple[int, Counter]] = {}
    for r in rows:
        if r["status"] != "ok" or not r.get("plan_status"):
            continue
        n, c = out.get((r["scenario"], r["agent"]), (0, Counter()))
        c.update(json.loads(r["plan_status"]))
        out[(r["scenario"], r["agent"])] = (n + 1, c)
    return out


PLAN_STATUSES = ("optimal", "soft", "lower_p", "brake", "failed")
"""The statuses of one planning call (smpc_gym.planning.SMPCPlanner.counts)."""
BELOW_P = ("lower_p", "brake")
"""Statuses of a plan not run at the requested p: re-solved at a lower risk level
(``PlannerSettings.fallback_ps``), or the braking plan."""


def below_p_shares(rows: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, float]]:
    """Per (scenario, agent) with plan statuses: the share of planning steps and of episodes
    run below the requested p (:data:`BELOW_P`), each also split by status:
    {(scenario, agent): {"steps": share, "episodes": share, "lower_p_steps": ..., ...}}."""
    acc: dict[tuple[str, str], list] = {}
    for r in rows:
        if r["status"] != "ok" or not r.get("plan_status"):
            continue
        c = json.loads(r["plan_status"])
        steps = sum(int(c.get(k, 0)) for k in PLAN_STATUSES)
        if steps == 0:
            continue
        a = acc.setdefault((r["scenario"], r["agent"]), [0, 0, 0, Counter(), Counter()])
        below = {k: int(c.get(k, 0)) for k in BELOW_P}
        a[0] += steps
        a[1] += 1
        a[2] += int(sum(below.values()) > 0)
        a[3].update(below)
        a[4].update({k: int(v > 0) for k, v in below.items()})
    out = {}
    for key, (steps, eps, eps_below, by_status, eps_by_status) in acc.items():
        d = {"steps": sum(by_status.values()) / steps, "episodes": eps_below / eps}
        for k in BELOW_P:
            d[f"{k}_steps"] = by_status[k] / steps
            d[f"{k}_episodes"] = eps_by_status[k] / eps
        out[key] = d
    return out


def _below_p_table(rows: list[dict[str, Any]]) -> list[str]:
    shares = below_p_shares(rows)
    if not shares:
        return []
    lines = ["", "## Plans below the requested p", "",
             "Share of planning steps (and of episodes with at least one such step) whose plan "
             "was not run at the agent's p: `lower_p` re-solved at a lower p (the planner's "
             "`fallback_ps`) because the "
             "tightened problem needed slack, `brake` the braking fallback.", "",
             "| scenario | agent | steps below p | episodes below p | lower_p steps | "
             "brake steps |", "|---|---|---|---|---|---|"]
    for (scen, agent), d in sorted(shares.items()):
        lines.append(f"| {scen} | {agent} | {d['steps']:.1%} | {d['episodes']:.1%} | "
                     f"{d['lower_p_steps']:.1%} | {d['brake_steps']:.1%} |")
    return lines


def _failures(failed: list[dict[str, Any]], total: int) -> list[str]:
    lines = ["## Failed episodes", "", f"{len(failed)} of {total} episodes failed; the tables "
             "below leave them out.", ""]
    return lines + [f"- {r['scenario']} / {r['agent']} / seed {r['seed']}: {r['error']}"
                    for r in failed] + [""]


def write_report(folder: str | Path) -> list[Path]:
    """Write ``report.md`` and its figures; returns the written paths."""
    folder = Path(folder)
    rows = read_rows(folder / "episodes.csv")
    if not rows:
        raise ValueError(f"{folder / 'episodes.csv'} holds no episodes")
    try:
        manifest = json.loads((folder / "manifest.json").read_text()) \
            if (folder / "manifest.json").is_file() else {}
    except ValueError as exc:
        raise ValueError(f"{folder / 'manifest.json'} is not valid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise ValueError(f"{folder / 'manifest.json'} is not a bench manifest (a "
                         f"{type(manifest).__name__}, not a mapping)")
    groups = _groups(rows)
    figs = benchmark_figures(folder, groups)
    failed = [r for r in rows if r["status"] != "ok"]
    suite = manifest.get("suite", {})
    lines = [f"# Benchmark report: suite {suite.get('name', '?')}", "",
             f"Digest {manifest.get('digest', '?')}; smpc-gym "
             f"{manifest.get('versions', {}).get('smpc-gym', '?')}; "
             f"{manifest.get('machine', {}).get('platform', '?')}, "
             f"{manifest.get('machine', {}).get('cpus', '?')} CPUs; seeds "
             f"{suite.get('seeds', '?')}.", ""]
    if failed:
        lines += _failures(failed, len(rows))
    lines += ["Every agent faced the same episodes (same seeds: the same wind, obstacles and "
              "traffic) and is scored on the same metrics from the env's `info`. Cells: mean "
              "[95% interval] over episodes; rates (0/1 per episode) with the Wilson score "
              "interval, every other metric with a percentile bootstrap of the mean over "
              "episodes (2000 resamples, seeded), so no bound leaves the metric's range. "
              "Agents are ranked by their at-fault collision rate (`collision_at_fault`: "
              "the ego's front struck, or it was changing lanes), then by the total "
              "collision rate.", "",
              "## Results", ""]
    if groups:
        traj = {s: f"trajectories_{safe_name(s)}.png" for s in groups
                if f"trajectories_{safe_name(s)}.png" in {p.name for p in figs}}
        lines += [lead_tables(rows, traj), "## All metrics", "",
                  "Every metric per scenario (also in `summary.csv`).", "", results_table(rows)]
        summary = folder / "summary.csv"
        summary.write_text(summary_csv(rows))
        tables = [summary]
    else:
        tables = []
        lines += ["No episode finished.", ""]
    pts = executed_violations(groups)
    if pts:
        lines += ["## Executed violations vs p", "",
                  "Per-step rate of `info['cost']` = 1 pooled over each planner's episodes, "
                  "Wilson 95% (steps treated as independent, so the interval is optimistic).",
                  "", "| scenario | agent | p | violating steps | rate [95%] |",
                  "|---|---|---|---|---|"]
        lines += [f"| {q['scenario']} | {q['agent']} | {q['p']:g} | {q['violations']} / "
                  f"{q['steps']} | {q['rate']:.4f} [{q['lo']:.4f}, {q['hi']:.4f}] |"
                  for q in pts]
        lines.append("")
    lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})\n" for p in figs]
    videos = sorted(p for p in (folder / "videos").glob("*") if p.suffix in (".mp4", ".gif"))
    if videos:
        lines += ["", "## Episode videos", ""] + [f"- [{p.stem}](videos/{p.name})"
                                                  for p in videos]
    counts = status_counts(rows)
    if counts:
        lines += ["", "## Planner status counts (summed over all episodes)", ""]
        lines += [f"- {scen} / {agent} ({n} episodes): " + ", ".join(
            f"{k} {v}" for k, v in sorted(c.items())) for (scen, agent), (n, c) in counts.items()]
    lines += _below_p_table(rows)
    lines += ["", "## Metrics", ""] + [f"- `{k}` ({INTERVAL_KIND[k]}): {v}"
                                       for k, v in METRICS.items()]
    report = folder / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return [report, *figs, *tables]
