"""OSQP (ADMM) on the horizon QP, pre-scaled by our own Ruiz equilibration.

OSQP's own scaling would be recomputed on every update of A (:mod:`..scaling`); here it is
computed from the first QP after :meth:`OSQPBackend.reset` and kept for the episode, and OSQP
is set up with ``scaling=0``. The matrix values are sent (and the KKT matrix refactorised)
only when ``Ax`` changed since the last push: a re-solve on the same linearisation with
another tightening only moves the bounds. Only osqp-python's public API is used.
"""

from __future__ import annotations

import numpy as np
import osqp

from ..qp import HorizonQP
from ..scaling import ruiz_equilibration
from .base import QPResult, QPStatus

RHO0 = 0.1  # OSQP's initial ADMM step size (adaptive rho moves it during a solve)
STATUS = {int(k): v for k, v in {
          osqp.SolverStatus.OSQP_SOLVED: QPStatus.SOLVED,
          osqp.SolverStatus.OSQP_SOLVED_INACCURATE: QPStatus.SOLVED_INACCURATE,
          osqp.SolverStatus.OSQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
          osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: QPStatus.PRIMAL_INFEASIBLE,
          osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: QPStatus.PRIMAL_INFEASIBLE,
          osqp.SolverStatus.OSQP_DUAL_INFEASIBLE: QPStatus.DUAL_INFEASIBLE,
          osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE: QPStatus.DUAL_INFEASIBLE}.items()}
"""OSQP's statuses by name; every other one (time limit, non-convex, interrupted,
unsolved) is :attr:`QPStatus.UNSOLVED`."""


class OSQPBackend:
    """OSQP on one :class:`HorizonQP`: absolute and relative tolerance ``eps``, at most
    ``max_iter`` ADMM iterations per solve unless a solve gives a ``budget``."""

    def __init__(self, qp: HorizonQP, eps: float = 1e-3, max_iter: int = 4000):
        self.qp, self.eps, self.max_iter = qp, float(eps), int(max_iter)
        self.solver = osqp.OSQP()
        # copies: osqp-python keeps the matrices it is set up with and overwrites their data
        # on every update (for its derivatives); the QP's P and A are shared by shape
        self.solver.setup(qp.P.copy(), qp.q.copy(), qp.A.copy(), qp.l.copy(), qp.u.copy(),
                          verbose=False, polishing=False,
                          eps_abs=self.eps, eps_rel=self.eps, warm_starting=True,
                          max_iter=self.max_iter, check_termination=5, adaptive_rho=True,
                          rho=RHO0, adaptive_rho_interval=10, scaling=0)
        self._settings = (self.max_iter, self.eps)
        A = qp.A
        self._row_of = A.indices.astype(np.int64)
        self._col_of = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        self._prow_of = qp.P.indices.astype(np.int64)
        self._pcol_of = np.repeat(np.arange(A.shape[1]), np.diff(qp.P.indptr))
        self._scaling: tuple[np.ndarray, np.ndarray, float] | None = None  # (D, E, c)
        self._pushed_Ax: np.ndarray | None = None

    def update_matrices(self, Px: np.ndarray | None, Ax: np.ndarray,
                        **vectors: np.ndarray) -> None:
        """Send scaled matrix values to OSQP (P only when given; it is constant per QP), and
        any scaled ``q`` / ``l`` / ``u`` with them."""
        self.solver.update(Ax=Ax, **({} if Px is None else {"Px": Px}), **vectors)

    def _calibrate(self) -> None:
        """Ruiz scaling (D, E, c) from the present problem; P (constant) is rescaled once."""
        qp = self.qp
        D, E, c = ruiz_equilibration(qp.P, qp.A_now, qp.q)
        self._scaling = (D, E, c)
        self._a_scale = E[self._row_of] * D[self._col_of]
        self.update_matrices(c * D[self._prow_of] * D[self._pcol_of] * qp.P.data,
                             qp.Ax * self._a_scale)

    def push(self) -> None:
        """Hand the QP's values to OSQP, scaled; ``Ax`` only if it changed. The first push
        after :meth:`reset` fixes the scaling."""
        qp = self.qp
        matrix = self._pushed_Ax is None or not np.array_equal(qp.Ax, self._pushed_Ax)
        if matrix:
            self._pushed_Ax = qp.Ax.copy()
        if self._scaling is None:
            self._calibrate()  # sends P and A, scaled
            matrix = False
        D, E, c = self._scaling
        vectors = {"q": (c * D) * qp.q, "l": E * qp.l, "u": E * qp.u}
        if matrix:  # one call: the wrapper's per-call work is paid once
            self.update_matrices(None, qp.Ax * self._a_scale, **vectors)
        else:
            self.solver.update(**vectors)

    def reset(self) -> None:
        """Cold start: zero primal / dual iterates, the initial rho (adaptive rho moves it) and
        a new scaling at the next push."""
        L = self.qp.layout
        self.solver.warm_start(x=np.zeros(L.n_vars), y=np.zeros(L.n_rows))
        self.solver.update_settings(rho=RHO0)
        self._scaling = None

    def solve(self, warm_x: np.ndarray | None = None, warm_y: np.ndarray | None = None,
              budget: int | None = None, eps: float | None = None) -> QPResult:
        """At most ``budget`` ADMM iterations (default ``max_iter``) to tolerance ``eps``
        (default the set-up's). Without a warm start OSQP goes on from its last iterate."""
        if self._scaling is None:  # nothing pushed since the set-up or reset()
            return QPResult.unsolved(self.qp.layout,
                                     "solve() before push(): no values to solve")
        D, E, c = self._scaling
        settings = (self.max_iter if budget is None else int(budget),
                    self.eps if eps is None else float(eps))
        try:
            if settings != self._settings:
                self.solver.update_settings(max_iter=settings[0], eps_abs=settings[1],
                                            eps_rel=settings[1])
                self._settings = settings
            if warm_x is not None or warm_y is not None:
                self.solver.warm_start(x=None if warm_x is None else warm_x / D,
                                       y=None if warm_y is None else warm_y * (c / E))
            r = self.solver.solve(raise_error=False)
            x, y = D * r.x, (E / c) * r.y
            status = STATUS.get(int(r.info.status_val), QPStatus.UNSOLVED)
            words = str(r.info.status)  # OSQP's own, where it says more than the status
            detail = "" if words == status.value else words
            it = r.info.iter
        except Exception as e:  # a control loop must not die of a solver failure
            L = self.qp.layout
            x, y = np.full(L.n_vars, np.nan), np.zeros(L.n_rows)
            status, detail, it = QPStatus.UNSOLVED, f"osqp error: {type(e).__name__}: {e}", 0
        return QPResult(x=x, y=y, status=status, iter=int(it), prim_res=self.qp.violation(x),
                        detail=detail)
