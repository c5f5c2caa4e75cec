"""The benchmark report: Markdown tables with 95% intervals and figures, from a results
folder (``episodes.csv``, ``manifest.json``, ``trajectories/``). ``smpc-gym plot DIR``
regenerates it without re-running anything."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import METRICS, aggregate
from .runner import read_rows, trajectory_name
from .store import safe_name

TABLE_METRICS = ("collision", "offroad", "any_violation", "violation_rate", "min_clearance",
                 "ey_rms", "length_ratio", "a_lat_max", "jerk_rms", "steer_rate_max",
                 "return", "step_time_median", "step_time_p95", "step_time_max",
                 "real_time_factor")
BAR_METRICS = ("collision", "any_violation", "min_clearance", "ey_rms", "a_lat_max",
               "jerk_rms", "return", "step_time_median")


def _fmt(m: float, lo: float, hi: float) -> str:
    if not np.isfinite(m):
        return "-"
    digits = 2 if abs(m) < 100 else 0
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _groups(rows: list[dict[str, Any]]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        if r["status"] == "ok":
            out.setdefault(r["scenario"], {}).setdefault(r["agent"], []).append(r)
    return out


def results_table(rows: list[dict[str, Any]], metrics=TABLE_METRICS) -> str:
    """Markdown: one table per scenario, agents as rows, mean [95% interval] per metric."""
    lines = []
    for scen, agents in _groups(rows).items():
        lines += [f"### {scen}", "", "| agent | n | " + " | ".join(metrics) + " |",
                  "|---|---|" + "---|" * len(metrics)]
        for agent, rs in agents.items():
            cells = [_fmt(*aggregate(rs, m)) for m in metrics]
            lines.append(f"| {agent} | {len(rs)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _figures(folder: Path, rows: list[dict[str, Any]]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    groups = _groups(rows)
    for scen, agents in groups.items():
        names = list(agents)
        fig, axes = plt.subplots(2, 4, figsize=(16, 7))
        for ax, m in zip(axes.ravel(), BAR_METRICS, strict=True):
            stats = [aggregate(agents[a], m) for a in names]
            mu = np.array([s[0] for s in stats])
            err = np.array([[s[0] - s[1], s[2] - s[0]] for s in stats]).T
            ax.bar(range(len(names)), mu, yerr=err, capsize=3, color=[f"C{i}" for i in
                                                                     range(len(names))])
            ax.set_xticks(range(len(names)), names, rotation=40, ha="right", fontsize=8)
            ax.set_title(METRICS[m], fontsize=9)
            ax.grid(axis="y", alpha=0.3)
        fig.suptitle(f"{scen}: mean and 95% interval over episodes")
        written.append(_save(plt, fig, folder / f"metrics_{safe_name(scen)}.png"))
        # a representative episode (the suite's first seed) per agent
        fig, ax = plt.subplots(figsize=(12, 4))
        drawn_obstacles = False
        for i, a in enumerate(names):
            seed = min(r["seed"] for r in agents[a])
            f = folder / "trajectories" / (trajectory_name(
                {"scenario": scen, "agent": a, "seed": seed}) + ".npz")
            if not f.is_file():
                continue
            with np.load(f) as z:
                ax.plot(z["s"], z["e_y"], color=f"C{i}", label=a, lw=1.2)
                if not drawn_obstacles:
                    lo, hi = z["bounds"]
                    ax.axhline(lo, color="k", lw=0.8, ls="--")
                    ax.axhline(hi, color="k", lw=0.8, ls="--", label="CoG bounds (eq. 3.8)")
                    if "obstacles" in z.files and z["obstacles"].size:
                        ob = z["obstacles"]
                        ax.plot(ob[..., 0].ravel(), ob[..., 1].ravel(), ",", color="0.5")
                    drawn_obstacles = True
        ax.set_xlabel("s (m)")
        ax.set_ylabel("e_y (m)")
        ax.set_title(f"{scen}: trajectories, seed {min(r['seed'] for r in rows)} (grey: "
                     "obstacle centres over time)")
        ax.legend(fontsize=8, ncol=4)
        ax.grid(alpha=0.3)
        written.append(_save(plt, fig, folder / f"trajectories_{safe_name(scen)}.png"))
    # solve-time distribution over all episodes
    fig, ax = plt.subplots(figsize=(9, 4))
    agent_names = sorted({r["agent"] for r in rows if r["status"] == "ok"})
    for i, a in enumerate(agent_names):
        files = [folder / "trajectories" / (trajectory_name(r) + ".npz") for r in rows
                 if r["agent"] == a and r["status"] == "ok"]
        times = [np.load(f)["step_time"] for f in files if f.is_file()]
        if times:
            t = 1e3 * np.concatenate(times)
            ax.hist(t, bins=np.logspace(-2, 2.5, 60), histtype="step", color=f"C{i}", label=a)
    ax.set_xscale("log")
    ax.set_xlabel("control-step time (ms)")
    ax.set_ylabel("steps")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    written.append(_save(plt, fig, folder / "step_times.png"))
    # violation rate vs the nominal 1 - p of the SMPC agents
    pts = []
    for scen, agents in groups.items():
        for a, rs in agents.items():
            risk = float(rs[0]["nominal_risk"]) if rs[0]["nominal_risk"] != "" else np.nan
            if np.isfinite(risk):
                pts.append((scen, a, risk, aggregate(rs, "bound_violation_rate"),
                            aggregate(rs, "violation_rate")))
    fig, ax = plt.subplots(figsize=(6, 5))
    for j, (scen, a, risk, bv, v) in enumerate(pts):
        ax.errorbar(risk, v[0], yerr=[[v[0] - v[1]], [v[2] - v[0]]], fmt="o", color=f"C{j}",
                    label=f"{scen} {a}")
        ax.plot(risk, bv[0], "x", color=f"C{j}")
    ax.plot([0, 0.5], [0, 0.5], "k--", lw=0.8, label="1 - p")
    ax.set_xlabel("nominal risk 1 - p")
    ax.set_ylabel("per-step violation rate (o: any, x: road bounds)")
    ax.set_xlim(-0.01, 0.52)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    written.append(_save(plt, fig, folder / "violation_vs_risk.png"))
    return written


def write_report(folder: str | Path) -> list[Path]:
    """Write ``report.md`` and its figures; returns the written paths."""
    folder = Path(folder)
    rows = read_rows(folder / "episodes.csv")
    if not rows:
        raise ValueError(f"{folder / 'episodes.csv'} holds no episodes")
    manifest = json.loads((folder / "manifest.json").read_text()) \
        if (folder / "manifest.json").is_file() else {}
    figs = _figures(folder, rows)
    failed = [r for r in rows if r["status"] != "ok"]
    suite = manifest.get("suite", {})
    lines = [f"# Benchmark report: suite {suite.get('name', '?')}", "",
             f"Digest {manifest.get('digest', '?')}; smpc-gym "
             f"{manifest.get('versions', {}).get('smpc-gym', '?')}; "
             f"{manifest.get('machine', {}).get('platform', '?')}, "
             f"{manifest.get('machine', {}).get('cpus', '?')} CPUs; seeds "
             f"{suite.get('seeds', '?')}.", "",
             "Every agent faced the same episodes (same seeds: the same wind, obstacles and "
             "traffic) and is scored on the same metrics from the env's `info`. Cells: mean "
             "[95% interval] over episodes (Wilson for rates).", "",
             "## Results", "", results_table(rows), "## Figures", ""]
    lines += [f"![{p.stem}]({p.name})" for p in figs]
    lines += ["", "## Metrics", ""] + [f"- `{k}`: {v}" for k, v in METRICS.items()]
    statuses = sorted({(r["scenario"], r["agent"], r["plan_status"]) for r in rows
                       if r.get("plan_status")})
    if statuses:
        lines += ["", "## Planner status counts (first episode row per agent)", ""]
        seen = set()
        for scen, agent, st in statuses:
            if (scen, agent) not in seen:
                seen.add((scen, agent))
                lines.append(f"- {scen} / {agent}: {st}")
    if failed:
        lines += ["", "## Failed episodes", ""] + [
            f"- {r['scenario']} / {r['agent']} / seed {r['seed']}: {r['error']}" for r in failed]
    report = folder / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return [report, *figs]
