"""The ``smpc-gym`` command line."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="smpc-gym", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="SMPC, MPC and lane keeping on two scenarios; table + plots")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--seeds", type=int, default=3, help="episodes per agent and scenario")
    n = sub.add_parser("estimate-noise", help="fit the LPV model-mismatch noise (thesis 3.1.8)")
    n.add_argument("--vehicle", default="all", help="preset name or 'all'")
    n.add_argument("--dt", type=float, default=0.05)
    n.add_argument("--samples", type=int, default=20000)
    n.add_argument("--seed", type=int, default=0)
    n.add_argument("--out", default=None, help="folder (default: the package data folder)")
    r = sub.add_parser("record-traffic", help="record seeded highway-env scenes for replay")
    r.add_argument("--episodes", type=int, default=8)
    r.add_argument("--seed", type=int, default=1000, help="first highway-env seed")
    r.add_argument("--duration", type=float, default=40.0, help="seconds per episode")
    r.add_argument("--dt", type=float, default=0.05)
    r.add_argument("--traffic", default="{}", help="JSON of HighwayScene options")
    r.add_argument("--ego-lane", type=int, default=1, help="our lane index (0 = rightmost)")
    r.add_argument("--out", default="traffic.npz")
    args = ap.parse_args(argv)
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
            folder = Path(args.out) if args.out else DATA_DIR
            folder.mkdir(parents=True, exist_ok=True)
            f = folder / f"mismatch_{name}_dt{args.dt:g}.json"
            f.write_text(m.to_json())
            sd = np.sqrt(np.diag(m.sigma_w))
            print(f"{name}: std of w per step [vx vy r e_psi e_y s] = "
                  f"{np.array2string(sd, precision=4)} -> {f}")
        return 0
    return 2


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
