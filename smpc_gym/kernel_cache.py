"""Keeps numba's on-disk cache of the package's compiled kernels in step with its sources.

numba re-compiles a cached kernel when the kernel's own source file changes, but not when
something it uses from another file changes (a kernel it calls, a module constant it froze
in; a documented limitation of its cache): after an edit of ``vehicle/dynamics.py`` or of
``envs/layout.py`` the env's cached step would go on running the old plant or layout. At
import, :func:`refresh_kernel_cache` compares a digest of the package's files that use numba,
and of every package file they import (transitively), with the one recorded beside the caches;
when they differ it removes the package's cache files (``*.nbi``, ``*.nbc`` in its
``__pycache__`` folders) and numba compiles afresh on first use. The digest reads every
file; so that an import does not, the stamp also records the size and modification time of
each of the package's ``.py`` files (with its inode and change time, which a copy that
restores the modification time still moves), and the digest is recomputed only when one
of those changed (as git trusts its index, and with its rule for racy entries: files
modified less than :data:`RACY` s before the check are checked by content next time; a
file dated in the future therefore is on every import).

Left alone: a package whose folder is not writable (numba then caches per user, keyed by each
file's time stamp, and an install replaces the files), and a process that sets
``NUMBA_CACHE_DIR`` (the caches live where that user put them). A process already running
when a file is edited keeps the kernels it has loaded, and one that compiles a kernel after
the edit from the sources it imported before may still write it to the cache, where the
next check no longer sees it as stale: let such runs end before editing, or clear the
``*.nbi`` / ``*.nbc`` files after they do.
"""

from __future__ import annotations

import hashlib
import os
import re
import time
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
STAMP = "numba-sources.sha1"
"""File, in the package's top ``__pycache__``, holding the digest the caches were built from."""

RACY = 2.0
"""Seconds: a file modified this shortly before a check is not trusted by its size and time
stamps (a second edit within the file system's time resolution could keep them)."""

_NUMBA = re.compile(rb"^[ \t]*(?:from|import)[ \t]+numba\b", re.M)
_FROM = re.compile(rb"^[ \t]*from[ \t]+(\.+|smpc_gym\b\.?)([\w.]*)[ \t]+import[ \t]+"
                   rb"(\([^)]*\)|[^\n]*)", re.M)


def _imports(path: Path, root: Path) -> set[Path]:
    # the package files ``path`` imports with ``from .x import ...`` / ``from smpc_gym.x ...``
    found = set()
    try:
        text = path.read_bytes()
    except OSError:  # vanished since the scan
        return found
    for dots, module, names in _FROM.findall(text):
        base = root if dots.startswith(b"smpc_gym") else path.parent
        for _ in range(len(dots) - 1 if dots.startswith(b".") else 0):
            base = base.parent
        target = base.joinpath(*module.decode().split(".")) if module else base
        for candidate in (target.with_suffix(".py"), target / "__init__.py"):
            if candidate.is_file():
                found.add(candidate)
        for name in re.findall(rb"\w+", names):  # submodules named in the import list
            if (target / f"{name.decode()}.py").is_file():
                found.add(target / f"{name.decode()}.py")
    return found


def kernel_sources(root: Path = PACKAGE) -> list[Path]:
    """The ``.py`` files under ``root`` that import numba and every file under ``root`` they
    import, directly or through each other, sorted."""
    todo = [p for p in root.rglob("*.py") if p.is_file() and _NUMBA.search(p.read_bytes())]
    seen = set(todo)
    while todo:
        for dep in _imports(todo.pop(), root):
            dep = dep.resolve()
            if dep not in seen and root in dep.parents:
                seen.add(dep)
                todo.append(dep)
    return sorted(seen)


def sources_digest(root: Path = PACKAGE) -> str:
    """SHA-1 over the relative path and content of :func:`kernel_sources` (an edit of any
    other file cannot change a compiled kernel)."""
    h = hashlib.sha1()
    for path in kernel_sources(root):
        h.update(str(path.relative_to(root)).encode())
        h.update(b"\0")
        try:
            h.update(path.read_bytes())
        except OSError:  # vanished since the scan: digest it as missing
            h.update(b"\0missing")
    return h.hexdigest()


def stat_signature(root: Path = PACKAGE, now: float | None = None) -> str:
    """SHA-1 over the relative path, size, inode, modification and change times of every
    ``.py`` file under ``root`` (the change time moves on every write, even when a copy
    restores the modification time); "" when one was modified or changed less than
    :data:`RACY` s before ``now`` (default: the current time), or could not be read, so that
    the sources are checked by content."""
    now = time.time() if now is None else now
    h = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        try:
            st = path.stat()
        except OSError:  # vanished mid-scan, a dangling link
            return ""
        if max(st.st_mtime, st.st_ctime) > now - RACY:
            return ""
        h.update(f"{path.relative_to(root)}\0{st.st_size}\0{st.st_ino}\0{st.st_mtime_ns}"
                 f"\0{st.st_ctime_ns}\0".encode())
    return h.hexdigest()


def _write_stamp(stamp: Path, text: str) -> None:
    fresh = stamp.with_name(f"{STAMP}.{os.getpid()}")
    fresh.write_text(text)
    os.replace(fresh, stamp)  # readers see the old or the new stamp, never half of one


def refresh_kernel_cache(root: Path = PACKAGE) -> bool:
    """Remove numba's cache files under ``root`` if the kernels' sources changed since they
    were built; returns whether it did (module docstring: when it does nothing)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    root = root.resolve()
    stamp = root / "__pycache__" / STAMP
    try:
        recorded, _, recorded_stat = stamp.read_text().partition("\n")
    except OSError:
        recorded, recorded_stat = "", ""
    signature = stat_signature(root)
    recorded_stat = recorded_stat.strip()
    if recorded and signature and recorded_stat == signature:
        return False  # no package file changed since the stamp: no file is read
    digest = sources_digest(root)
    if recorded == digest:
        if signature != recorded_stat:
            try:
                _write_stamp(stamp, f"{digest}\n{signature}")
            except OSError:
                pass
        return False
    try:
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text("")  # writable? (an empty stamp matches no digest)
        for pattern in ("*.nbi", "*.nbc"):
            for f in root.rglob(f"__pycache__/{pattern}"):
                f.unlink(missing_ok=True)
        _write_stamp(stamp, f"{digest}\n{signature}")
    except OSError:
        return False
    return True
