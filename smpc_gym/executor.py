"""One executor abstraction for benchmark episodes and training runs.

Both are written against :class:`concurrent.futures.Executor`: a local pool of spawned worker
processes by default (BLAS, numba and torch pinned to one thread per worker, so two workers on
two cores do not oversubscribe), or a Ray cluster with ``backend="ray"``: ``ray.init()`` joins
the cluster named by ``RAY_ADDRESS`` (or ``address=``) and starts a local one when none is
given. Tasks must be module-level functions of picklable arguments; they import ``smpc_gym``
themselves, so the Gymnasium registry is rebuilt in every worker.

Failures stay with their task: a worker process that dies fails only the future of the task it
was running (:class:`WorkerDied`; the worker is replaced), ``kill(future)`` ends one running
task (timeouts), workers ignore SIGINT (the parent decides) and die with their parent. Ray
tasks are not retried (``max_retries=0``), so a crash is reported at once, and an unreachable
``RAY_ADDRESS`` fails within seconds naming it.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import signal
import socket
import sys
import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor, Future
from multiprocessing.connection import wait as mp_wait
from typing import Any

BACKENDS = ("process", "ray")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class WorkerDied(RuntimeError):
    """The worker process running a task exited without returning a result."""


class TaskKilled(RuntimeError):
    """A running task was ended by :meth:`ProcessExecutor.kill` (e.g. a timeout)."""


def is_worker_failure(exc: BaseException) -> bool:
    """True for a worker death on either backend (ours, or Ray's WorkerCrashedError)."""
    return isinstance(exc, WorkerDied) or type(exc).__name__ in (
        "WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError")


def _pin_threads() -> None:
    import numba

    numba.set_num_threads(1)
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:
        pass


def _die_with_parent(parent: int) -> None:
    """Ask Linux to SIGKILL this process when its parent goes; elsewhere poll the parent."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        else:
            if os.getppid() != parent:  # the parent died before prctl
                os._exit(1)
            return

    def watch() -> None:
        import time

        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _worker_main(conn, parent: int, initializer: Callable[[], None] | None) -> None:
    """A worker's loop: receive (fn, args, kwargs), send ("ok", result) or ("err", exc)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _die_with_parent(parent)
    if initializer is not None:
        initializer()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        fn, args, kwargs = msg
        try:
            reply = ("ok", fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - shipped back to the caller's future
            reply = ("err", exc)
        try:
            conn.send(reply)
        except Exception as exc:  # noqa: BLE001 - an unpicklable result or exception
            conn.send(("err", RuntimeError(f"{type(exc).__name__}: {exc}")))


class _Slot:
    def __init__(self, ctx, initializer):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, os.getpid(), initializer),
                                daemon=True)
        self.proc.start()
        child.close()
        self.future: Future | None = None
        self.killed = False


class ProcessExecutor(Executor):
    """Spawned worker processes, one task at a time each; a death or a kill fails only the
    task that worker was running, and the worker is replaced."""

    def __init__(self, workers: int, initializer: Callable[[], None] | None = _pin_threads):
        self._ctx = mp.get_context("spawn")
        self._n, self._init = int(workers), initializer
        self._queue: deque = deque()
        self._slots: list[_Slot] = []
        self._lock = threading.Lock()
        self._wake_r, self._wake_w = self._ctx.Pipe(duplex=False)
        self._closing = False
        self._cancel = False
        self._thread = threading.Thread(target=self._manage, daemon=True)
        self._thread.start()

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        fut: Future = Future()
        with self._lock:
            if self._closing:
                raise RuntimeError("cannot submit after shutdown")
            self._queue.append((fut, fn, args, kwargs))
        self._wake()
        return fut

    def kill(self, fut: Future) -> None:
        """End the task of ``fut``: kill its worker if it runs, cancel it if queued."""
        with self._lock:
            for slot in self._slots:
                if slot.future is fut:
                    slot.killed = True
                    slot.proc.kill()
                    return
        fut.cancel()

    def _wake(self) -> None:
        try:
            self._wake_w.send(None)
        except OSError:
            pass

    def _dispatch(self) -> None:
        with self._lock:
            self._slots = [s for s in self._slots if s.future is not None or s.proc.is_alive()]
            idle = [s for s in self._slots if s.future is None]
            while self._queue and not self._cancel:
                if not idle and len(self._slots) < self._n:
                    slot = _Slot(self._ctx, self._init)
                    self._slots.append(slot)
                    idle.append(slot)
                if not idle:
                    break
                fut, fn, args, kwargs = self._queue.popleft()
                if not fut.set_running_or_notify_cancel():
                    continue
                slot = idle.pop()
                slot.future = fut
                try:
                    slot.conn.send((fn, args, kwargs))
                except Exception as exc:  # noqa: BLE001 - unpicklable task or dead pipe
                    slot.future = None
                    fut.set_exception(exc)

    def _finish(self, slot: _Slot) -> None:
        fut, slot.future = slot.future, None
        reply = None
        try:
            if slot.conn.poll():
                reply = slot.conn.recv()
        except (EOFError, OSError):
            reply = None
        if reply is None:  # the worker is gone
            slot.proc.join(timeout=5)
            with self._lock:
                if slot in self._slots:
                    self._slots.remove(slot)
            if fut is not None and not fut.done():
                fut.set_exception(TaskKilled("task killed") if slot.killed else WorkerDied(
                    f"worker process died (exit code {slot.proc.exitcode})"))
            return
        if fut is not None and not fut.done():
            kind, value = reply
            fut.set_result(value) if kind == "ok" else fut.set_exception(value)

    def _manage(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # noqa: BLE001 - e.g. a worker that cannot start
            with self._lock:
                self._closing = self._cancel = True
                futs = [f for f, *_ in self._queue] + [s.future for s in self._slots
                                                        if s.future is not None]
                self._queue.clear()
            for s in self._slots:
                s.proc.kill()
            for f in futs:
                if not f.done():
                    f.set_exception(RuntimeError(f"worker pool failed: {exc}"))
            return
        self._stop_workers()

    def _loop(self) -> None:
        while True:
            self._dispatch()
            with self._lock:
                busy = [s for s in self._slots if s.future is not None]
                done = self._closing and not busy and (not self._queue or self._cancel)
            if done:
                break
            waitables: list = [self._wake_r]
            for s in busy:
                waitables += [s.conn, s.proc.sentinel]
            ready = mp_wait(waitables)
            if self._wake_r in ready:
                while self._wake_r.poll():
                    self._wake_r.recv()
            for s in busy:
                if s.conn in ready or s.proc.sentinel in ready:
                    self._finish(s)

    def _stop_workers(self) -> None:
        with self._lock:
            for fut, *_ in self._queue:
                fut.cancel()
            self._queue.clear()
            for s in self._slots:
                try:
                    s.conn.send(None)
                except OSError:
                    pass
        for s in self._slots:
            s.proc.join(timeout=5)
            if s.proc.is_alive():
                s.proc.kill()
                s.proc.join()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop the workers; with ``cancel_futures`` running tasks are killed too."""
        with self._lock:
            self._closing = True
            if cancel_futures:
                self._cancel = True
                for s in self._slots:
                    if s.future is not None:
                        s.killed = True
                        s.proc.kill()
        self._wake()
        if wait or cancel_futures:
            self._thread.join()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast (instead of Ray's minutes of retries) when ``host:port`` does not answer."""
    if address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"RAY_ADDRESS / address {address!r} is not host:port, 'auto' or "
                         "'local'")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ConnectionError(f"cannot reach the Ray cluster at {address!r} (RAY_ADDRESS): "
                              f"{exc}") from None


class RayExecutor(Executor):
    """``concurrent.futures`` facade over Ray tasks (``ObjectRef.future()``), no retries."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 tmp_dir: str | None = None):
        try:
            import ray
        except ImportError as exc:
            raise ImportError("the ray backend needs Ray: pip install 'smpc-gym[ray]'") from exc
        self._ray = ray
        self._tmp: str | None = None
        if not ray.is_initialized():
            address = address or os.environ.get("RAY_ADDRESS") or None
            kw: dict[str, Any] = {"address": address, "ignore_reinit_error": True,
                                  "log_to_driver": False, "include_dashboard": False}
            if address is None:
                import tempfile

                kw["num_cpus"] = num_cpus
                # Ray's socket paths must stay under 107 bytes: a short folder of our own
                if tmp_dir is None:
                    self._tmp = tmp_dir = tempfile.mkdtemp(prefix="smpcray_")
                kw["_temp_dir"] = tmp_dir
            else:
                _check_reachable(address)
            env = {k: "1" for k in (*_THREAD_VARS, "NUMBA_NUM_THREADS")}
            kw["runtime_env"] = {"env_vars": env}
            ray.init(**kw)
            self._owns = True
        else:
            self._owns = False
        self._remote: dict[Callable, Any] = {}
        self._refs: dict[Future, Any] = {}

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        if fn not in self._remote:
            self._remote[fn] = self._ray.remote(num_cpus=1, max_retries=0)(fn)
        ref = self._remote[fn].remote(*args, **kwargs)
        fut = ref.future()
        self._refs[fut] = ref
        fut.add_done_callback(lambda f: self._refs.pop(f, None))
        return fut

    def kill(self, fut: Future) -> None:
        """Force-cancel the task of ``fut`` (its worker process is killed)."""
        ref = self._refs.get(fut)
        if ref is not None:
            self._ray.cancel(ref, force=True)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if cancel_futures:
            for ref in list(self._refs.values()):
                self._ray.cancel(ref, force=True)
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None


def make_executor(backend: str = "process", workers: int = 1, address: str | None = None,
                  tmp_dir: str | None = None) -> ProcessExecutor | RayExecutor:
    """A :class:`ProcessExecutor` (``workers`` processes) or a :class:`RayExecutor`."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if backend == "ray":
        return RayExecutor(address=address, num_cpus=workers, tmp_dir=tmp_dir)
    # spawned workers read these when they import numpy; numba and torch are pinned in the
    # worker's initializer
    for k in _THREAD_VARS:
        os.environ[k] = "1"
    return ProcessExecutor(workers)
