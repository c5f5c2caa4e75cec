"""The ``smpc-gym`` command line."""

from __future__ import annotations

import argparse
import sys


def _number(kind: type, low: float, high: float | None = None, low_open: bool = False):
    """argparse ``type=``: a finite ``kind`` in [low, high] (``(low, ...`` with ``low_open``),
    else a usage error naming the value and the range."""
    import math

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            v = None
        ok = v is not None and math.isfinite(v) and (v > low if low_open else v >= low) and (
            high is None or v <= high)
        if not ok:
            rng = f"{'>' if low_open else '>='} {low:g}" + (f" and <= {high:g}" if high else "")
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"must be {what} {rng}, got {text!r}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


POS_INT = _number(int, 1)
POS_FLOAT = _number(float, 0, low_open=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="smpc-gym", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="SMPC, MPC and lane keeping on two scenarios; table + plots")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--seeds", type=POS_INT, default=3, help="episodes per agent and scenario")
    n = sub.add_parser("estimate-noise", help="fit the LPV model-mismatch noise (thesis 3.1.8)")
    n.add_argument("--vehicle", default="all", help="preset name or 'all'")
    n.add_argument("--dt", type=_number(float, 0, 1.0, low_open=True), default=0.05)
    n.add_argument("--samples", type=_number(int, 100), default=20000)
    n.add_argument("--seed", type=int, default=0)
    n.add_argument("--out", default="out/noise", help="folder (the shipped files are never "
                   "overwritten; copy a result into smpc_gym/data by hand)")
    r = sub.add_parser("record-traffic", help="record seeded highway-env scenes for replay")
    r.add_argument("--episodes", type=POS_INT, default=8)
    r.add_argument("--seed", type=int, default=1000, help="first highway-env seed")
    r.add_argument("--duration", type=POS_FLOAT, default=40.0, help="seconds per episode")
    r.add_argument("--dt", type=_number(float, 0, 1.0, low_open=True), default=0.05)
    r.add_argument("--traffic", default="{}", help="JSON of HighwayScene options")
    r.add_argument("--ego-lane", type=_number(int, 0), default=1,
                   help="our lane index (0 = rightmost)")
    r.add_argument("--out", default="traffic.npz")
    t = sub.add_parser("train", help="train a stable-baselines3 baseline (PPO or SAC)")
    t.add_argument("--algo", choices=["ppo", "sac"], required=True)
    t.add_argument("--env", required=True, help="env id, e.g. smpc_gym/Crosswind-v0")
    t.add_argument("--timesteps", type=POS_INT, default=None, help="default: the preset's")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--seeds", default=None, help="several seeds, e.g. 0,1,2 (learning curves)")
    t.add_argument("--n-envs", type=POS_INT, default=None)
    t.add_argument("--eval-freq", type=POS_INT, default=None, help="env steps between evaluations")
    t.add_argument("--workers", type=POS_INT, default=1, help="parallel runs (with --seeds)")
    t.add_argument("--backend", choices=["process", "ray"], default="process")
    t.add_argument("--hyperparams", default=None, help="rl-zoo yaml (default agents/<algo>.yaml)")
    t.add_argument("--out", default=None)
    t.add_argument("--no-progress", action="store_true")
    t.add_argument("--extend", action="store_true",
                   help="continue a finished or stopped run in --out to a larger --timesteps")
    b = sub.add_parser("bench", help="the SMPC-vs-RL benchmark (default suite: a few minutes)")
    b.add_argument("suite", nargs="?", default=None, help="suite YAML (default: built in)")
    b.add_argument("--agents", default=None, help="comma-separated agent names")
    b.add_argument("--envs", default=None, help="comma-separated scenario names")
    b.add_argument("--episodes", type=POS_INT, default=None, help="seeds per (scenario, agent)")
    b.add_argument("--workers", type=POS_INT, default=1)
    b.add_argument("--backend", choices=["process", "ray"], default="process")
    b.add_argument("--out", default="out/bench")
    b.add_argument("--episode-timeout", type=POS_FLOAT, default=None,
                   help="seconds before a running episode is killed and recorded as failed "
                        "(default: 20x the scenario's simulated time, at least 60 s)")
    st = sub.add_parser("study", help="reproduce one of the thesis's studies")
    st.add_argument("name", help="risk, location, crosswind, uncertainty, forms or accuracy")
    st.add_argument("--config", default=None, help="YAML of the study's options "
                    "(default: benchmarks/studies/<name>.yaml if present)")
    st.add_argument("--quick", action="store_true", help="the reduced form the tests run")
    st.add_argument("--out", default="out/studies", help="folder (the committed write-ups in "
                    "docs/studies are only replaced with --out docs/studies)")
    pl = sub.add_parser("plot", help="regenerate figures from a results folder")
    pl.add_argument("folder")
    args = ap.parse_args(argv)
    if args.cmd == "train":
        return _train(args)
    if args.cmd == "bench":
        return _bench(args)
    if args.cmd == "study":
        return _study(args)
    if args.cmd == "plot":
        return _plot(args)
    if args.cmd == "record-traffic":
        return _record_traffic(args)
    if args.cmd == "demo":
        import smpc_gym  # noqa: F401 - registers the envs

        from .demo import main as demo

        demo(args.out, tuple(range(args.seeds)))
        return 0
    if args.cmd == "estimate-noise":
        from pathlib import Path

        import numpy as np

        from .vehicle.noise import DATA_DIR, estimate_mismatch
        from .vehicle.params import VEHICLE_PRESETS

        names = list(VEHICLE_PRESETS) if args.vehicle == "all" else [args.vehicle]
        for name in names:
            if name not in VEHICLE_PRESETS:
                print(f"unknown vehicle {name!r}; allowed: {sorted(VEHICLE_PRESETS)} or 'all'",
                      file=sys.stderr)
                return 2
            m = estimate_mismatch(VEHICLE_PRESETS[name], args.dt, args.samples, args.seed)
            folder = Path(args.out)
            if folder.resolve() == DATA_DIR.resolve():
                print(f"estimate-noise: refusing to overwrite the shipped files in {DATA_DIR}; "
                      "write elsewhere and copy by hand", file=sys.stderr)
                return 2
            folder.mkdir(parents=True, exist_ok=True)
            f = folder / f"mismatch_{name}_dt{args.dt:g}.json"
            f.write_text(m.to_json())
            sd = np.sqrt(np.diag(m.sigma_w))
            print(f"{name}: std of w per step [vx vy r e_psi e_y s] = "
                  f"{np.array2string(sd, precision=4)} -> {f}")
        return 0
    return 2


def _train(args: argparse.Namespace) -> int:
    import smpc_gym  # noqa: F401

    try:
        from .agents.training import TrainingRun, train_many
    except ImportError as exc:
        print(exc, file=sys.stderr)
        return 2
    common = dict(timesteps=args.timesteps, n_envs=args.n_envs, eval_freq=args.eval_freq,
                  hyperparams=args.hyperparams)
    try:
        if args.seeds:
            seeds = [int(s) for s in args.seeds.split(",")]
            name = args.env.split("/")[-1].split("-")[0]
            train_many(args.algo, args.env, seeds, args.out or f"runs/curves_{args.algo}_{name}",
                       workers=args.workers, backend=args.backend, **common)
            return 0
        run = TrainingRun(args.algo, args.env, seed=args.seed, out=args.out,
                          progress=not args.no_progress, extend=args.extend, **common)
        res = run.run()
    except (ValueError, FileNotFoundError, ImportError, ConnectionError) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 2
    print(f"{args.algo} on {args.env}: eval return {res['return']:.1f} +- "
          f"{res['return_std']:.1f}, cost {res['cost']:.1f}, collision rate "
          f"{res['collision_rate']:.2f}, {res['steps_per_s']:.0f} env steps/s -> {run.out}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    import time

    from .benchmark import load_suite, run_suite, write_report

    def split(v: str | None) -> list[str] | None:
        return [x.strip() for x in v.split(",") if x.strip()] if v else None

    try:
        suite = load_suite(args.suite, split(args.agents), split(args.envs), args.episodes)
    except (ValueError, FileNotFoundError) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    n = len(suite.tasks())
    print(f"suite {suite.name!r}: {len(suite.scenarios)} scenarios x {len(suite.agents)} agents "
          f"x {len(suite.seeds)} seeds = {n} episodes -> {args.out}", file=sys.stderr)
    from .benchmark.runner import Interrupted
    from .benchmark.store import FolderLocked, ResultsWriteError

    t0 = time.perf_counter()
    try:
        rows = run_suite(suite, args.out, args.workers, args.backend,
                         episode_timeout=args.episode_timeout)
    except Interrupted as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 130
    except (ValueError, FolderLocked, ResultsWriteError, ConnectionError, ImportError) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    written = write_report(args.out)
    failed = sum(r["status"] != "ok" for r in rows)
    print(f"{len(rows)} episodes ({failed} failed) in {wall:.1f} s with {args.workers} "
          f"worker(s), backend {args.backend}; report: {written[0]}")
    return 0


def _study(args: argparse.Namespace) -> int:
    from pathlib import Path

    import yaml

    import smpc_gym  # noqa: F401

    from .studies import run_study

    # an explicit --config always applies (on top of --quick); the shipped full-size config
    # only without --quick
    path = Path(args.config) if args.config else Path("benchmarks/studies") / f"{args.name}.yaml"
    if args.config and not path.is_file():
        print(f"study: config {path} not found", file=sys.stderr)
        return 2
    config = {}
    if path.is_file() and (args.config or not args.quick):
        config = yaml.safe_load(path.read_text()) or {}
    try:
        res = run_study(args.name, args.out, quick=args.quick, config=config)
    except (ValueError, TypeError) as exc:  # TypeError: a config value of the wrong type
        print(f"study: {exc}", file=sys.stderr)
        return 2
    for k, v in res.claims.items():
        print(f"[{'yes' if v else 'NO '}] {k}")
    print(f"-> {Path(args.out) / (args.name + '.md')}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    folder = Path(args.folder)
    if not folder.is_dir():
        print(f"plot: {folder} is not a folder", file=sys.stderr)
        return 2
    written = []
    if list(folder.glob("*/curve.csv")):
        from .agents.training import plot_learning_curves

        written += plot_learning_curves(folder)
    if (folder / "episodes.csv").is_file():
        from .benchmark.report import write_report

        try:
            written += write_report(folder)
        except ValueError as exc:  # e.g. no complete episode row yet
            print(f"plot: {exc}", file=sys.stderr)
            return 2
    if not written:
        print(f"plot: nothing to plot in {folder} (no */curve.csv, no episodes.csv)",
              file=sys.stderr)
        return 2
    for w in written:
        print(w)
    return 0


def _record_traffic(args: argparse.Namespace) -> int:
    import json
    import time

    from .obstacles.highway import HighwayScene, record_traffic

    try:
        scene = HighwayScene.from_options(json.loads(args.traffic))
    except (ValueError, TypeError) as exc:
        print(f"record-traffic: bad --traffic: {exc}", file=sys.stderr)
        return 2
    if not 0 <= args.ego_lane < scene.lanes_count or args.episodes < 1:
        print(f"record-traffic: --ego-lane must be in [0, {scene.lanes_count - 1}] and "
              "--episodes >= 1", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    rec = record_traffic(scene, range(args.seed, args.seed + args.episodes), args.duration,
                         args.dt, ego_lane=args.ego_lane, progress=True)
    path = rec.save(args.out)
    print(f"{rec.n_episodes} episodes x {args.duration:g} s ({rec.pos.shape[2]} vehicles) -> "
          f"{path} ({path.stat().st_size / 1e6:.2f} MB, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
