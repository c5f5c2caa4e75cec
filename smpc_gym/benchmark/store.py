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
* :class:`FolderLock` is that lock for any command writing a folder (bench, train, tune,
  study, estimate-noise) and :class:`FileLock` for one output file (record-traffic,
  import-commonroad); ``written.txt`` lists every file a bench run wrote there, and ``--fresh``
  deletes only those (:func:`remove_written`), after taking the lock; a non-empty folder that
  holds neither that list nor a bench manifest is not ours and is refused.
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


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def check_names(kind: str, names) -> None:
    """Refuse names holding control characters (newline, tab, NUL, ...): a results row
    stores names on one line, so such a name could not be matched on resume."""
    for name in names:
        if _CONTROL.search(str(name)):
            raise ValueError(f"{kind} name {str(name)!r} holds a control character (newline, "
                             "tab, ...); names must be printable on one line: rename it")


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


class NotOurFolder(ValueError):
    """A folder holding files this tool did not write (it is never written into or cleared)."""


def _holder(command: str) -> str:
    return f"pid {os.getpid()} on {socket.gethostname()} since " \
        f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')}; command {command}"


class FolderLock:
    """``with FolderLock(folder, "train"):`` the folder's ``.lock`` held with ``flock`` (the
    one exclusive-folder mechanism of every command that writes a run folder). A second holder
    is refused with :class:`FolderLocked` naming the first (command, pid, host, start); the
    kernel drops the lock when its holder dies and the next one takes it over (``notes``).
    ``shared=True`` (processes of one study) takes a shared lock: sharers coexist, exclusive
    holders are refused and refuse them."""

    def __init__(self, folder: str | Path, command: str = "bench", shared: bool = False,
                 name: str = ".lock"):
        self.folder = Path(folder)
        self.command = command
        self.shared = shared
        self.path = self.folder / name
        self.notes: list[str] = []
        self.created = False
        """Whether this holder created the lock file."""
        self._fd: int | None = None

    def _open(self) -> int:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            self.created = True
            return fd
        except FileExistsError:
            self.created = False
            return os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)

    def acquire(self) -> None:
        if self.folder.exists() and not self.folder.is_dir():
            raise NotOurFolder(f"{self.folder} is a file, not a folder: name a folder")
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = self._open()
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if self.shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            holder, _, what = holder.partition("; command ")
            raise FolderLocked(f"{self.folder} is in use by another {what or 'smpc-gym'} run "
                               f"({holder}); "
                               "wait for it to finish or use another --out") from None
        old = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        if not self.shared:
            if old:
                self.notes.append(f"took over the lock of a finished or dead run ({old})")
            os.ftruncate(fd, 0)
            os.pwrite(fd, _holder(self.command).encode(), 0)
            os.fsync(fd)
        elif not old:
            os.pwrite(fd, _holder(self.command).encode(), 0)
        self._fd = fd

    def release(self, remove: bool = False) -> None:
        """Release the lock; ``remove`` also deletes the lock file if this holder created it
        (a refused foreign folder is left as it was found)."""
        if self._fd is not None:
            if not self.shared:
                os.ftruncate(self._fd, 0)
            if remove and self.created:
                self.path.unlink(missing_ok=True)
            os.close(self._fd)  # closing releases the flock
            self._fd = None

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, kind, *exc: object) -> None:
        # a refused foreign folder is left as it was found
        self.release(remove=kind is not None and issubclass(kind, NotOurFolder))


class FileLock(FolderLock):
    """An exclusive lock on one output file: ``.<name>.lock`` beside it, removed on release
    (a holder re-checks that the lock file it holds is still the one in the folder)."""

    def __init__(self, path: str | Path, command: str):
        path = Path(path)
        super().__init__(path.parent, command, name=f".{path.name}.lock")

    def acquire(self) -> None:
        while True:
            super().acquire()
            try:
                same = os.stat(self.path).st_ino == os.fstat(self._fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return
            super().release()  # removed by its last holder meanwhile: take the new one

    def release(self, remove: bool = True) -> None:
        if self._fd is not None:
            self.path.unlink(missing_ok=True)
        super().release()


WRITTEN = "written.txt"
"""The folder's file manifest: one path (relative, POSIX) per line of each file this tool
wrote into a results folder; ``--fresh`` deletes these and nothing else."""
_KEEP = {".lock", WRITTEN}


def record_written(folder: str | Path, *paths: str | Path) -> None:
    """Append ``paths`` (absolute, or relative to ``folder``) to its :data:`WRITTEN` list
    (one write, fsynced; the caller holds the folder's lock). Call before the file is
    written, so a crash never leaves a file of ours that the list does not name."""
    folder = Path(folder)
    root = folder.resolve()
    lines = []
    for p in paths:
        p = Path(p)
        rel = (p if p.is_absolute() else (folder / p)).resolve(strict=False)
        try:
            lines.append(rel.relative_to(root).as_posix())
        except ValueError:
            raise ValueError(f"{p} is not inside {folder}") from None
    known = set(written_files(folder))
    lines = [x for x in dict.fromkeys(lines) if x not in known]
    if not lines:
        return
    fd = os.open(folder / WRITTEN, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, "".join(x + "\n" for x in lines).encode())
        os.fsync(fd)
    finally:
        os.close(fd)


def written_files(folder: str | Path) -> list[str]:
    """The paths of :data:`WRITTEN` (first occurrence order, no duplicates)."""
    path = Path(folder) / WRITTEN
    if not path.is_file():
        return []
    lines = path.read_text(errors="replace").splitlines()
    return list(dict.fromkeys(x for x in lines if x and not x.startswith("#")))


def foreign_files(folder: str | Path) -> list[str]:
    """Files and folders in ``folder`` that no run of this tool explains (not listed in
    :data:`WRITTEN`, not its lock or temporary files), top level only, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    listed = {x.split("/")[0] for x in written_files(folder)}
    return sorted(p.name for p in folder.iterdir() if p.name not in _KEEP | listed
                  and not p.name.startswith(TMP_PREFIX))


def refuse_foreign(folder: str | Path, ours, ignore=(), what: str = "run") -> None:
    """Raise :class:`NotOurFolder` if ``folder`` holds entries but none named in ``ours``
    (besides its lock, temporary files and ``ignore``): a folder someone else filled."""
    folder = Path(folder)
    if not folder.is_dir():
        return
    names = [p.name for p in folder.iterdir() if p.name not in {".lock", *ignore}
             and not p.name.startswith(TMP_PREFIX)]
    if names and not any(n in ours for n in names):
        shown = ", ".join(sorted(names)[:5]) + (", ..." if len(names) > 5 else "")
        raise NotOurFolder(f"{folder} is not a {what} folder and holds files smpc-gym did not "
                           f"write ({shown}); nothing was written there: use a new or empty "
                           "--out")


def remove_written(folder: str | Path) -> list[str]:
    """Delete the files :data:`WRITTEN` lists (regular files and links inside ``folder``
    only), then folders they leave empty, then the list; return what was deleted. Files the
    list does not name stay."""
    folder = Path(folder)
    root = folder.resolve()
    gone = []
    parents = set()
    for rel in written_files(folder):
        p = folder / rel
        try:
            p.parent.resolve().relative_to(root)
        except ValueError:
            continue  # a list entry leading outside the folder is ignored
        if p.is_symlink() or p.is_file():
            p.unlink()
            gone.append(rel)
        parents.update(q for q in p.parents if q != folder and folder in q.parents)
    for d in sorted(parents, key=lambda q: len(q.parts), reverse=True):
        try:
            d.rmdir()  # only if empty
        except OSError:
            pass
    (folder / WRITTEN).unlink(missing_ok=True)
    return gone


class ResultsFolder:
    """Exclusive, crash-safe access to ``out/episodes.csv`` (use as a context manager)."""

    def __init__(self, out: str | Path, columns: Sequence[str], fresh: bool = False):
        self.out = Path(out)
        self.columns = tuple(columns)
        self.path = self.out / "episodes.csv"
        self.fresh = fresh
        """Delete the files of earlier runs (those :data:`WRITTEN` lists) once locked."""
        self._lock = FolderLock(self.out, "bench")
        self._fd: int | None = None
        self.notes: list[str] = []
        """What opening found and repaired (torn rows, a dead lock holder, temp files)."""
        self.removed: list[str] = []
        """What ``fresh`` deleted."""

    def _legacy_files(self) -> list[str] | None:
        """The files a bench run of a version without :data:`WRITTEN` wrote here (by their
        names, from the rows), or None if the folder holds no bench run."""
        manifest = self.out / "manifest.json"
        try:
            ok = isinstance(json.loads(manifest.read_text()), dict) and \
                "digest" in json.loads(manifest.read_text())
        except (OSError, ValueError):
            ok = False
        header = ",".join(self.columns) + "\n"
        try:
            with self.path.open(errors="replace") as f:
                first = f.readline()
            # our header, or the start of it (a run killed while creating the file)
            ok = ok or first == header or (header.startswith(first) and "\n" not in first)
        except OSError:
            pass
        if not ok:
            return None
        names = ["episodes.csv", "manifest.json", "report.md"]
        for pattern in ("metrics_*.png", "trajectories_*.png", "step_times.png",
                        "violation_vs_p.png"):
            names += [f.name for f in self.out.glob(pattern)]
        try:
            with self.path.open(newline="", errors="replace") as f:
                rows = list(csv.DictReader(f))
        except OSError:
            rows = []
        for r in rows:
            if None in r or None in r.values():
                continue
            stem = safe_name(r.get("scenario", ""), r.get("agent", ""), r.get("seed", ""))
            names += [f"trajectories/{stem}.npz", f"videos/{stem}.mp4"]
        return names

    def _claim(self) -> None:
        """Refuse a folder that is not ours; convert an older bench folder's files to a
        :data:`WRITTEN` list; with ``fresh``, delete what that list names."""
        if not (self.out / WRITTEN).is_file():
            legacy = self._legacy_files()
            if legacy is not None:
                record_written(self.out, *legacy)
            else:
                foreign = foreign_files(self.out)
                if foreign:
                    shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
                    raise NotOurFolder(
                        f"{self.out} is not a bench results folder (no {WRITTEN}, no "
                        f"manifest.json of a bench run) and holds files smpc-gym did not "
                        f"write ({shown}); nothing was written or deleted there: use a new "
                        "or empty --out")
        if self.fresh:
            self.removed = remove_written(self.out)
            if self.removed:
                self.notes.append(f"--fresh: deleted the {len(self.removed)} file(s) earlier "
                                  f"runs wrote (listed in {WRITTEN}); nothing else")
        record_written(self.out, "episodes.csv", "manifest.json")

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
        self._lock.acquire()
        self.notes.extend(self._lock.notes)
        try:
            self._claim()
            self._clean_temp_files()
            self._repair()
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        except NotOurFolder:
            self._lock.release(remove=True)
            raise
        except BaseException:
            self._lock.release()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._lock.release()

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

    def record(self, *paths: str | Path) -> None:
        """Add files about to be written into the folder to its :data:`WRITTEN` list."""
        record_written(self.out, *paths)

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
