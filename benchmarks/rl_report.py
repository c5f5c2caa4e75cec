"""The side-by-side table of the RL comparison (docs/rl/README.md) from bench results folders:
return, collision rate (all and at fault) and episode-violation rate with Wilson 95% intervals,
mean cost (violating steps per episode), min clearance, comfort (RMS lateral acceleration and jerk),
control-step time, the safety filter's intervention rate, and for RL agents the training
budget (env steps, wall time) of the checkpoint used.

    python benchmarks/rl_report.py out/rl_Crosswind out/rl_StaticObstacle

A later folder's cell (scenario, agent) replaces an earlier folder's: re-run some agents into
a new folder and list it last.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from smpc_gym.agents.rl import checkpoint_meta
from smpc_gym.benchmark.metrics import wilson_ci
from smpc_gym.benchmark.report import cells_of


def _rate(xs: list[float]) -> str:
    k, n = int(round(sum(xs))), len(xs)
    _, lo, hi = wilson_ci(k, n)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]"


def _budget(spec: dict, scenario: str) -> str:
    """Env steps and wall time of the checkpoint an (RL or filtered RL) agent ran with."""
    spec = spec.get("inner", spec)
    if spec.get("kind") != "rl":
        return "-"
    try:
        meta = checkpoint_meta(spec["checkpoints"][scenario])[1]
    except (FileNotFoundError, ValueError, KeyError):
        return "?"
    return f"{meta.get('timesteps', 0) / 1e3:.0f}k / {meta.get('wall_time', 0) / 60:.0f} min"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="smpc-gym bench results folders")
    args = ap.parse_args()
    try:
        cells_of([Path(f) for f in args.folders])  # the folders exist, of one at-fault rule
    except (FileNotFoundError, ValueError) as exc:
        raise SystemExit(str(exc)) from None
    print("| scenario | agent | n | return | collision | at fault | any violation | "
          "cost / episode | min clearance m | a_lat rms | jerk rms | step ms median / p95 | "
          "filter modified | RL training (steps / wall) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    # a later folder's (scenario, agent) cell replaces an earlier one's (re-runs of some agents)
    cells: dict[tuple[str, str], tuple[list[dict], dict]] = {}
    for folder in args.folders:
        rows = list(csv.DictReader((Path(folder) / "episodes.csv").open()))
        manifest = json.loads((Path(folder) / "manifest.json").read_text())
        specs = (manifest.get("suite") or {}).get("agents") or {}
        found: dict[tuple[str, str], list[dict]] = defaultdict(list)
        for r in rows:
            if r["status"] == "ok":
                found[(r["scenario"], r["agent"])].append(r)
        for key, rs in found.items():
            cells[key] = (rs, specs.get(key[1], {}))
    for (scen, agent), (rs, spec) in cells.items():
        f = {k: np.array([float(r[k]) for r in rs]) for k in (
            "return", "collision", "collision_at_fault", "any_violation", "violation_rate",
            "steps", "min_clearance", "a_lat_rms", "jerk_rms", "step_time_median",
            "step_time_p95")}
        cost = f["violation_rate"] * f["steps"]
        mod = "-"
        counts = [json.loads(r["plan_status"]) for r in rs if r["plan_status"]]
        fc = [c for c in counts if "filter_pass" in c]
        if fc:
            total = sum(sum(v for k, v in c.items() if k.startswith("filter_")) for c in fc)
            changed = sum(c.get("filter_filtered", 0) + c.get("filter_fallback", 0)
                          for c in fc)
            mod = f"{changed / max(total, 1):.1%}"
        print(f"| {scen} | {agent} | {len(rs)} | {f['return'].mean():.1f} | "
              f"{_rate(list(f['collision']))} | {_rate(list(f['collision_at_fault']))} | "
              f"{_rate(list(f['any_violation']))} | "
              f"{cost.mean():.2f} | {f['min_clearance'].mean():.2f} | "
              f"{f['a_lat_rms'].mean():.2f} | {f['jerk_rms'].mean():.2f} | "
              f"{np.median(f['step_time_median']):.2f} / {np.median(f['step_time_p95']):.2f}"
              f" | {mod} | {_budget(spec, scen)} |")


if __name__ == "__main__":
    main()
