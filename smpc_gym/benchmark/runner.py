"""The benchmark runner: each episode is a pure function of (scenario, agent, seed).

Episodes run as executor tasks (:mod:`smpc_gym.executor`: a process pool or Ray); each
finished episode is appended to ``episodes.csv`` and fsynced at once, with its trajectory in
``trajectories/``, so a killed run loses nothing and resumes where it stopped. A
``manifest.json`` records the suite, its digest, versions and the machine; a resumed run with
another suite digest or smpc-gym version is refused. An exception inside an episode becomes a
``failed`` row carrying the error; a worker process that dies is retried once, then recorded
as failed; the run continues either way.
"""

from __future__ import annotations

import csv
import importlib
import json
import os
import platform
import time
import traceback
from concurrent.futures import as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import METRICS, episode_metrics
from .suite import Suite

KEY = ("scenario", "agent", "seed")
COLUMNS = (*KEY, "status", "error", "reason", "steps", *METRICS, "nominal_risk",
           "plan_status")


def make_agent(spec: dict[str, Any], env, scenario: str):
    """Build the agent of a resolved suite entry for ``env``."""
    kind = spec["kind"]
    if kind == "smpc":
        from ..agents import SMPCAgent

        return SMPCAgent(env, **spec["config"])
    if kind == "lane_keeping":
        from ..agents import LaneKeepingAgent

        return LaneKeepingAgent(env)
    if kind == "rl":
        from ..agents.rl import load_rl_agent

        return load_rl_agent(spec["checkpoints"][scenario])
    if kind == "factory":
        mod, _, fn = spec["factory"].partition(":")
        return getattr(importlib.import_module(mod), fn)(env)
    raise ValueError(f"unknown agent kind {kind!r}")


INFO_KEYS = {"cost": "cost", "collision": "collision",
             "collision_at_fault": "collision_at_fault",
             "traffic_collisions": "traffic_collisions", "offroad": "offroad",
             "bound": "bound_violation", "clearance": "clearance", "a_lat": "a_lat",
             "jerk": "jerk", "steer_rate": "steer_rate"}
"""Per-step records of the metrics (metrics.episode_metrics) and the ``info`` keys they
come from."""


def run_episode(task: dict[str, Any], out: str | None = None,
                keep_obstacles: bool = False) -> dict[str, Any]:
    """Run one episode and return its row (never raises: errors become a failed row)."""
    import gymnasium as gym

    import smpc_gym  # noqa: F401 - the registry, in any worker
    from smpc_gym.envs.rollout import rollout

    from .video import VIDEO_DIR, plan_rows, record_env, video_name

    row: dict[str, Any] = {k: task[k] for k in KEY}
    try:
        video = bool(task.get("video")) and out is not None
        env = gym.make(task["env"]["id"], **task["env"]["kwargs"],
                       **({"render_mode": "rgb_array"} if video else {}))
        agent = make_agent(task["agent_spec"], env, task["scenario"])
        cfg = env.unwrapped.config
        name = video_name(task["scenario"], task["agent"], task["seed"])
        if video:  # frames are drawn in env.step, outside the timed predict
            from .figures import agent_color

            env.unwrapped.ego_color = agent_color(task["agent"])
            env = record_env(env, Path(out) / VIDEO_DIR, name)

        def obstacle_positions(env, info):  # the true obstacles, for figures and videos
            fr = env.unwrapped._frame
            return (np.where(fr.active[:, None], fr.pos, np.nan), fr.half.copy())

        plans: list = []

        def keep_plan(env, agent):  # the plan made at this state (s, e_y, std), for videos
            rows = plan_rows(getattr(agent, "last_plan", None), float(env.unwrapped.state[5]))
            if rows is not None:
                plans.append(rows[::4])
                if video:
                    env.unwrapped.show_plan(rows)

        ep = rollout(env, agent, task["seed"], info_keys=tuple(INFO_KEYS.values()),
                     on_step=obstacle_positions if keep_obstacles else None,
                     on_action=keep_plan)
        s, ey = ep.states[:, 5], ep.states[:, 4]
        rec = {k: ep.infos[src].astype(float) for k, src in INFO_KEYS.items()}
        rec.update(reward=ep.rewards, step_time=ep.step_times, s=s, e_y=ey,
                   kappa=cfg.road.curvature_at(s))
        row.update(episode_metrics(rec, cfg.dt, cfg.e_ref))
        row.update(status="ok", error="", reason=ep.reason)
        settings = getattr(agent, "settings", None)
        row["nominal_risk"] = 1.0 - settings.p if settings is not None else float("nan")
        counts = {**getattr(agent, "status_counts", {}), **getattr(agent, "solver_counts", {})}
        row["plan_status"] = json.dumps(counts) if counts else ""
        if out is not None:
            folder = Path(out) / "trajectories"
            folder.mkdir(parents=True, exist_ok=True)
            extra = {}
            if keep_obstacles and ep.extras:
                extra["obstacles"] = np.array([e[0] for e in ep.extras], np.float32)
                extra["obstacle_half"] = np.array([e[1] for e in ep.extras], np.float32)
            if plans and len({p.shape for p in plans}) == 1 and len(plans) == ep.length:
                extra["plan"] = np.array(plans, np.float32)
            tmp = folder / f"{name}.tmp.npz"
            np.savez_compressed(tmp, s=np.array(s, np.float32), e_y=np.array(ey, np.float32),
                                states=np.array(ep.states, np.float32),
                                step_time=np.array(rec["step_time"], np.float32),
                                bounds=np.array(cfg.road.bounds(0.5 * cfg.params.width)),
                                e_ref=cfg.e_ref, **extra)
            os.replace(tmp, folder / f"{name}.npz")
        env.close()
    except Exception as exc:  # noqa: BLE001 - an episode's failure is data, not a crash
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                   reason="", steps=0)
        row["traceback"] = traceback.format_exc(limit=5)
    return row


def _episode_task(task: dict[str, Any], out: str) -> dict[str, Any]:
    """Executor entry (module-level, picklable)."""
    return run_episode(task, out, keep_obstacles=True)


def versions() -> dict[str, str]:
    """Versions of the packages that shape the results."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("smpc-gym", "numpy", "scipy", "osqp", "gymnasium", "numba",
                "stable-baselines3", "torch", "highway-env", "ray"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = ""
    return out


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Episode rows of a results file; a later row for the same key replaces an earlier one
    (a failed episode retried on resume)."""
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    last: dict[tuple, dict] = {}
    for r in rows:
        r["seed"] = int(r["seed"])
        last[(r["scenario"], r["agent"], r["seed"])] = r
    return list(last.values())


def _check_manifest(out: Path, suite: Suite, vers: dict[str, str]) -> None:
    path = out / "manifest.json"
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    if old.get("digest") != suite.digest or old.get("versions", {}).get("smpc-gym") != vers[
            "smpc-gym"]:
        raise ValueError(f"{out} holds results of another suite or version (suite "
                         f"{old.get('suite', {}).get('name')!r} digest {old.get('digest')}, "
                         f"smpc-gym {old.get('versions', {}).get('smpc-gym')}); this run is "
                         f"{suite.name!r} digest {suite.digest}, smpc-gym {vers['smpc-gym']}. "
                         "Use another --out.")


def run_suite(suite: Suite, out: str | Path, workers: int = 1, backend: str = "process",
              progress: bool = True, max_episodes: int | None = None,
              video: int = 0) -> list[dict[str, Any]]:
    """Run every task not yet in ``out/episodes.csv``; return all rows of the suite.
    ``max_episodes`` stops after that many new episodes (as a kill would); ``video`` records
    the episodes of the first ``video`` seeds of each (scenario, agent) to ``out/videos``
    (not part of the suite: the results are the same with or without)."""
    from tqdm import tqdm

    from ..executor import make_executor

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    vers = versions()
    _check_manifest(out, suite, vers)
    manifest = {"suite": asdict(suite), "digest": suite.digest, "versions": vers,
                "machine": {"platform": platform.platform(), "python": platform.python_version(),
                            "cpus": os.cpu_count()},
                "backend": backend, "workers": workers,
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    path = out / "episodes.csv"
    done = {(r["scenario"], r["agent"], r["seed"]) for r in read_rows(path)
            if r["status"] == "ok"}
    first = suite.seeds[0]
    filmed = set(suite.seeds[:max(int(video), 0)])
    pending = [dict(t, first_seed=first, video=t["seed"] in filmed) for t in suite.tasks()
               if (t["scenario"], t["agent"], t["seed"]) not in done]
    if max_episodes is not None:
        pending = pending[:max_episodes]
    new_file = not path.is_file()
    attempts: dict[tuple, int] = {}
    bar = tqdm(total=len(pending), desc=f"bench {suite.name}", unit="episode",
               disable=not progress or not pending)
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        if new_file:
            w.writeheader()
        while pending:
            ex = make_executor(backend, workers)
            futures = {ex.submit(_episode_task, t, str(out)): t for t in pending}
            pending = []
            try:
                for fut in as_completed(futures):
                    t = futures[fut]
                    key = (t["scenario"], t["agent"], t["seed"])
                    try:
                        row = fut.result()
                    except (BrokenProcessPool, Exception) as exc:  # noqa: BLE001 - worker died
                        attempts[key] = attempts.get(key, 0) + 1
                        if attempts[key] < 2:
                            pending.append(t)
                            continue
                        row = {**{k: t[k] for k in KEY}, "status": "failed", "steps": 0,
                               "error": f"worker died: {type(exc).__name__}: {exc}"}
                    w.writerow(row)
                    f.flush()
                    os.fsync(f.fileno())
                    bar.update()
            finally:
                ex.shutdown()
    bar.close()
    keys = {(t["scenario"], t["agent"], t["seed"]) for t in suite.tasks()}
    return [r for r in read_rows(path) if (r["scenario"], r["agent"], r["seed"]) in keys]
