"""A results folder that loses nothing and has one writer.

* ``.lock`` is held with ``fcntl.flock`` and names the holder (pid, host, start time): a second
  writer is refused with that name; the kernel drops the lock when its holder dies, so the
  next run takes it over (and says so).
* ``episodes.csv`` gets its header written and fsynced (temp file + ``os.replace``) when the
  folder is created; each row is appended in one ``write`` and fsynced; a failed write (e.g.
  ENOSPC) is truncated away before the error is raised. On open, a torn last line, a row with
  the wrong number of fields or an empty/headerless file is repaired (reported, and the
  episode reruns).
* Trajectories and the manifest are written to a temporary file and renamed; leftover
  temporary files are removed on open.
* :func:`safe_name` turns scenario / agent names into file names that stay inside the folder.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import hashlib
import io
import json
import os
import re
import socket
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

TMP_PREFIX = ".tmp-"
_write = os.write
"""The one call that writes rows (a seam for the disk-full tests)."""


class FolderLocked(RuntimeError):
    """Another live process writes into this results folder."""


class ResultsWriteError(OSError):
    """A row could not be written (e.g. disk full); the file was left consistent."""


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write ``path`` via a temporary file in the same folder, fsync, ``os.replace``."""
    _replace_atomic(Path(path), lambda f: f.write(data.encode() if isinstance(data, str)
                                                  else data))


def _replace_atomic(path: Path, write, suffix: str | None = None) -> None:
    """``write(file)`` into a temporary file beside ``path``, fsync, rename over ``path``
    (the temporary file is removed on any failure)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=TMP_PREFIX,
                               suffix=path.suffix if suffix is None else suffix)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def save_npz_atomic(path: Path, **arrays: Any) -> None:
    """``np.savez_compressed`` to a temporary file, then rename (no partial ``.npz``)."""
    import numpy as np

    _replace_atomic(Path(path), lambda f: np.savez_compressed(f, **arrays), ".npz")


_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")


def safe_name(*parts: object) -> str:
    """``a__b__c`` of the parts with anything outside ``[A-Za-z0-9._=+-]`` replaced; a part
    that had to change gets a short hash of its original, so distinct names stay distinct."""
    out = []
    for p in map(str, parts):
        clean = _UNSAFE.sub("_", p).strip("._") or "_"
        if clean != p:
            clean += "-" + hashlib.sha1(p.encode()).hexdigest()[:8]
        out.append(clean)
    return "__".join(out)


def inside(folder: Path, name: str) -> Path:
    """``folder / name``, refusing anything that would resolve outside ``folder``."""
    path = (folder / name).resolve()
    if path.parent != folder.resolve():
        raise ValueError(f"file name {name!r} would leave {folder}")
    return path


def _line(columns: Sequence[str], row: dict[str, Any]) -> str:
    buf = io.StringIO()
    clean = {k: (str(v).replace("\r", " ").replace("\n", " | ") if isinstance(v, str) else v)
             for k, v in row.items()}
    csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore",
                   lineterminator="\n").writerow(clean)
    return buf.getvalue()


class ResultsFolder:
    """Exclusive, crash-safe access to ``out/episodes.csv`` (use as a context manager)."""

    def __init__(self, out: str | Path, columns: Sequence[str]):
        self.out = Path(out)
        self.columns = tuple(columns)
        self.path = self.out / "episodes.csv"
        self._lock_fd: int | None = None
        self._fd: int | None = None
        self.notes: list[str] = []
        """What opening found and repaired (torn rows, a dead lock holder, temp files)."""

    # --- lock ---------------------------------------------------------------------------
    def _lock(self) -> None:
        lock = self.out / ".lock"
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise FolderLocked(f"{self.out} is in use by another bench run ({holder}); wait "
                               "for it to finish or use another --out") from None
        old = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        if old:
            self.notes.append(f"took over the lock of a finished or dead run ({old})")
        me = f"pid {os.getpid()} on {socket.gethostname()} since " \
             f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')}"
        os.ftruncate(fd, 0)
        os.pwrite(fd, me.encode(), 0)
        os.fsync(fd)
        self._lock_fd = fd

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            os.ftruncate(self._lock_fd, 0)
            os.close(self._lock_fd)  # closing releases the flock
            self._lock_fd = None

    # --- the rows file ------------------------------------------------------------------
    def _clean_temp_files(self) -> None:
        for folder in (self.out, self.out / "trajectories"):
            if not folder.is_dir():
                continue
            for f in [*folder.glob(TMP_PREFIX + "*"), *folder.glob("*.tmp.npz")]:
                f.unlink(missing_ok=True)
                self.notes.append(f"removed the temporary file {f.name} of an interrupted run")

    def _repair(self) -> None:
        header = ",".join(self.columns) + "\n"
        raw = self.path.read_bytes() if self.path.is_file() else b""
        text = raw.decode("utf-8", errors="replace")
        if not text.startswith(header):
            if text.strip() and "\n" in text and not header.startswith(text.split("\n")[0]):
                raise ValueError(f"{self.path} has an unexpected header "
                                 f"{text.split(chr(10))[0][:80]!r}: not a results file of "
                                 "this smpc-gym; use another --out")
            if self.path.is_file():
                self.notes.append(f"{self.path.name} had no complete header ({len(raw)} "
                                  "bytes): rewritten")
            atomic_write(self.path, header)
            return
        body = text[len(header):]
        lines = body.split("\n")
        tail = lines.pop()  # "" when the file ends with a newline
        good, dropped = [], []
        if tail:
            dropped.append(tail)
        for line in lines:
            if not line:
                continue
            fields = next(csv.reader([line]), [])
            (good if len(fields) == len(self.columns) else dropped).append(line)
        if dropped:
            for d in dropped:
                self.notes.append(f"dropped a torn or malformed row of {self.path.name} "
                                  f"({d[:60]!r}...): its episode reruns")
            atomic_write(self.path, header + "".join(g + "\n" for g in good))

    def __enter__(self) -> ResultsFolder:
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock()
        try:
            self._clean_temp_files()
            self._repair()
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        except BaseException:
            self._unlock()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._unlock()

    def append(self, row: dict[str, Any]) -> None:
        """Append one row in a single write and fsync it; on failure truncate it away."""
        assert self._fd is not None, "ResultsFolder used outside its context"
        data = _line(self.columns, row).encode()
        size = os.fstat(self._fd).st_size
        try:
            view = memoryview(data)
            while view:
                n = _write(self._fd, view)
                view = view[n:]
            os.fsync(self._fd)
        except OSError as exc:
            try:
                os.ftruncate(self._fd, size)
            except OSError:
                pass  # the torn tail is dropped when the folder is next opened
            raise ResultsWriteError(exc.errno, f"could not write a row to {self.path}: "
                                    f"{exc.strerror or exc}; the file is left consistent: "
                                    "free the space and rerun the same command to resume"
                                    ) from None

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        atomic_write(self.out / "manifest.json", json.dumps(manifest, indent=1))


def code_digest() -> str:
    """Hash of the smpc_gym source files that ran (``*.py`` and the shipped presets)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted([*root.rglob("*.py"), *root.rglob("*.yaml")]):
        if "__pycache__" in f.parts:
            continue
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]
