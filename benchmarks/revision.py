"""Another git revision of this repository as a directory, for the A/B benchmarks.

    with checkout("792626c") as tree:
        ...  # run the benchmark's child process with PYTHONPATH=tree

The revision is checked out into a temporary git worktree, removed afterwards (also when the
benchmark fails or is interrupted); this checkout is ``ROOT``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextmanager
def checkout(rev: str) -> Iterator[Path]:
    """A temporary worktree of ``rev`` (a ValueError naming it if git does not know it)."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "ref"
        done = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree),
                               rev], capture_output=True, text=True)
        if done.returncode != 0:
            raise ValueError(f"cannot check out revision {rev!r}: {done.stderr.strip()}")
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                           check=False, capture_output=True)


def run_child(tree: Path, code: str, *args: str) -> str:
    """stdout of ``python -c code args`` importing the package of ``tree``, one BLAS thread."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", code, *args], cwd=tree, env=env,
                          capture_output=True, text=True)
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-15:])
        raise SystemExit(f"the benchmark's child failed in {tree} (arguments {list(args)}):\n"
                         f"{tail}")
    return done.stdout
