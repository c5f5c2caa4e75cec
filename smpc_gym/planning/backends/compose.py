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

    Where ``first`` falls short on most solves (dense traffic: many active obstacle rows,
    which ADMM does not settle within its budget), its solve is wasted work. The backend keeps
    an exponential average of ``first``'s success (weight ``RATE_WEIGHT`` on the latest
    solve, 1 after :meth:`reset`); while it is below ``skip_below``, ``exact`` answers alone
    (event "skipped_first") and ``first`` is asked on every ``PROBE_EVERY``-th solve only,
    which updates the average. A burst of misses (a few hard steps among easy ones) leaves
    the average above ``skip_below``: from 1, eight misses in a row are needed at the default
    0.2 (``PlannerSettings.hybrid_skip_below``; 0 never skips). The average is the backend's
    state, cleared by :meth:`reset`, so an episode's solves depend only on the episode."""

    RATE_WEIGHT = 0.2
    PROBE_EVERY = 8

    def __init__(self, first: QPBackend, exact: QPBackend, refine_tolerance: float,
                 slack_tolerance: float, skip_below: float = 0.2):
        if not 0.0 <= skip_below < 1.0:
            raise ValueError(f"skip_below must be in [0, 1), got {skip_below!r}")
        self.first, self.exact, self.qp = first, exact, first.qp
        self.refine_tolerance, self.slack_tolerance = refine_tolerance, slack_tolerance
        self.skip_below = float(skip_below)
        self.success_rate = 1.0  # exponential average of ``first`` meeting the tolerance
        self._skipped = 0  # solves answered by ``exact`` alone since ``first`` was last asked
        self._unpushed = False  # ``first`` has not been handed the present values yet

    def push(self) -> None:
        """``exact`` gets the values now, ``first`` at its next solve (a skipped ``first``
        is spared sending them: OSQP refactorises on a new A)."""
        self.exact.push()
        self._unpushed = True

    def reset(self) -> None:
        self.first.reset()
        self.exact.reset()
        self.success_rate, self._skipped = 1.0, 0

    def _first_solve(self, *args) -> QPResult:
        if self._unpushed:
            try:
                self.first.push()
            except Exception as e:  # a control loop must not die of a solver failure
                return QPResult.unsolved(self.qp.layout,
                                         f"push failed: {type(e).__name__}: {e}")
            self._unpushed = False
        return self.first.solve(*args)

    def _skipping(self) -> bool:
        if self.success_rate >= self.skip_below or self._skipped + 1 >= self.PROBE_EVERY:
            return False
        self._skipped += 1
        return True

    def _count(self, met: bool) -> None:
        self.success_rate += self.RATE_WEIGHT * (float(met) - self.success_rate)
        self._skipped = 0

    def solve(self, warm_x: np.ndarray | None = None, warm_y: np.ndarray | None = None,
              budget: int | None = None, eps: float | None = None) -> QPResult:
        ex, tried = None, ()
        if self._skipping():
            ex = self.exact.solve(warm_x, warm_y, budget, eps)
            if usable(ex, self.slack_tolerance):
                ex.events = (*ex.events, "skipped_first", "exact")
                return ex
            tried = (*ex.events, "exact")  # failed: counted, and ``first`` is asked after all
        res = self._first_solve(warm_x, warm_y, budget, eps)
        ok = res.status.converged or (budget is not None and res.status is QPStatus.MAX_ITER)
        met = ok and res.prim_res <= self.refine_tolerance and np.isfinite(res.x).all()
        self._count(met)
        if met:
            res.events = (*res.events, *tried)
            return res
        if ex is None:
            ex = self.exact.solve(warm_x, warm_y, budget, eps)
            tried = (*ex.events, "exact")
        events = (*res.events, *tried)  # counted whichever answer is used
        ex.iter, ex.events = res.iter, events
        if usable(ex, self.slack_tolerance) or not usable(res, self.slack_tolerance):
            return ex
        res.events = events
        return res
