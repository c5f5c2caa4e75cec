"""Backends made of backends: ADMM refined to a violation tolerance, and a first-order solve
checked and, where it falls short, replaced by an exact one."""

from __future__ import annotations

import numpy as np

from .base import QPBackend, QPResult, QPStatus, usable
from .osqp import OSQPBackend

REFINE_CHUNK = 20  # ADMM iterations between two checks of the violation during refinement


class RefinedADMM:
    """OSQP, then, while some constraint is violated by more than ``refine_tolerance``, more
    ADMM iterations from the last iterate in chunks (at most ``refine_max_iter`` in all):
    OSQP's relative tolerance alone lets plans break the tightened constraints by centimetres.
    A solve stopped by its budget and still not usable (:func:`usable` at
    ``slack_tolerance``) goes on at ``eps`` up to ``max_iter`` iterations in all."""

    def __init__(self, admm: OSQPBackend, refine_tolerance: float, refine_max_iter: int,
                 slack_tolerance: float):
        self.admm, self.qp = admm, admm.qp
        self.refine_tolerance, self.refine_max_iter = refine_tolerance, refine_max_iter
        self.slack_tolerance = slack_tolerance

    def push(self) -> None:
        self.admm.push()

    def reset(self) -> None:
        self.admm.reset()

    def solve(self, warm_x: np.ndarray | None = None, warm_y: np.ndarray | None = None,
              budget: int | None = None, eps: float | None = None) -> QPResult:
        res = self.admm.solve(warm_x, warm_y, budget, eps)
        spent, events = res.iter, res.events
        going = (res.status.converged or res.status is QPStatus.MAX_ITER)
        if self.refine_max_iter and going and res.prim_res > self.refine_tolerance:
            events = (*events, "refined")
            added = 0
            while res.prim_res > self.refine_tolerance and added < self.refine_max_iter:
                # a tiny eps: our own test (the violation in metres) decides when to stop
                res = self.admm.solve(budget=min(REFINE_CHUNK, self.refine_max_iter - added),
                                      eps=1e-9)
                added += res.iter
                if not (res.status.converged or res.status is QPStatus.MAX_ITER):
                    break
            spent += added
        if res.status is QPStatus.MAX_ITER and not usable(res, self.slack_tolerance):
            res = self.admm.solve(budget=max(self.admm.max_iter - spent, 10), eps=eps)
            spent += res.iter
        res.iter, res.events = spent, events
        return res


class CheckedExact:
    """``first`` (a first-order backend) when its solve meets every constraint to
    ``refine_tolerance`` (and, on a solve without an iteration ``budget``, converged), else
    ``exact``'s solve of the same values; ``first``'s when ``exact`` fails and ``first``'s is
    usable at ``slack_tolerance``.

    Where ``first`` keeps falling short (dense traffic: many active obstacle rows, which ADMM
    does not settle within its budget), its solve is wasted work: after ``skip_after``
    consecutive misses the next solves go to ``exact`` alone (event "skipped_first"), for a
    window that starts at ``SKIP_WINDOW`` solves and doubles, up to ``MAX_SKIP_WINDOW``, each
    time the solve after a window misses again; one solve ``first`` meets ends the streak.
    An ``exact`` solve that fails in a window is followed by ``first``'s as usual. The streak
    is the backend's state: :meth:`reset` clears it, so an episode's solves depend only on the
    episode."""

    SKIP_WINDOW = 4
    MAX_SKIP_WINDOW = 32

    def __init__(self, first: QPBackend, exact: QPBackend, refine_tolerance: float,
                 slack_tolerance: float, skip_after: int = 4):
        if skip_after < 1:
            raise ValueError(f"skip_after must be an integer >= 1, got {skip_after!r}")
        self.first, self.exact, self.qp = first, exact, first.qp
        self.refine_tolerance, self.slack_tolerance = refine_tolerance, slack_tolerance
        self.skip_after = int(skip_after)
        self._misses = 0  # consecutive solves on which ``first`` fell short
        self._window = 0  # the length of the last window of ``exact``-only solves
        self._skip = 0  # solves left in the present window
        self._unpushed = False  # ``first`` has not been handed the present values yet

    def push(self) -> None:
        """``exact`` gets the values now, ``first`` at its next solve (a skipped ``first``
        is spared sending them: OSQP refactorises on a new A)."""
        self.exact.push()
        self._unpushed = True

    def reset(self) -> None:
        self.first.reset()
        self.exact.reset()
        self._misses = self._window = self._skip = 0

    def _first_solve(self, *args) -> QPResult:
        if self._unpushed:
            self.first.push()
            self._unpushed = False
        return self.first.solve(*args)

    def _missed(self) -> None:
        self._misses += 1
        if self._misses >= self.skip_after:
            self._window = min(max(2 * self._window, self.SKIP_WINDOW), self.MAX_SKIP_WINDOW)
            self._skip = self._window

    def solve(self, warm_x: np.ndarray | None = None, warm_y: np.ndarray | None = None,
              budget: int | None = None, eps: float | None = None) -> QPResult:
        ex, tried = None, ()
        if self._skip > 0:
            self._skip -= 1
            ex = self.exact.solve(warm_x, warm_y, budget, eps)
            if usable(ex, self.slack_tolerance):
                ex.events = (*ex.events, "skipped_first", "exact")
                return ex
            tried = (*ex.events, "exact")  # failed: counted, and ``first`` is asked after all
        res = self._first_solve(warm_x, warm_y, budget, eps)
        ok = res.status.converged or (budget is not None and res.status is QPStatus.MAX_ITER)
        if ok and res.prim_res <= self.refine_tolerance and np.isfinite(res.x).all():
            self._misses = self._window = self._skip = 0
            res.events = (*res.events, *tried)
            return res
        self._missed()
        if ex is None:
            ex = self.exact.solve(warm_x, warm_y, budget, eps)
            tried = (*ex.events, "exact")
        events = (*res.events, *tried)  # counted whichever answer is used
        ex.iter, ex.events = res.iter, events
        if usable(ex, self.slack_tolerance) or not usable(res, self.slack_tolerance):
            return ex
        res.events = events
        return res
