"""The traffic suite's page, docs/traffic.md, from bench results folders.

    smpc-gym bench benchmarks/suites/traffic.yaml --workers 2 --out out/traffic
    python benchmarks/traffic_table.py out/traffic [more folders] --commit <rev>

Per scene and agent: at-fault collisions, all collisions and off-road episodes (Wilson 95%
intervals), the longest time the ego spent more than 1 m from every lane centre, the episodes
where that exceeded 3 s, and the return (bootstrap 95% interval). Then every SMPC episode that
left the road or collided at fault, with what the trajectory shows (where it left, how fast
it was turning, how many of its plans ran below p) and the one-line cause read from
``benchmarks/traffic_causes.yaml`` (``"<scenario> <seed>": cause``), and a figure of one such
episode per scene (docs/img/traffic/), and the return against at-fault rate figure of a scene
where ``benchmarks/pareto.py --out docs/img/traffic`` drew one. A later folder's cell
(scenario, agent) replaces an earlier folder's.
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import date
from pathlib import Path

import numpy as np

from smpc_gym.benchmark.metrics import bootstrap_ci, wilson_ci
from smpc_gym.benchmark.report import cells_of

ROOT = Path(__file__).resolve().parents[1]
SMPC = "smpc_p0.9"
BETWEEN_LIMIT = 3.0
"""Longest time between lanes the traffic targets allow (s)."""


def read_cells(folders: list[Path]) -> tuple[dict[tuple[str, str], list[dict]], dict[str, Path]]:
    """{(scenario, agent): finished episode rows} (``cells_of``: a later folder's cell
    replaces an earlier one's; folders of different at-fault rules refused), and the folder
    each scenario's SMPC rows came from (for its trajectories)."""
    try:
        cells = cells_of(folders)
        where = {s: folder for folder in folders for s, a in cells_of([folder]) if a == SMPC}
    except (FileNotFoundError, ValueError) as exc:
        sys.exit(str(exc))
    return cells, where


def _rate(rows: list[dict], key: str) -> str:
    k = sum(float(r[key]) > 0 for r in rows)
    rate, lo, hi = wilson_ci(k, len(rows))
    return f"{k}/{len(rows)} [{lo:.2f}, {hi:.2f}]"


def scene_table(cells: dict[tuple[str, str], list[dict]], scen: str) -> list[str]:
    lines = ["| agent | at fault | any collision | off road | longest between lanes (s) | "
             f"episodes > {BETWEEN_LIMIT:.0f} s between lanes | return |",
             "|---|---|---|---|---|---|---|"]
    for (s, agent), rows in sorted(cells.items()):
        if s != scen:
            continue
        between = np.array([float(r["between_lanes_max"]) for r in rows])
        finite = between[np.isfinite(between)]
        longest = f"{finite.max():.2f}" if finite.size else "-"
        over = int(np.sum(finite > BETWEEN_LIMIT))
        g, glo, ghi = bootstrap_ci(np.array([float(r["return"]) for r in rows]))
        lines.append(f"| {agent} | {_rate(rows, 'collision_at_fault')} | "
                     f"{_rate(rows, 'collision')} | {_rate(rows, 'offroad')} | {longest} | "
                     f"{over} | {g:.0f} [{glo:.0f}, {ghi:.0f}] |")
    return lines


def failure_facts(folder: Path, scen: str, seed: str, road, width: float) -> str:
    """What the saved trajectory shows at the failure: where the ego (``width`` m wide) left
    the road (s, e_y, the edge there) and its heading."""
    path = folder / "trajectories" / f"{scen}__{SMPC}__{seed}.npz"
    if not path.is_file():
        return "trajectory not saved"
    d = np.load(path)
    s, ey, st = d["s"].astype(float), d["e_y"].astype(float), d["states"].astype(float)
    right, left = road.edges_at(s)
    half = 0.5 * width
    off = np.flatnonzero((ey - half < right) | (ey + half > left))
    if not off.size:
        return f"episode ended at s = {s[-1]:.0f} m, e_y = {ey[-1]:.2f} m, on the road"
    k = int(off[0])
    return (f"left at s = {s[k]:.1f} m, e_y = {ey[k]:.2f} m (edges {right[k]:.1f} / "
            f"{left[k]:.1f} m), heading {st[k, 3]:+.2f} rad, speed {st[k, 0]:.1f} m/s")


def failure_figure(folder: Path, scen: str, seed: str, road, out: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = folder / "trajectories" / f"{scen}__{SMPC}__{seed}.npz"
    if not path.is_file():
        return None
    d = np.load(path)
    s, ey = d["s"].astype(float), d["e_y"].astype(float)
    grid = np.linspace(s.min(), s.max(), 400)
    right, left = road.edges_at(grid)
    fig, ax = plt.subplots(figsize=(8.0, 2.8))
    ax.fill_between(grid, right, left, color="0.92", label="road")
    for i in range(road.n_lanes):
        ax.axhline(road.lane_center(i), color="0.7", lw=0.6, ls="--")
    ax.plot(s, ey, color="C0", label=f"{SMPC} (seed {seed})")
    ax.set_xlabel("s (m)")
    ax.set_ylabel("e_y (m)")
    ax.set_title(f"{scen}, seed {seed}")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{scen}_{seed}.png"
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return target


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "traffic.md")
    ap.add_argument("--commit", required=True, help="the revision the results were run at")
    ap.add_argument("--causes", type=Path, default=ROOT / "benchmarks" / "traffic_causes.yaml")
    args = ap.parse_args()
    import gymnasium as gym
    import yaml

    import smpc_gym  # noqa: F401 - registers the envs
    from smpc_gym.benchmark.suite import scenario_entry

    causes = yaml.safe_load(args.causes.read_text()) if args.causes.is_file() else {}
    cells, where = read_cells(args.folders)
    seeds = sorted({int(r["seed"]) for rows in cells.values() for r in rows})
    counts = sorted({len(rows) for rows in cells.values()})
    per_cell = (f"{counts[0]} per cell" if len(counts) == 1 else
                " or ".join(map(str, counts)) + " seeds per cell from the first seed (each row "
                "gives its count)")
    text = ["# Traffic scenes", "",
            f"Generated by `python benchmarks/traffic_table.py` on {date.today()} from "
            f"results run at commit `{args.commit}`: `smpc-gym bench "
            "benchmarks/suites/traffic.yaml` (seeds "
            f"{seeds[0]}-{seeds[-1]}, {per_cell}; every scene and agent of the suite that "
            "ran).", "",
            "Rates with Wilson 95% intervals, returns with bootstrap 95% intervals. *At "
            "fault*: the ego's front struck, or it was changing lanes and not evading a car "
            "cutting in (docs/contract.md, section At-fault rule). "
            "*Between lanes*: the ego's CoG more than 1 m from every lane centre. The RL "
            "agents run only on the held-out part of each recording they were trained on "
            "(the `_heldout` scenes: the scenes or episodes they never saw).", ""]
    failures: list[str] = []
    figures: list[str] = []
    for scen in dict.fromkeys(s for s, _ in cells):
        text += [f"## {scen}", "", *scene_table(cells, scen), ""]
        pareto = ROOT / "docs" / "img" / "traffic" / f"pareto_{scen}.png"
        if pareto.is_file():  # benchmarks/pareto.py --out docs/img/traffic
            text += [f"![{scen}: return against at-fault rate](img/traffic/{pareto.name})", ""]
        if (scen, SMPC) not in cells:
            continue
        entry = scenario_entry(scen)[1]
        env = gym.make(entry["id"], **entry["kwargs"])
        road, width = env.unwrapped.config.road, float(env.unwrapped.config.params.width)
        env.close()
        drawn = False
        for r in cells[(scen, SMPC)]:
            kind = [k for k, key in (("off road", "offroad"), ("at fault", "collision_at_fault"))
                    if float(r[key]) > 0]
            if not kind:
                continue
            facts = failure_facts(where[scen], scen, r["seed"], road, width)
            status = json.loads(r["plan_status"]) if r["plan_status"] else {}
            below = status.get("lower_p", 0) + status.get("brake", 0)
            cause = causes.get(f"{scen} {r['seed']}", "not yet looked at")
            failures.append(f"| {scen} | {r['seed']} | {', '.join(kind)} | {facts}; "
                            f"{below} of {r['steps']} plans below p | {cause} |")
            if not drawn:
                fig = failure_figure(where[scen], scen, r["seed"], road,
                                     ROOT / "docs" / "img" / "traffic")
                if fig is not None:
                    figures.append(f"![{scen}, seed {r['seed']}](img/traffic/{fig.name})")
                    drawn = True
    text += ["## The SMPC's failures", ""]
    if failures:
        text += ["| scene | seed | kind | what the trajectory shows | cause |",
                 "|---|---|---|---|---|", *failures, "", *figures, ""]
    else:
        text += ["No SMPC episode left the road or collided at fault.", ""]
    args.out.write_text("\n".join(text) + "\n")
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
