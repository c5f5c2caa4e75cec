"""``smpc-gym bench``, ``study``, ``plot`` and ``render``: benchmark suites, studies, their
figures and videos."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _split(v: str | None) -> list[str] | None:
    """Comma-separated names; None stays None, an empty string gives [] (refused later)."""
    return None if v is None else [x.strip() for x in v.split(",") if x.strip()]


def _reused(out, suite) -> int:
    """Finished episodes of ``suite`` already in ``out`` (0 if it holds another suite, or a
    manifest that does not parse: the run itself names that)."""
    from pathlib import Path

    from ..benchmark.runner import read_rows

    manifest = Path(out) / "manifest.json"
    try:
        old = json.loads(manifest.read_text()) if manifest.is_file() else {}
    except (OSError, ValueError):
        return 0
    if not isinstance(old, dict) or old.get("digest") != suite.digest:
        return 0
    keys = {(t["scenario"], t["agent"], t["seed"]) for t in suite.tasks()}
    try:
        rows = read_rows(Path(out) / "episodes.csv")
    except (OSError, ValueError, UnicodeDecodeError):
        return 0
    return sum(r["status"] == "ok" and (r["scenario"], r["agent"], r["seed"]) in keys
               for r in rows)


def bench(args: argparse.Namespace) -> int:
    import time

    from ..benchmark import load_suite, run_suite
    from ..benchmark.store import check_names

    try:
        suite = load_suite(args.suite, _split(args.agents), _split(args.envs), args.episodes)
        check_names("scenario", suite.scenarios)
        check_names("agent", suite.agents)
    except (ValueError, FileNotFoundError) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    n = len(suite.tasks())
    print(f"suite {suite.name!r}: {len(suite.scenarios)} scenarios x {len(suite.agents)} agents "
          f"x {len(suite.seeds)} seeds = {n} episodes -> {args.out}", file=sys.stderr)
    if args.video:
        from ..benchmark.video import require_moviepy

        try:
            require_moviepy()
        except (ValueError, ImportError) as exc:
            print(f"bench: {exc}", file=sys.stderr)
            return 2
    reused = 0 if args.fresh else _reused(args.out, suite)
    if reused == n:
        print(f"{n} of {n} episodes already in {args.out}; nothing to run; --fresh to start "
              "over", file=sys.stderr)
    elif reused:
        print(f"{reused} of {n} episodes already in {args.out} (kept); running the other "
              f"{n - reused}; --fresh to start over", file=sys.stderr)
    from ..benchmark.report import write_report
    from ..benchmark.runner import Interrupted
    from ..benchmark.store import FolderLocked, ResultsWriteError

    t0 = time.perf_counter()
    written: list = []
    wall = []

    def report(folder) -> None:  # still holding the folder's lock
        wall.append(time.perf_counter() - t0)
        written.extend(write_report(args.out))
        folder.record(*(Path(w).resolve() for w in written))

    try:
        rows = run_suite(suite, args.out, args.workers, args.backend,
                         episode_timeout=args.episode_timeout, video=args.video,
                         fresh=args.fresh, then=report)
    except Interrupted as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 130
    except (ValueError, FolderLocked, ResultsWriteError, ConnectionError, ImportError,
            OSError) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    failed = sum(r["status"] != "ok" for r in rows)
    ran = f"{n - reused} run in {wall[0]:.1f} s with {args.workers} worker(s), backend " \
        f"{args.backend}" if n > reused else "none run"
    print(f"{len(rows)} episodes ({failed} failed; {reused} reused, {ran}); report: "
          f"{written[0]}")
    return 0


def study(args: argparse.Namespace) -> int:
    from pathlib import Path

    import yaml

    import smpc_gym  # noqa: F401

    from ..benchmark.store import FileLock, FolderLocked, NotOurFolder
    from ..studies import STUDY_CONFIG_DIR, run_study

    # an explicit --config always applies (on top of --quick); the shipped full-size config
    # (package data: the same study from a checkout or a wheel) only without --quick
    path = Path(args.config) if args.config else STUDY_CONFIG_DIR / f"{args.name}.yaml"
    if args.config and not path.is_file():
        print(f"study: config {path} not found", file=sys.stderr)
        return 2
    config = {}
    if path.is_file() and (args.config or not args.quick):
        try:
            config = yaml.safe_load(path.read_text()) or {}
        except (UnicodeDecodeError, yaml.YAMLError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"study: config {path} is not YAML ({first})", file=sys.stderr)
            return 2
        if not isinstance(config, dict):
            print(f"study: config {path} holds a {type(config).__name__}, not a mapping of "
                  "the study's options", file=sys.stderr)
            return 2
    try:
        with FileLock(Path(args.out) / args.name, "study"):  # one run per study and folder
            res = run_study(args.name, args.out, quick=args.quick, config=config)
    except (ValueError, TypeError, FolderLocked, NotOurFolder) as exc:
        # TypeError: a config value of the wrong type
        print(f"study: {exc}", file=sys.stderr)
        return 2
    for k, v in res.claims.items():
        print(f"[{'yes' if v else 'NO '}] {k}")
    print(f"-> {Path(args.out) / (args.name + '.md')}")
    return 0


def plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    folder = Path(args.folder)
    if not folder.is_dir():
        print(f"plot: {folder} is not a folder", file=sys.stderr)
        return 2
    from ..benchmark.store import WRITTEN, record_written

    written = []
    try:
        if list(folder.glob("*/curve.csv")):
            from ..agents.curves import plot_learning_curves

            written += plot_learning_curves(folder)
        if (folder / "episodes.csv").is_file():
            from ..benchmark.report import write_report

            written += write_report(folder)
    except UnicodeDecodeError as exc:
        print(f"plot: {folder} holds a results file that is not text ({exc})", file=sys.stderr)
        return 2
    except (ValueError, KeyError, OSError) as exc:  # e.g. no complete episode row yet
        print(f"plot: {exc}", file=sys.stderr)
        return 2
    if written and (folder / WRITTEN).is_file():  # a bench folder: its list of our files
        record_written(folder, *(Path(w).resolve() for w in written))
    if not written:
        print(f"plot: nothing to plot in {folder} (no */curve.csv, no episodes.csv)",
              file=sys.stderr)
        return 2
    for w in written:
        print(w)
    return 0


def render(args: argparse.Namespace) -> int:
    from ..benchmark.video import render_stored

    try:
        path = render_stored(args.folder, args.scenario, args.agent, args.seed, args.out,
                             args.fps)
    except (ValueError, ImportError) as exc:
        print(f"render: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0
