"""Keeps numba's on-disk cache of the package's compiled kernels in step with its sources.

numba re-compiles a cached kernel when the kernel's own source file changes, but not when a
kernel it calls, defined in another file, changes (a documented limitation of its cache): after
an edit of ``vehicle/dynamics.py`` the env's cached step would go on running the old plant. At
import, :func:`refresh_kernel_cache` compares a digest of the package's source files that use
numba with the one recorded beside the caches; when they differ it removes the package's cache files
(``*.nbi``, ``*.nbc`` in its ``__pycache__`` folders) and numba compiles afresh on first use.
An installed, read-only package is left alone (numba then caches per user, and an install
replaces every file at once).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
STAMP = "numba-sources.sha1"
"""File, in the package's top ``__pycache__``, holding the digest the caches were built from."""


def sources_digest(root: Path = PACKAGE) -> str:
    """SHA-1 over the relative path and content of every ``.py`` file under ``root`` that
    uses numba (an edit elsewhere cannot change a compiled kernel)."""
    h = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"numba" in text:
            h.update(str(path.relative_to(root)).encode())
            h.update(b"\0")
            h.update(text)
    return h.hexdigest()


def refresh_kernel_cache(root: Path = PACKAGE) -> bool:
    """Remove numba's cache files under ``root`` if the sources changed since they were
    built; returns whether it did. Does nothing where ``root`` is not writable."""
    digest = sources_digest(root)
    stamp = root / "__pycache__" / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text("")  # writable? (an empty stamp matches no digest)
        for pattern in ("*.nbi", "*.nbc"):
            for f in root.rglob(f"__pycache__/{pattern}"):
                f.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False
    return True
