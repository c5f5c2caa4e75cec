"""Thread count of the vector env's compiled loop, chosen by N and by measured step time.

numba's parallel loop splits the sub-envs evenly over its threads and waits for the slowest:
when another busy process shares the cores, the thread that shares a core finishes late and a
2-thread step can take several times the 1-thread step. So below ``serial_below`` sub-envs the
loop runs serially (the parallel launch costs more than it saves), and above it the candidates
(1 thread and numba's maximum) are timed as they run: the faster by the median of its last
``window`` steps is used, the other re-timed every ``probe_every`` steps, so the choice follows
the load of the host.
"""

from __future__ import annotations

from collections import deque
from statistics import median

import numba


class ThreadChoice:
    """Pick the thread count for each vector step; :meth:`record` the step's wall time."""

    def __init__(self, n_envs: int, threads: int | None = None, serial_below: int = 64,
                 probe_every: int = 50, window: int = 5):
        top = int(numba.config.NUMBA_NUM_THREADS)
        if threads is not None:
            if isinstance(threads, bool) or int(threads) != threads or not 1 <= threads <= top:
                raise ValueError(f"num_threads must be None (chosen by N and load) or an "
                                 f"integer in [1, {top}] (numba's threads), got {threads!r}")
            self.candidates: tuple[int, ...] = (int(threads),)
        elif n_envs < serial_below or top == 1:
            self.candidates = (1,)
        else:
            self.candidates = (1, top)
        self.probe_every = int(probe_every)
        self._times = {k: deque(maxlen=window) for k in self.candidates}
        self.current = self.candidates[-1]
        self._count = 0

    def next(self) -> int:
        """Thread count for the coming step (1 = the serial loop)."""
        self._count += 1
        untimed = [k for k in self.candidates if not self._times[k]]
        if untimed:
            return untimed[0]
        if len(self.candidates) > 1 and self._count % self.probe_every == 0:
            others = [k for k in self.candidates if k != self.current]
            return others[(self._count // self.probe_every) % len(others)]
        return self.current

    def record(self, threads: int, seconds: float) -> None:
        """Note a step's wall time (s) with ``threads``; re-pick the fastest candidate."""
        if len(self.candidates) == 1:
            return
        self._times[threads].append(seconds)
        timed = {k: median(v) for k, v in self._times.items() if v}
        self.current = min(timed, key=timed.get)
