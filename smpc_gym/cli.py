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
    args = ap.parse_args(argv)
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


if __name__ == "__main__":
    sys.exit(main())
