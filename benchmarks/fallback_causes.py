"""Why the tightened problem needs slack: docs/fallback.md.

    python benchmarks/fallback_causes.py [--seeds 20] [--start 96000] [--p 0.9] [--out F]

The SMPC planner re-solves at a lower p (``lower_p``) when its plan at the requested p needs
constraint slack. This script runs each scene twice per seed:

1. the default agent (its detections tracked, agents/tracking.py), counting the episodes and
   steps planned below p; and the same with ``tracking=False`` (each detection as it comes);
2. the same agent without the lower-p fallback (``fallback=("brake",)``): its soft plans at p
   are applied as they are, and each one is taken apart from the plan's public fields: which
   rows need slack (road bounds or obstacle half-planes, eq. 3.8 and 3.12 tightened), at which
   horizon steps k, and how much; and whether the episode stayed clear of the obstacles and
   inside the bounds without the fallback;
3. the untracked agent on detections whose per-step jitter is moved into their per-episode
   offset (same total std): the control for the cause.

An obstacle row is violated by ``rhs - n . (s_k, e_y,k)`` (``Plan.rhs`` holds the tightened
right-hand side), a road row by how far e_y,k lies outside ``road_bounds -/+ gamma_road``.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
from collections import Counter
from datetime import date
from pathlib import Path

import numpy as np

import smpc_gym
from smpc_gym.agents.smpc_agent import SMPCAgent
from smpc_gym.benchmark.metrics import format_rate

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("StaticObstacle", "Crosswind", "Crosswind_bus")
TOL = 1e-3  # m: the planner's slack tolerance (PlannerSettings.slack_tolerance)
EY, S = 4, 5


def row_violations(plan) -> tuple[np.ndarray, np.ndarray]:
    """(T,) road and (T,) obstacle violation (m, >= 0) of a plan's states at steps 1..T."""
    X = plan.states[1:]
    lo = plan.road_bounds[0] + plan.gamma_road
    hi = plan.road_bounds[1] - plan.gamma_road
    road = np.maximum(np.maximum(lo - X[:, EY], X[:, EY] - hi), 0.0)
    if plan.active.any():
        n = plan.normals[plan.active]
        lhs = n[..., 0] * X[None, :, S] + n[..., 1] * X[None, :, EY]
        obstacle = np.maximum(plan.rhs[plan.active] - lhs, 0.0).max(axis=0)
    else:
        obstacle = np.zeros(X.shape[0])
    return road, obstacle


def jitter_free(scene: str) -> dict:
    """The scene's detection error with its per-step jitter moved into the per-episode
    offset: the same total std per axis, no jump of the detected position between steps."""
    det = smpc_gym.make(scene).unwrapped.config.detection
    s, ey = det.std
    return {"detection": {"offset_std_s": s, "offset_std_ey": ey, "jitter_std_s": 0.0,
                          "jitter_std_ey": 0.0}}


def run_default(scene: str, seeds, p: float, tracking: bool = True,
                **overrides) -> tuple[int, int, int]:
    """Episodes with a plan below p, steps below p, steps."""
    episodes, below_steps, steps = 0, 0, 0
    for sd in seeds:
        env = smpc_gym.make(scene, **overrides)
        agent = SMPCAgent(env, p=p, tracking=tracking)
        obs, _ = env.reset(seed=sd)
        done, below = False, False
        while not done:
            action, _ = agent.predict(obs)
            if agent.last_plan.status in ("lower_p", "brake"):
                below = True
                below_steps += 1
            steps += 1
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
        episodes += below
        env.close()
    return episodes, below_steps, steps


def run_without_lower_p(scene: str, seeds, p: float) -> dict:
    """Soft plans at p, taken apart; the episodes' outcomes without the lower-p fallback (the
    detections tracked)."""
    kinds: Counter = Counter()
    first_k, last_k, depth = [], [], []
    soft_episodes, contacts, off_road, steps, soft = 0, 0, 0, 0, 0
    for sd in seeds:
        env = smpc_gym.make(scene)
        agent = SMPCAgent(env, p=p, fallback=("brake",))  # tracked, as the default
        obs, _ = env.reset(seed=sd)
        done, any_soft, contact, outside = False, False, False, False
        while not done:
            action, _ = agent.predict(obs)
            plan = agent.last_plan
            steps += 1
            if plan.status == "soft":
                road, obstacle = row_violations(plan)
                need = (road > TOL) | (obstacle > TOL)
                if need.any():
                    any_soft = True
                    soft += 1
                    kinds[("road" if (road > TOL).any() else "")
                          + ("+" if (road > TOL).any() and (obstacle > TOL).any() else "")
                          + ("obstacle" if (obstacle > TOL).any() else "")] += 1
                    ks = np.nonzero(need)[0] + 1
                    first_k.append(int(ks[0]))
                    last_k.append(int(ks[-1]))
                    depth.append(float(max(road.max(), obstacle.max())))
            obs, _, term, trunc, info = env.step(action)
            contact |= bool(info.get("collision", False))
            outside |= bool(info.get("bound_violation", False))
            done = term or trunc
        soft_episodes += any_soft
        contacts += contact
        off_road += outside
        env.close()
    return dict(kinds=kinds, first_k=np.array(first_k), last_k=np.array(last_k),
                depth=np.array(depth), soft_episodes=soft_episodes, soft=soft, steps=steps,
                contacts=contacts, off_road=off_road)


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                              capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _rate(k: int, n: int) -> str:
    return format_rate(k, n, decimals=0)


def _median_max(a: np.ndarray, fmt: str) -> str:
    return f"{np.median(a):{fmt}}, {a.max():{fmt}}" if a.size else "-"


def page(args, results) -> list[str]:
    n = args.seeds
    out = ["# Why plans fall back below p", "",
           f"Generated by `python benchmarks/fallback_causes.py --seeds {n} --start "
           f"{args.start} --p {args.p}` on {date.today()} at commit {_commit()} "
           f"({platform.machine()}, {platform.python_version()}), seeds {args.start}-"
           f"{args.start + n - 1}.", "",
           "The planner's plan at the requested p needs slack when no input sequence meets "
           "every tightened constraint; by default it then re-solves at the levels of "
           "`PlannerSettings.fallback_ps` (0.8, 0.6, 0.5) and applies the first plan that "
           "needs none (`lower_p`). The first table counts those episodes with the default "
           "agent, whose detections are tracked (`smpc_gym.agents.tracking`), and takes apart "
           "its soft plans: the same seeds without the lower-p step "
           "(`fallback=(\"brake\",)`: the soft plan at p is applied) and takes every soft "
           "plan apart: which rows need slack, at which horizon steps k (1 = the first "
           "predicted state, which the inputs barely move), and how far they are broken.", "",
           "| scene | episodes below p (default) | steps below p | soft plans at p | "
           "rows needing slack | first k (median, max) | last k (median, max) | "
           "largest violation (median, max, m) | contact / off road without lower_p |",
           "|---|---|---|---|---|---|---|---|---|"]
    for scene, (d, r, _, _) in results.items():
        ep, bs, st = d
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(r["kinds"].items())) or "-"
        fk, lk, dp = r["first_k"], r["last_k"], r["depth"]
        out.append(f"| {scene} | {_rate(ep, n)} | {bs / st:.1%} | {r['soft']} "
                   f"({r['soft_episodes']} episodes) | {kinds} | {_median_max(fk, '.0f')} | "
                   f"{_median_max(lk, '.0f')} | {_median_max(dp, '.3f')} | {r['contacts']}/{n} / "
                   f"{r['off_road']}/{n} |")
    out += ["", "Reading: a row that needs slack at k = 1 is broken by the state the ego is "
            "already in, whatever the inputs; lowering p for the whole horizon removes it "
            "only by shrinking every row's tightening.", "",
            "## The cause: the detections' per-step jitter", "",
            "The detected obstacle position carries a per-episode offset and a white per-step "
            "jitter (`DetectionNoise`). Planned on as it comes, the estimate moves between two "
            "steps by about sqrt(2) times the jitter's std; alongside the obstacle the near "
            "rows cannot follow. The same seeds: the agent without tracking, with tracking "
            "(the default), and without tracking on detections whose jitter is moved into "
            "the offset (the same total std per axis, so the same tightening; the control):",
            "",
            "| scene | episodes below p, untracked | tracked (default) | untracked, "
            "jitter-free detections |",
            "|---|---|---|---|"]
    for scene, (d, _, c, u) in results.items():
        out.append(f"| {scene} | {_rate(u[0], n)} | {_rate(d[0], n)} | {_rate(c[0], n)} |")
    out.append("")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--start", type=int, default=96000)
    ap.add_argument("--p", type=float, default=0.9)
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--out", type=Path, default=None, help="write the page here")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    seeds = range(args.start, args.start + args.seeds)
    results = {s: (run_default(s, seeds, args.p), run_without_lower_p(s, seeds, args.p),
                   run_default(s, seeds, args.p, tracking=False, **jitter_free(s)),
                   run_default(s, seeds, args.p, tracking=False))
               for s in args.scenes}
    text = "\n".join(page(args, results))
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
