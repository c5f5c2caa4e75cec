"""A/B of the SMPC step time: this checkout against another git revision or other planner
settings, interleaved.

    python benchmarks/bench_planner_ab.py --ref 792626c [--rounds 3] [--streams 1 5 merge]
    python benchmarks/bench_planner_ab.py --ref-settings '{"hybrid_skip_below": 0}' \
        --streams merge

The revision is checked out into a temporary git worktree (without ``--ref``, both sides run
this checkout); ``--settings`` / ``--ref-settings`` are SMPCAgent options (JSON) of each side.
Each round runs the same stream once under each side, in fresh processes, so both see the same
drift of this shared host.
Streams: ``1`` / ``5``: 200 steps of Crosswind-v0 with 1 or 5 obstacles (T = 40, p = 0.9);
``merge`` / ``lane_drop`` / ``highway``: 300 steps of recorded traffic (HighwayMergeReplay-v1,
HighwayLaneDropReplay-v1, HighwayReplay-v1, seed 10000) with the SMPC at its defaults (p = 0.9,
traffic rules and lane choice on). Prints medians / p95 / p99 over all rounds, and the ratios
(ref / this: above 1 this checkout is faster).
"""

from __future__ import annotations

import argparse
import json
from contextlib import nullcontext
from pathlib import Path

import numpy as np
from revision import ROOT, checkout, run_child

CHILD = """
import os, sys, time
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"] = "1"
import json
import gymnasium as gym, numpy as np
import smpc_gym
from smpc_gym.agents import SMPCAgent
TRAFFIC = {"merge": "HighwayMergeReplay-v1", "lane_drop": "HighwayLaneDropReplay-v1",
           "highway": "HighwayReplay-v1"}
if sys.argv[1] in TRAFFIC:
    env = gym.make("smpc_gym/" + TRAFFIC[sys.argv[1]])
    ag = SMPCAgent(env, **{"p": 0.9, **json.loads(sys.argv[2])})
    obs, _ = env.reset(seed=10000)
    steps = 300
else:
    obst = [{"s0": 70.0}]
    if sys.argv[1] == "5":
        obst += [{"s0": 150.0, "e_y": 3.5, "v_s": 15.0}, {"s0": 40.0, "e_y": 3.5, "v_s": 21.0},
                 {"s0": 200.0}, {"s0": -20.0, "e_y": 3.5, "v_s": 24.0}]
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=obst)
    ag = SMPCAgent(env, **{"p": 0.9, "horizon": 40, **json.loads(sys.argv[2])})
    obs, _ = env.reset(seed=0)
    steps = 200
ts = []
for k in range(steps):
    t = time.perf_counter()
    a, _ = ag.predict(obs)
    ts.append(time.perf_counter() - t)
    obs, _, term, trunc, _ = env.step(a)
    if term or trunc:
        break
print(" ".join(f"{x * 1e3:.5f}" for x in ts[5:]))
"""


def _times(tree: Path, stream: str, settings: str) -> np.ndarray:
    return np.array(run_child(tree, CHILD, stream, settings).split(), dtype=float)


def _settings(text: str, flag: str) -> str:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise SystemExit(f"{flag} must be a JSON object of SMPCAgent options: {e}") from None
    if not isinstance(value, dict):
        raise SystemExit(f"{flag} must be a JSON object of SMPCAgent options, got {text!r}")
    return json.dumps(value, sort_keys=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ref", help="git revision to compare against (default: this checkout)")
    ap.add_argument("--settings", default="{}", help="SMPCAgent options of this side (JSON)")
    ap.add_argument("--ref-settings", default="{}", help="SMPCAgent options of the ref side")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--streams", "--obstacles", nargs="+", default=["1", "5"],
                    choices=["1", "5", "merge", "lane_drop", "highway"],
                    help="1 / 5: Crosswind with that many obstacles; merge, lane_drop, "
                         "highway: recorded traffic")
    args = ap.parse_args()
    mine, theirs = _settings(args.settings, "--settings"), _settings(args.ref_settings,
                                                                      "--ref-settings")
    if args.ref is None and mine == theirs:
        raise SystemExit("nothing to compare: give --ref, or --settings / --ref-settings that "
                         "differ")
    ref_name = " ".join(x for x in (args.ref or "this checkout", theirs if theirs != "{}" else "")
                        if x)
    with checkout(args.ref) if args.ref else nullcontext(ROOT) as base:
        for n in args.streams:
            runs: dict[str, list[np.ndarray]] = {"ref": [], "this": []}
            for _ in range(args.rounds):
                runs["ref"].append(_times(base, n, theirs))
                runs["this"].append(_times(ROOT, n, mine))
            ref, this = (np.percentile(np.concatenate(runs[k]), [50, 95, 99])
                         for k in ("ref", "this"))
            fmt = " / ".join
            label = f"{n} obstacle(s), T = 40" if n in ("1", "5") else f"traffic {n}"
            this_name = "this checkout" + (f" {mine}" if mine != "{}" else "")
            print(f"{label}: {ref_name} median / p95 / p99 "
                  f"{fmt(f'{x:.2f}' for x in ref)} ms; {this_name} "
                  f"{fmt(f'{x:.2f}' for x in this)} ms; ratio "
                  f"{fmt(f'{x:.1f}x' for x in ref / this)}", flush=True)

if __name__ == "__main__":
    main()
