"""``smpc-gym demo``, ``estimate-noise``, ``record-traffic`` and ``import-commonroad``: the
demo run and the data the envs read (the model-mismatch noise, recorded and imported
traffic)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def estimate_noise(args: argparse.Namespace) -> int:
    import numpy as np

    from ..benchmark.store import FolderLock, FolderLocked, NotOurFolder, atomic_write
    from ..vehicle.noise import estimate_mismatch, noise_file
    from ..vehicle.params import VEHICLE_PRESETS

    names = list(VEHICLE_PRESETS) if args.vehicle == "all" else [args.vehicle]
    unknown = [n for n in names if n not in VEHICLE_PRESETS]
    if unknown:
        print(f"estimate-noise: unknown vehicle {unknown[0]!r}; allowed: "
              f"{sorted(VEHICLE_PRESETS)} or 'all'", file=sys.stderr)
        return 2
    folder = Path(args.out)
    package = Path(__file__).resolve().parent.parent  # smpc_gym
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
    from ..benchmark.store import FileLock, FolderLocked, NotOurFolder
    from ..obstacles.recording import check_out_path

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


def record_traffic(args: argparse.Namespace) -> int:
    return _locked_out("record-traffic", args.out, lambda: _record_traffic_locked(args))


def _record_traffic_locked(args: argparse.Namespace) -> int:
    import time

    from ..obstacles.highway import HighwayScene, record_traffic

    try:
        options = json.loads(args.traffic)
    except ValueError as exc:
        print(f"record-traffic: --traffic is not JSON ({exc})", file=sys.stderr)
        return 2
    if args.scene != "highway":
        from ..envs.ramps import record_ramp_traffic
        from ..obstacles.highway_ramps import RampScene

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


def import_commonroad(args: argparse.Namespace) -> int:
    return _locked_out("import-commonroad", args.out, lambda: _import_commonroad_locked(args))


def _import_commonroad_locked(args: argparse.Namespace) -> int:
    from ..obstacles.commonroad import CommonRoadError, import_commonroad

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


def demo(args: argparse.Namespace) -> int:
    import smpc_gym  # noqa: F401 - registers the envs

    from ..benchmark.store import FolderLock, FolderLocked, NotOurFolder
    from ..demo import main as run_demo

    try:
        with FolderLock(args.out, "demo"):
            run_demo(args.out, tuple(range(args.seeds)))
    except (FolderLocked, NotOurFolder, OSError) as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    return 0
