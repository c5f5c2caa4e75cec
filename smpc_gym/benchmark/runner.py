"""The benchmark runner: each episode is a pure function of (scenario, agent, seed).

Episodes run as executor tasks (:mod:`smpc_gym.executor`: worker processes or Ray), at most
``workers`` at a time; each finished episode is appended to ``episodes.csv`` and fsynced at
once, its trajectory renamed into ``trajectories/`` (:mod:`.store`), so a killed run loses
nothing and resumes where it stopped. One run holds a folder at a time. ``manifest.json``
records the suite, its digest, versions, a digest of the code and the machine; a resumed run
with another suite digest or smpc-gym version is refused, with other code it is reported.
An exception inside an episode becomes a ``failed`` row carrying the error; a worker that dies
fails only its episode (``worker died``); an episode over its time limit is killed and
recorded (``timeout``); Ctrl-C ends the workers and leaves the folder resumable.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import time
import traceback
import warnings
from concurrent.futures import FIRST_COMPLETED, Future
from concurrent.futures import wait as wait_futures
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .. import registry
from ..envs.attribution import RULE as AT_FAULT_RULE
from .metrics import METRICS, episode_metrics
from .store import (
    ResultsFolder,
    check_names,
    code_digest,
    inside,
    safe_name,
    save_npz_atomic,
)
from .suite import Suite, policy_spec
from .video import VIDEO_DIR

KEY = ("scenario", "agent", "seed")
COLUMNS = (*KEY, "status", "error", "reason", "steps", *METRICS, "nominal_risk",
           "plan_status")


def agent_layout(spec: dict[str, Any], scenario: str) -> str | None:
    """The observation layout an agent of a resolved suite entry must observe in: an RL
    checkpoint's (filtered or not), None for agents that read every layout."""
    spec = policy_spec(spec)
    if spec["kind"] != "rl":
        return None
    from ..agents.rl import checkpoint_layout, checkpoint_meta

    prefix, meta = checkpoint_meta(spec["checkpoints"][scenario])
    return checkpoint_layout(meta, f"checkpoint {prefix.name}")


def checkpoint_digests(suite: Suite) -> dict[str, dict[str, str]]:
    """``"<agent>@<scenario>"`` -> {checkpoint, digest} of every RL checkpoint the suite runs
    (filtered agents' policies included): the manifest records them, and a resumed run whose
    checkpoint files changed behind a name is refused rather than mixing two policies' rows."""
    from ..agents.rl import checkpoint_digest

    found, digests = {}, {}  # a checkpoint serves several scenes and agents: read it once
    for agent, spec in suite.agents.items():
        inner = policy_spec(spec)
        if inner.get("kind") != "rl":
            continue
        for scenario in suite.scenarios:
            if suite.runs(scenario, agent):
                name = inner["checkpoints"][scenario]
                if name not in digests:
                    digests[name] = checkpoint_digest(name)
                found[f"{agent}@{scenario}"] = {"checkpoint": str(name),
                                                "digest": digests[name]}
    return found


def make_agent(spec: dict[str, Any], env, scenario: str):
    """Build the agent of a resolved suite entry for ``env``: the entry of its kind in
    :mod:`smpc_gym.registry` (:func:`~smpc_gym.registry.build_agent`); ValueError naming the
    known kinds for an unknown one."""
    from ..registry import build_agent

    return build_agent(spec, env, scenario)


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
        layout = agent_layout(task["agent_spec"], task["scenario"])
        if layout is not None:  # same episode, observed in the layout the policy was trained on
            env.unwrapped.use_layout(layout)
        agent = make_agent(task["agent_spec"], env, task["scenario"])
        cfg = env.unwrapped.config
        name = video_name(task["scenario"], task["agent"], task["seed"])
        if video:  # frames are drawn in env.step, outside the timed predict
            from .figures import agent_color

            env.unwrapped.ego_color = agent_color(task["agent"])
            env = record_env(env, Path(out) / VIDEO_DIR, name)

        def obstacle_positions(env, info):  # the true obstacles, for figures and videos
            fr = env.unwrapped.obstacle_frame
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
        if cfg.road.n_lanes > 1:
            centres = np.array([cfg.road.lane_center(i) for i in range(cfg.road.n_lanes)])
            rec["lane_offset"] = np.min(np.abs(ey[:, None] - centres[None]), axis=1)
        e_ref = env.unwrapped.e_ref  # the episode's (NGSIM: the replaced vehicle's lane)
        row.update(episode_metrics(rec, cfg.dt, e_ref))
        row.update(status="ok", error="", reason=ep.reason)
        settings = getattr(agent, "settings", None)
        row["nominal_risk"] = 1.0 - settings.p if settings is not None else float("nan")
        counts = {**getattr(agent, "status_counts", {}), **getattr(agent, "solver_counts", {}),
                  **{f"filter_{k}": v for k, v in getattr(agent, "filter_counts", {}).items()}}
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
            save_npz_atomic(inside(folder, trajectory_name(task) + ".npz"),
                            s=np.array(s, np.float32), e_y=np.array(ey, np.float32),
                            states=np.array(ep.states, np.float32),
                            step_time=np.array(rec["step_time"], np.float32),
                            bounds=np.array(cfg.road.bounds(0.5 * cfg.params.width)),
                            e_ref=e_ref, **extra)
        env.close()
    except Exception as exc:  # noqa: BLE001 - an episode's failure is data, not a crash
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                   reason="", steps=0)
        row["traceback"] = traceback.format_exc(limit=5)
    return row


def trajectory_name(task: dict[str, Any]) -> str:
    """File stem of an episode's trajectory (sanitised: names never leave the folder)."""
    return safe_name(task["scenario"], task["agent"], task["seed"])


def _episode_task(task: dict[str, Any], out: str) -> dict[str, Any]:
    """Executor entry (module-level, picklable); first adopts the registrations of the
    process running the suite (``task["registrations"]``, :func:`smpc_gym.registry.added`),
    so agents and algorithms registered there are built here too."""
    from ..registry import adopt

    adopt(task.get("registrations"))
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
    (a failed episode retried on resume). An empty file, and torn or malformed rows (an
    interrupted write, repaired when ``bench`` next opens the folder), are skipped."""
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or "seed" not in reader.fieldnames:
            return []
        rows = list(reader)
    last: dict[tuple, dict] = {}
    for r in rows:
        if None in r or None in r.values():  # too many or too few fields: a torn row
            continue
        try:
            r["seed"] = int(r["seed"])
        except ValueError:
            continue
        last[(r["scenario"], r["agent"], r["seed"])] = r
    return list(last.values())


def manifest_rule(manifest: dict) -> int:
    """The at-fault rule a results folder's manifest records (1 for a folder written before
    the rules were numbered)."""
    return int(manifest.get("at_fault_rule", 1))


def _check_manifest(out: Path, suite: Suite, vers: dict[str, str], code: str,
                    checkpoints: dict[str, dict[str, str]]) -> dict | None:
    path = out / "manifest.json"
    if not path.is_file():
        return None
    try:
        old = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON ({exc}); use another --out") from None
    if old.get("digest") != suite.digest or old.get("versions", {}).get("smpc-gym") != vers[
            "smpc-gym"]:
        raise ValueError(f"{out} holds results of another suite or version (suite "
                         f"{old.get('suite', {}).get('name')!r} digest {old.get('digest')}, "
                         f"smpc-gym {old.get('versions', {}).get('smpc-gym')}); this run is "
                         f"{suite.name!r} digest {suite.digest}, smpc-gym {vers['smpc-gym']}. "
                         "Use another --out.")
    if manifest_rule(old) != AT_FAULT_RULE:
        raise ValueError(f"{out} holds results judged by at-fault rule "
                         f"{manifest_rule(old)}; this run uses rule {AT_FAULT_RULE} "
                         "(docs/contract.md, section At-fault rule). Use another --out, or "
                         "--fresh.")
    for key, was in (old.get("checkpoints") or {}).items():
        now = checkpoints.get(key)
        if now is not None and now["digest"] != was.get("digest"):
            agent, scenario = key.rsplit("@", 1)  # an agent's path may hold an "@"
            raise ValueError(f"{out}: the rows of agent {agent!r} on {scenario!r} were run "
                             f"with other weights behind checkpoint {was.get('checkpoint')!r} "
                             f"(digest {was.get('digest')} there, {now['digest']} now); use "
                             "another --out, or --fresh")
    before = old.get("code_digests", [])
    if before and before[-1] != code:
        warnings.warn(f"{out}: resuming with other code (source digest {code}, the earlier "
                      f"rows were made by {', '.join(before)}); the manifest records both",
                      stacklevel=3)
    return old


def real_time(entry: dict[str, Any]) -> float:
    """Simulated seconds of one episode of a scenario (max_episode_steps x dt)."""
    import gymnasium as gym

    import smpc_gym  # noqa: F401

    env = gym.make(entry["id"], **entry["kwargs"])
    try:
        steps = env.spec.max_episode_steps if env.spec is not None else None
        return float(steps or 1000) * float(env.unwrapped.config.dt)
    finally:
        env.close()


TIMEOUT_FACTOR = 20.0
"""Default per-episode time limit: this many times the scenario's real time, at least
``TIMEOUT_FLOOR``."""
TIMEOUT_FLOOR = 300.0
"""s: a worker's first episode compiles the numba kernels (30-90 s on a loaded 2-core host)."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a run: the workers were ended and the folder is resumable."""


def _failure_row(t: dict[str, Any], error: str) -> dict[str, Any]:
    return {**{k: t[k] for k in KEY}, "status": "failed", "steps": 0, "error": error,
            "reason": ""}


def _registrations() -> registry.Registrations | None:
    """This process's registrations beyond the built-ins, for the workers (None: none);
    ValueError when they do not pickle (a lambda or a local function as entry point)."""
    import pickle

    extra = registry.added()
    if not extra.algorithms and not extra.agents and not extra.solvers:
        return None
    try:
        pickle.dumps(extra)
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        names = [e.name for e in (*extra.algorithms, *extra.agents, *extra.solvers)]
        raise ValueError(f"registrations {names} cannot reach the worker processes: {exc}; "
                         "give entry points as 'module:attr' strings or module-level "
                         "callables") from None
    return extra


def run_suite(suite: Suite, out: str | Path, workers: int = 1, backend: str = "process",
              progress: bool = True, max_episodes: int | None = None,
              episode_timeout: float | None = None, notes: list[str] | None = None,
              video: int = 0, fresh: bool = False,
              then: Any = None) -> list[dict[str, Any]]:
    """Run every task not yet ``ok`` in ``out/episodes.csv``; return all rows of the suite.

    ``max_episodes`` stops after that many new episodes (as a kill would); ``video`` records
    the episodes of the first ``video`` seeds of each (scenario, agent) to ``out/videos``
    (not part of the suite: the results are the same with or without);
    ``episode_timeout`` (s) overrides the default limit of ``TIMEOUT_FACTOR`` x the scenario's
    real time; ``notes`` receives what opening the folder repaired. ``fresh`` deletes the
    files earlier runs wrote into ``out`` (those its ``written.txt`` lists, nothing else)
    once the folder's lock is held; a folder that is not a bench folder is refused.
    ``then(folder)`` runs after the episodes, still holding the lock (the report)."""
    from tqdm import tqdm

    from ..executor import is_worker_failure, make_executor

    if episode_timeout is not None and not episode_timeout > 0:
        raise ValueError(f"episode_timeout must be > 0 seconds, got {episode_timeout!r}")
    check_names("scenario", suite.scenarios)
    check_names("agent", suite.agents)
    extra = _registrations()  # a worker process starts with the built-ins only
    out = Path(out)
    vers = versions()
    code = code_digest()
    checkpoints = checkpoint_digests(suite)
    with ResultsFolder(out, COLUMNS, fresh=fresh) as folder:
        old = _check_manifest(out, suite, vers, code, checkpoints)
        for n in folder.notes:
            warnings.warn(f"{out}: {n}", stacklevel=2)
        if notes is not None:
            notes.extend(folder.notes)
        digests = list((old or {}).get("code_digests", []))
        if not digests or digests[-1] != code:
            digests.append(code)
        folder.write_manifest({
            "suite": asdict(suite), "digest": suite.digest, "versions": vers,
            "code_digests": digests, "at_fault_rule": AT_FAULT_RULE,
            "checkpoints": {**((old or {}).get("checkpoints") or {}), **checkpoints},
            "machine": {"platform": platform.platform(), "python": platform.python_version(),
                        "cpus": os.cpu_count()},
            "backend": backend, "workers": workers,
            "started": (old or {}).get("started", time.strftime("%Y-%m-%dT%H:%M:%S%z")),
            "resumed": time.strftime("%Y-%m-%dT%H:%M:%S%z") if old else None})
        done = {(r["scenario"], r["agent"], r["seed"]) for r in read_rows(folder.path)
                if r["status"] == "ok"}
        first = suite.seeds[0]
        filmed = set(suite.seeds[:max(int(video), 0)])
        pending = [dict(t, first_seed=first, video=t["seed"] in filmed, registrations=extra)
                   for t in suite.tasks() if (t["scenario"], t["agent"], t["seed"]) not in done]
        if max_episodes is not None:
            pending = pending[:max_episodes]
        limits = {s: episode_timeout or max(TIMEOUT_FLOOR, TIMEOUT_FACTOR * real_time(e))
                  for s, e in suite.scenarios.items()} if pending else {}
        bar = tqdm(total=len(pending), desc=f"bench {suite.name}", unit="episode",
                   disable=not progress or not pending)
        ex = make_executor(backend, workers) if pending else None
        running: dict[Future, tuple[dict[str, Any], float]] = {}
        clean = False
        try:
            while pending or running:
                while pending and len(running) < workers:
                    t = pending.pop(0)
                    stem = trajectory_name(t)  # listed before the worker writes them
                    folder.record(f"trajectories/{stem}.npz",
                                  *([f"{VIDEO_DIR}/{stem}.mp4"] if t["video"] else []))
                    running[ex.submit(_episode_task, t, str(out))] = (
                        t, time.monotonic() + limits[t["scenario"]])
                now = time.monotonic()
                finished, _ = wait_futures(list(running), return_when=FIRST_COMPLETED,
                                           timeout=max(0.0, min(d for _, d in running.values())
                                                       - now))
                for fut in finished:
                    t, _ = running.pop(fut)
                    try:
                        row = fut.result()
                    except Exception as exc:  # noqa: BLE001 - the worker, not the episode
                        row = _failure_row(t, "worker died" if is_worker_failure(exc) else
                                           f"worker error: {type(exc).__name__}: {exc}")
                    folder.append(row)
                    bar.update()
                now = time.monotonic()
                for fut, (t, deadline) in list(running.items()):
                    if now >= deadline and not fut.done():
                        ex.kill(fut)
                        running.pop(fut)
                        folder.append(_failure_row(
                            t, f"timeout: no result within {limits[t['scenario']]:g} s "
                               "(--episode-timeout)"))
                        bar.update()
            clean = True
        except KeyboardInterrupt:
            raise Interrupted(f"interrupted: {len(running) + len(pending)} episode(s) not "
                              f"run; the same command resumes {out}") from None
        finally:
            bar.close()
            if ex is not None:
                ex.shutdown(wait=True, cancel_futures=not clean)
        rows = read_rows(folder.path)
        if then is not None:
            then(folder)
    keys = {(t["scenario"], t["agent"], t["seed"]) for t in suite.tasks()}
    return [r for r in rows if (r["scenario"], r["agent"], r["seed"]) in keys]
