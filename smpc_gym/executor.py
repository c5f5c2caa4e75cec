"""One executor abstraction for benchmark episodes and training runs.

Both are written against :class:`concurrent.futures.Executor`: a local process pool by
default (BLAS and torch pinned to one thread per worker, so two workers on two cores do not
oversubscribe), or a Ray cluster with ``backend="ray"``: ``ray.init()`` joins the cluster
named by ``RAY_ADDRESS`` (or ``address=``) and starts a local one when none is given.
Tasks must be module-level functions of picklable arguments; they import ``smpc_gym``
themselves, so the Gymnasium registry is rebuilt in every worker.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import Any

BACKENDS = ("process", "ray")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _pin_threads() -> None:
    import numba

    numba.set_num_threads(1)
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:
        pass


class RayExecutor(Executor):
    """``concurrent.futures`` facade over Ray tasks (``ObjectRef.future()``)."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 tmp_dir: str | None = None):
        try:
            import ray
        except ImportError as exc:
            raise ImportError("the ray backend needs Ray: pip install 'smpc-gym[ray]'") from exc
        self._ray = ray
        if not ray.is_initialized():
            kw: dict[str, Any] = {"address": address or os.environ.get("RAY_ADDRESS"),
                                  "ignore_reinit_error": True, "log_to_driver": False,
                                  "include_dashboard": False}
            if kw["address"] is None:
                import tempfile

                kw["num_cpus"] = num_cpus
                # Ray's socket paths must stay under 107 bytes: a short folder of our own
                kw["_temp_dir"] = tmp_dir or tempfile.mkdtemp(prefix="smpcray_")
            env = {k: "1" for k in (*_THREAD_VARS, "NUMBA_NUM_THREADS")}
            kw["runtime_env"] = {"env_vars": env}
            ray.init(**kw)
            self._owns = True
        else:
            self._owns = False
        self._remote: dict[Callable, Any] = {}

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        if fn not in self._remote:
            self._remote[fn] = self._ray.remote(num_cpus=1)(fn)
        return self._remote[fn].remote(*args, **kwargs).future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


def make_executor(backend: str = "process", workers: int = 1, address: str | None = None,
                  tmp_dir: str | None = None) -> Executor:
    """A process pool (``workers`` processes) or a :class:`RayExecutor`."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if backend == "ray":
        return RayExecutor(address=address, num_cpus=workers, tmp_dir=tmp_dir)
    # spawned workers read these when they import numpy (the parent's BLAS is loaded already,
    # so this does not change it); numba and torch are pinned in the worker's initializer
    for k in _THREAD_VARS:
        os.environ[k] = "1"
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                               initializer=_pin_threads)
