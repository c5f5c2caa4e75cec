"""The ``smpc-gym`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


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


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in every option's help; descriptions keep their line breaks."""


def build_parser() -> argparse.ArgumentParser:
    """The ``smpc-gym`` parser (every option has a help line; --help shows the defaults)."""
    from . import __version__, registry

    ap = argparse.ArgumentParser(prog="smpc-gym", description=__doc__, formatter_class=_Formatter)
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    def cmd(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, formatter_class=_Formatter)

    d = cmd("demo", "SMPC (p = 0.9), MPC and lane keeping on StaticObstacle and Crosswind: a "
            "table and one figure per scenario")
    d.add_argument("--out", default="out/demo", help="folder for demo_table.md and the figures")
    d.add_argument("--seeds", type=POS_INT, default=3, help="episodes per agent and scenario")
    n = cmd("estimate-noise", "fit the LPV model-mismatch noise (thesis 3.1.8)")
    n.add_argument("--vehicle", default="all", help="vehicle preset name or 'all'")
    n.add_argument("--dt", type=_number(float, 0, 1.0, low_open=True), default=0.05,
                   help="control step (s)")
    n.add_argument("--samples", type=_number(int, 100), default=20000,
                   help="state samples to fit on")
    n.add_argument("--seed", type=int, default=0, help="seed of the samples")
    n.add_argument("--discretisation", choices=["exact", "euler"], default="exact",
                   help="of the LPV model: zero-order hold, or the thesis's Euler (eq. 3.7)")
    n.add_argument("--out", default="out/noise", help="folder (the shipped files are never "
                   "overwritten; copy a result into smpc_gym/data by hand)")
    r = cmd("record-traffic", "record seeded highway-env scenes for replay")
    r.add_argument("--episodes", type=POS_INT, default=8, help="scenes to record")
    r.add_argument("--seed", type=int, default=1000, help="first highway-env seed")
    r.add_argument("--duration", type=POS_FLOAT, default=40.0, help="seconds per episode")
    r.add_argument("--dt", type=_number(float, 0, 1.0, low_open=True), default=0.05,
                   help="recording step (s)")
    r.add_argument("--scene", choices=["highway", "merge", "lane_drop"], default="highway",
                   help="highway: the straight network (HighwayScene options); merge / "
                   "lane_drop: the ramp scenes (RampScene options; the ego in lane 1)")
    r.add_argument("--traffic", default="{}", help="JSON of HighwayScene (RampScene) options")
    r.add_argument("--ego-lane", type=_number(int, 0), default=1,
                   help="our lane index (0 = rightmost)")
    r.add_argument("--out", default="traffic.npz", help="recording file")
    c = cmd("import-commonroad", "convert a CommonRoad scenario (XML) into a traffic recording "
            "in the road-aligned frame of a lanelet path (the ego replaces a recorded vehicle)")
    c.add_argument("file", help="CommonRoad scenario (.xml or .xml.gz)")
    c.add_argument("--lanelet", type=int, default=None, help="first lanelet of the reference "
                   "path (followed by its successors); default: the lanelet without "
                   "predecessor whose path holds the most recorded vehicle states")
    c.add_argument("--dt", type=_number(float, 0.005, 0.5), default=0.05,
                   help="env step to resample to (s)")
    c.add_argument("--start-every", type=POS_FLOAT, default=1.5,
                   help="spacing of the start times tried per recorded vehicle (s)")
    c.add_argument("--min-duration", type=POS_FLOAT, default=3.0,
                   help="least recording an episode must have left (s)")
    c.add_argument("--min-speed", type=_number(float, 1.0), default=3.0,
                   help="least speed of the replaced vehicle at an episode's start (m/s)")
    c.add_argument("--min-path-time", type=POS_FLOAT, default=None,
                   help="keep the episodes whose ego, at its reference speed, stays on the "
                   "lanelet path (the recorded stretch) at least this long (s)")
    c.add_argument("--conflict-headway", type=POS_FLOAT, default=None,
                   help="keep the episodes in which driving on in the start lane at the "
                   "reference speed comes within this time headway (s) of a recorded vehicle "
                   "ahead")
    c.add_argument("--origin", default="commonroad-io",
                   help="repository the file comes from, naming the licence recorded in the "
                   "provenance (commonroad-io, commonroad-route-planner)")
    c.add_argument("--out", required=True, help="recording file (.npz)")
    t = cmd("train", "train a stable-baselines3 baseline (PPO, SAC or PPO-Lagrangian)")
    t.add_argument("--algo", choices=registry.algorithm_names(), required=True,
                   help="algorithm (ppo_lag: PPO-Lagrangian on info['cost'])")
    t.add_argument("--cost-budget", type=_number(float, 0), default=None,
                   help="ppo_lag: episode cost budget; None: the preset's (agents/ppo_lag.yaml)")
    t.add_argument("--env", required=True, help="scenario: short name or full id, any case "
                   "(Crosswind, crosswind, smpc_gym/Crosswind-v1)")
    t.add_argument("--timesteps", type=POS_INT, default=None,
                   help="env steps to train; None: the preset's n_timesteps")
    t.add_argument("--seed", type=int, default=0, help="training seed (one run)")
    t.add_argument("--seeds", default=None,
                   help="several seeds, e.g. 0,1,2: one run each, then learning curves")
    t.add_argument("--n-envs", type=POS_INT, default=None,
                   help="parallel envs per run; None: the preset's")
    t.add_argument("--eval-freq", type=POS_INT, default=None,
                   help="env steps between evaluations; None: a tenth of --timesteps")
    t.add_argument("--workers", type=POS_INT, default=1, help="runs in parallel (with --seeds)")
    t.add_argument("--backend", choices=["process", "ray"], default="process",
                   help="executor for --seeds")
    t.add_argument("--hyperparams", default=None,
                   help="rl-zoo yaml; None: agents/<algo>.yaml")
    t.add_argument("--out", default=None, help="output folder; None: runs/<algo>_<env>_s<seed> "
                   "(runs/curves_<algo>_<env> with --seeds)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--extend", action="store_true",
                   help="continue a finished or stopped run in --out to a larger --timesteps")
    tu = cmd("tune", "a small Optuna search of PPO / SAC hyperparameters (validation seeds)")
    tu.add_argument("--algo", choices=registry.tunable_algorithms(), required=True,
                    help="algorithm")
    tu.add_argument("--env", required=True, help="scenario: short name or full id, any case")
    tu.add_argument("--trials", type=POS_INT, default=8,
                    help="trials in the study (counted over every process sharing --out)")
    tu.add_argument("--timesteps", type=POS_INT, default=100_000,
                    help="env steps per trial (rounded up to a multiple of every trial's "
                    "update size, so all trials train the same budget)")
    tu.add_argument("--out", default=None, help="study folder; None: runs/tune_<algo>_<env>")
    b = cmd("bench", "the SMPC-vs-RL benchmark (default suite: a few minutes)")
    b.add_argument("suite", nargs="?", default=None,
                   help="suite YAML; None: the built-in default suite")
    b.add_argument("--agents", default=None, help="comma-separated agent names (any case), "
                   "replacing the suite's: presets of agents/smpc.yaml, "
                   f"{', '.join((*registry.agent_names(), *registry.algorithm_names()))}, "
                   "ppo:<path>, package.module:factory")
    b.add_argument("--envs", default=None, help="comma-separated scenarios (short name or full "
                   "id, any case), replacing the suite's")
    b.add_argument("--episodes", type=POS_INT, default=None,
                   help="seeds per (scenario, agent), from the suite's first seed")
    b.add_argument("--workers", type=POS_INT, default=1, help="episodes in parallel")
    b.add_argument("--backend", choices=["process", "ray"], default="process",
                   help="executor: a local process pool or a Ray cluster")
    b.add_argument("--out", default="out/bench", help="results folder (resumed if it exists)")
    b.add_argument("--fresh", action="store_true",
                   help="delete the results in --out first instead of resuming")
    b.add_argument("--episode-timeout", type=POS_FLOAT, default=None,
                   help="seconds before a running episode is killed and recorded as failed; "
                   "None: 20x the scenario's simulated time, at least 300 s (a worker's first "
                   "episode compiles the kernels)")
    b.add_argument("--video", type=_number(int, 0), default=0, metavar="N",
                   help="record the first N episodes of each (scenario, agent) as MP4 in "
                   "--out/videos (needs the video extra)")
    st = cmd("study", "reproduce one of the thesis's studies")
    st.add_argument("name", help="risk, location, crosswind, uncertainty, forms, accuracy, "
                    "calibration or horizon")
    st.add_argument("--config", default=None, help="YAML of the study's options; None: the "
                    "shipped full-size config (smpc_gym/presets/studies/<name>.yaml, linked "
                    "as benchmarks/studies/) if present")
    st.add_argument("--quick", action="store_true", help="the reduced form the tests run")
    st.add_argument("--out", default="out/studies", help="folder for the figure, CSV and text "
                    "(the committed write-ups in docs/studies are only replaced with --out "
                    "docs/studies)")
    pl = cmd("plot", "regenerate report and figures from a results folder")
    pl.add_argument("folder", help="a bench results folder or a train --seeds folder")
    rd = cmd("render", "render a stored bench episode to MP4 or GIF (no agent is re-run)")
    rd.add_argument("folder", help="a bench results folder")
    rd.add_argument("--scenario", required=True, help="scenario name in that folder (any case)")
    rd.add_argument("--agent", required=True, help="agent name in that folder (any case)")
    rd.add_argument("--seed", type=int, default=None, help="episode seed; None: the first")
    rd.add_argument("--out", default=None, help="output .mp4 or .gif; None: "
                    "FOLDER/videos/<scenario>__<agent>__<seed>.mp4")
    rd.add_argument("--fps", type=_number(float, 0, 240, low_open=True), default=None,
                    help="frames per second, in (0, 240]; None: 1 / dt")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the ``smpc-gym`` command line; returns the exit code."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.cmd == "train":
        return _train(args)
    if args.cmd == "tune":
        return _tune(args)
    if args.cmd == "bench":
        return _bench(args)
    if args.cmd == "study":
        return _study(args)
    if args.cmd == "plot":
        return _plot(args)
    if args.cmd == "render":
        return _render(args)
    if args.cmd == "record-traffic":
        return _record_traffic(args)
    if args.cmd == "import-commonroad":
        return _import_commonroad(args)
    if args.cmd == "demo":
        import smpc_gym  # noqa: F401 - registers the envs

        from .benchmark.store import FolderLock, FolderLocked, NotOurFolder
        from .demo import main as demo

        try:
            with FolderLock(args.out, "demo"):
                demo(args.out, tuple(range(args.seeds)))
        except (FolderLocked, NotOurFolder, OSError) as exc:
            print(f"demo: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.cmd == "estimate-noise":
        return _estimate_noise(args)
    return 2


def _estimate_noise(args: argparse.Namespace) -> int:
    import numpy as np

    from .benchmark.store import FolderLock, FolderLocked, NotOurFolder, atomic_write
    from .vehicle.noise import estimate_mismatch, noise_file
    from .vehicle.params import VEHICLE_PRESETS

    names = list(VEHICLE_PRESETS) if args.vehicle == "all" else [args.vehicle]
    unknown = [n for n in names if n not in VEHICLE_PRESETS]
    if unknown:
        print(f"estimate-noise: unknown vehicle {unknown[0]!r}; allowed: "
              f"{sorted(VEHICLE_PRESETS)} or 'all'", file=sys.stderr)
        return 2
    folder = Path(args.out)
    package = Path(__file__).resolve().parent
    inside = folder.resolve() == package or package in folder.resolve().parents
    if inside:
        print(f"estimate-noise: --out {folder} is inside the installed package ({package}); "
              "refusing to write there: write elsewhere and copy a result into "
              "smpc_gym/data by hand", file=sys.stderr)
        return 2
    try:
        with FolderLock(folder, "estimate-noise"):
            for name in names:
                exact = args.discretisation == "exact"
                m = estimate_mismatch(VEHICLE_PRESETS[name], args.dt, args.samples, args.seed,
                                      exact=exact)
                f = folder / noise_file(name, args.dt, exact).name
                atomic_write(f, m.to_json())
                sd = np.sqrt(np.diag(m.sigma_w))
                print(f"{name}: std of w per step [vx vy r e_psi e_y s] = "
                      f"{np.array2string(sd, precision=4)} -> {f}")
    except (FolderLocked, NotOurFolder, OSError) as exc:
        print(f"estimate-noise: {exc}", file=sys.stderr)
        return 2
    return 0


def _rl_scenario(cmd: str, env: str) -> tuple[str, str, dict] | None:
    """(short name, env id, kwargs) of ``--env``, or None after printing why not (a bad name,
    or the rl extra missing)."""
    import smpc_gym  # noqa: F401

    from .benchmark.suite import scenario_entry

    try:
        name, entry = scenario_entry(env)
        from .agents.rl import require_sb3

        require_sb3()
    except ValueError as exc:
        print(f"{cmd}: --env: {exc}", file=sys.stderr)
        return None
    except ImportError as exc:
        print(exc, file=sys.stderr)
        return None
    return name, entry["id"], entry["kwargs"]


def _train(args: argparse.Namespace) -> int:
    found = _rl_scenario("train", args.env)
    if found is None:
        return 2
    from .agents.training import TrainingRun, train_many
    from .agents.validation import check_hyperparams_file, parse_seeds
    from .benchmark.store import FolderLocked

    name, env_id, env_kwargs = found
    common = dict(timesteps=args.timesteps, n_envs=args.n_envs, eval_freq=args.eval_freq,
                  hyperparams=args.hyperparams, env_kwargs=env_kwargs, scenario=name)
    if args.cost_budget is not None:
        common["cost_budget"] = args.cost_budget
    try:
        if args.hyperparams:
            check_hyperparams_file(args.hyperparams, env_id)
        if args.seeds:
            seeds = parse_seeds(args.seeds)
            train_many(args.algo, env_id, seeds, args.out or f"runs/curves_{args.algo}_{name}",
                       workers=args.workers, backend=args.backend,
                       progress=not args.no_progress, extend=args.extend, **common)
            return 0
        run = TrainingRun(args.algo, env_id, seed=args.seed,
                          out=args.out or f"runs/{args.algo}_{name}_s{args.seed}",
                          progress=not args.no_progress, extend=args.extend, **common)
        res = run.run()
    except (ValueError, FileNotFoundError, ImportError, ConnectionError, FolderLocked) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 2
    print(f"{args.algo} on {name} ({env_id}): eval return {res['return']:.1f} +- "
          f"{res['return_std']:.1f}, cost {res['cost']:.1f}, collision rate "
          f"{res['collision_rate']:.2f}, {res['steps_per_s']:.0f} env steps/s -> {run.out}")
    return 0


def _tune(args: argparse.Namespace) -> int:
    found = _rl_scenario("tune", args.env)
    if found is None:
        return 2
    try:
        import optuna  # noqa: F401

        from .agents.tuning import tune
    except ImportError as exc:
        print(f"tune needs optuna: pip install 'smpc-gym[rl]' ({exc})", file=sys.stderr)
        return 2
    from .benchmark.store import FolderLocked

    name, env_id, env_kwargs = found
    try:
        res = tune(args.algo, env_id, args.trials, args.timesteps,
                   args.out or f"runs/tune_{args.algo}_{name}", env_kwargs=env_kwargs,
                   log=lambda m: print(m, file=sys.stderr))
    except (ValueError, FileNotFoundError, FolderLocked) as exc:
        print(f"tune: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in res.items() if k != "entry"}, indent=1))
    return 0


def _split(v: str | None) -> list[str] | None:
    """Comma-separated names; None stays None, an empty string gives [] (refused later)."""
    return None if v is None else [x.strip() for x in v.split(",") if x.strip()]


def _reused(out, suite) -> int:
    """Finished episodes of ``suite`` already in ``out`` (0 if it holds another suite, or a
    manifest that does not parse: the run itself names that)."""
    import json
    from pathlib import Path

    from .benchmark.runner import read_rows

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


def _bench(args: argparse.Namespace) -> int:
    import time

    from .benchmark import load_suite, run_suite
    from .benchmark.store import check_names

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
        from .benchmark.video import require_moviepy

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
    from .benchmark.report import write_report
    from .benchmark.runner import Interrupted
    from .benchmark.store import FolderLocked, ResultsWriteError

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


def _study(args: argparse.Namespace) -> int:
    from pathlib import Path

    import yaml

    import smpc_gym  # noqa: F401

    from .benchmark.store import FileLock, FolderLocked, NotOurFolder
    from .studies import STUDY_CONFIG_DIR, run_study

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


def _plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    folder = Path(args.folder)
    if not folder.is_dir():
        print(f"plot: {folder} is not a folder", file=sys.stderr)
        return 2
    from .benchmark.store import WRITTEN, record_written

    written = []
    try:
        if list(folder.glob("*/curve.csv")):
            from .agents.curves import plot_learning_curves

            written += plot_learning_curves(folder)
        if (folder / "episodes.csv").is_file():
            from .benchmark.report import write_report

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


def _render(args: argparse.Namespace) -> int:
    from .benchmark.video import render_stored

    try:
        path = render_stored(args.folder, args.scenario, args.agent, args.seed, args.out,
                             args.fps)
    except (ValueError, ImportError) as exc:
        print(f"render: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


def _save_recording(cmd: str, rec, out: str):
    """Save ``rec`` to exactly ``out`` (the caller holds its lock); None after printing why
    not."""
    try:
        return rec.save(out)
    except (ValueError, OSError) as exc:
        print(f"{cmd}: {exc}", file=sys.stderr)
        return None


def _locked_out(cmd: str, out: str, run) -> int:
    """``run()`` holding the lock of the recording file ``out``, after refusing an unusable
    --out (a folder, a name without .npz) or one in use, before any work."""
    from .benchmark.store import FileLock, FolderLocked, NotOurFolder
    from .obstacles.recording import check_out_path

    try:
        check_out_path(out)
        lock = FileLock(out, cmd)
        lock.acquire()
    except (ValueError, FolderLocked, NotOurFolder, OSError) as exc:
        print(f"{cmd}: --out: {exc}", file=sys.stderr)
        return 2
    try:
        return run()
    finally:
        lock.release()


def _record_traffic(args: argparse.Namespace) -> int:
    return _locked_out("record-traffic", args.out, lambda: _record_traffic_locked(args))


def _record_traffic_locked(args: argparse.Namespace) -> int:
    import json
    import time

    from .obstacles.highway import HighwayScene, record_traffic

    try:
        options = json.loads(args.traffic)
    except ValueError as exc:
        print(f"record-traffic: --traffic is not JSON ({exc})", file=sys.stderr)
        return 2
    if args.scene != "highway":
        from .envs.ramps import record_ramp_traffic
        from .obstacles.highway_ramps import RampScene

        try:
            ramp = RampScene.from_options(options, args.scene)
        except (ValueError, TypeError) as exc:
            print(f"record-traffic: bad --traffic: {exc}", file=sys.stderr)
            return 2
        t0 = time.perf_counter()
        rec = record_ramp_traffic(ramp, range(args.seed, args.seed + args.episodes),
                                  args.duration, args.dt, progress=True)
        path = _save_recording("record-traffic", rec, args.out)
        if path is None:
            return 2
        print(f"{rec.n_episodes} {args.scene} episodes x {args.duration:g} s "
              f"({rec.pos.shape[2]} vehicles) -> {path} ({path.stat().st_size / 1e6:.2f} MB, "
              f"{time.perf_counter() - t0:.1f} s)")
        return 0
    try:
        scene = HighwayScene.from_options(options)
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
    path = _save_recording("record-traffic", rec, args.out)
    if path is None:
        return 2
    print(f"{rec.n_episodes} episodes x {args.duration:g} s ({rec.pos.shape[2]} vehicles) -> "
          f"{path} ({path.stat().st_size / 1e6:.2f} MB, {time.perf_counter() - t0:.1f} s)")
    return 0


def _import_commonroad(args: argparse.Namespace) -> int:
    return _locked_out("import-commonroad", args.out, lambda: _import_commonroad_locked(args))


def _import_commonroad_locked(args: argparse.Namespace) -> int:
    from .obstacles.commonroad import CommonRoadError, import_commonroad

    try:
        rec = import_commonroad(args.file, args.lanelet, args.dt, args.start_every,
                                args.min_duration, args.min_speed, origin=args.origin,
                                min_path_time=args.min_path_time,
                                conflict_headway=args.conflict_headway)
    except (CommonRoadError, ValueError) as exc:
        print(f"import-commonroad: {exc}", file=sys.stderr)
        return 2
    path = _save_recording("import-commonroad", rec, args.out)
    if path is None:
        return 2
    pv = rec.meta["provenance"]
    dur = rec.n_steps * rec.meta["dt"]
    print(f"{pv['benchmark_id']}: lanelets {pv['lanelets']} ({pv['path_length']:.0f} m, "
          f"{rec.meta['n_lanes']} lanes of {rec.meta['lane_width']:.2f} m), "
          f"{rec.pos.shape[2]} vehicles, {rec.n_episodes} episodes of {dur.min():.1f}-"
          f"{dur.max():.1f} s -> {path} ({path.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
