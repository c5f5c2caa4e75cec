"""Ship a finished `smpc-gym train --seeds ...` folder: each seed's final checkpoint into the
package and its learning curve into the docs.

    python benchmarks/ship_run.py RUN_FOLDER DOCS_FOLDER [--references FILE] [--docs-only]

RUN_FOLDER holds ``<algo>_<scene>_s<k>/`` runs, each with ``final.{pt,npz,json}`` (the
checkpoint at the end of the budget, never one chosen on evaluation seeds), ``curve.csv`` and
``checkpoint/model.json``. Seed 0 becomes ``smpc_gym/data/checkpoints/<algo>_<scene>``, seed
k > 0 ``<algo>_<scene>_s<k>``. DOCS_FOLDER receives each run's ``curve.csv`` and
``checkpoint/model.json``, the run folder's ``references.json`` (the SMPC/MPC lines of the
figures, on the runs' validation seeds; ``--references`` for another file), and the
learning-curve figures and ``curves_summary.csv`` drawn from them. A run without
``final.json`` (unfinished) is refused, naming it. ``--docs-only`` records a run in the docs
without shipping its checkpoints (a longer or alternative run kept for its curves).
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHECKPOINTS = ROOT / "smpc_gym" / "data" / "checkpoints"
RUN = re.compile(r"^(?P<name>.+)_s(?P<seed>\d+)$")


def runs_of(folder: Path) -> list[tuple[Path, str, int]]:
    """(run folder, checkpoint base name, seed) of every finished run in ``folder``."""
    found = []
    for run in sorted(p for p in folder.iterdir() if p.is_dir()):
        m = RUN.match(run.name)
        if m is None:
            continue
        if not (run / "final.json").is_file():
            raise SystemExit(f"{run}: no final.json (the run has not finished its budget)")
        found.append((run, m["name"], int(m["seed"])))
    if not found:
        raise SystemExit(f"{folder}: no <algo>_<scene>_s<k> run folders")
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_folder", type=Path)
    ap.add_argument("docs_folder", type=Path)
    ap.add_argument("--references", type=Path, default=None,
                    help="references.json (SMPC/MPC lines) for the docs folder; default: the "
                    "run folder's")
    ap.add_argument("--docs-only", action="store_true",
                    help="copy the curves into DOCS_FOLDER, leave the package's checkpoints")
    args = ap.parse_args()
    from smpc_gym.agents.curves import plot_learning_curves

    runs = runs_of(args.run_folder)
    args.docs_folder.mkdir(parents=True, exist_ok=True)
    for run, name, seed in runs:
        target = CHECKPOINTS / (name if seed == 0 else f"{name}_s{seed}")
        if not args.docs_only:
            for ext in (".pt", ".npz", ".json"):
                shutil.copyfile(run / f"final{ext}", target.with_suffix(ext))
        docs_run = args.docs_folder / run.name
        (docs_run / "checkpoint").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run / "curve.csv", docs_run / "curve.csv")
        shutil.copyfile(run / "checkpoint" / "model.json", docs_run / "checkpoint" / "model.json")
        shipped = "not shipped" if args.docs_only else str(target.relative_to(ROOT))
        print(f"{run} -> {shipped}, {docs_run}")
    refs = args.references or args.run_folder / "references.json"
    if refs.is_file():
        shutil.copyfile(refs, args.docs_folder / "references.json")
    for path in plot_learning_curves(args.docs_folder):
        print(path)


if __name__ == "__main__":
    sys.exit(main())
