"""DAQP (dual active set) on the condensed horizon QP, with an exact sparse backend where the
condensed problem cannot decide.

The states are eliminated by :func:`~smpc_gym.planning.condense.condense_dynamics` and the
slacks fixed at 0, leaving the inputs (NU T variables: box bounds, rate, road, comfort and
obstacle rows). Its optimum is the slack QP's exactly when every slack's reduced cost
``q_eps + A_eps^T y`` is >= 0 (the L1 penalty exceeds the multipliers: the exact-penalty
condition); otherwise (or when the hard rows are infeasible, or DAQP fails) the full QP goes
to the fallback backend (PIQP), so the slack formulation stays exact. DAQP's working set
starts from the active rows of the multipliers it is given (the previous solve's, shifted one
step). Its multipliers cover the input, rate, road, comfort, obstacle and slack rows; the
initial-state and dynamics rows, eliminated by the condensing, get 0 (enough for DAQP's own
warm start, which reads the inequality rows only).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..condense import condense_dynamics, condensed_cost, empty_condensed, expand_states
from ..qp import BIG, HorizonQP
from .base import QPBackend, QPResult, QPStatus, require

_DAQP_INF = 1e30  # DAQP's infinite bound
_DAQP_ACTIVE, _DAQP_LOWER = 1, 2  # sense bits: in the initial working set, at its lower bound
SLACK_DUAL_TOL = 1e-6
"""A slack's reduced cost may be this far below 0 and the hard optimum still count as the soft
QP's (the L1 weight is 1e3 per metre)."""


def require_daqp():
    """The ``daqp`` module, or an ImportError naming the package that installs it."""
    return require("daqp", "solver 'daqp' needs DAQP: pip install 'smpc-gym[exact]' "
                           "(or pip install daqp)")


class DAQPBackend:
    """DAQP on the condensed QP of one :class:`HorizonQP`; ``fallback`` (a backend on the
    same QP) solves what the condensed QP cannot."""

    def __init__(self, qp: HorizonQP, fallback: QPBackend):
        self._daqp = require_daqp()
        self.qp, self.fallback = qp, fallback
        L = qp.layout
        self.S, self.s = empty_condensed(qp.T)
        iu, ier = L.inputs, L.road_slack
        self.g_rows = np.arange(L.input_rate, L.slack)
        self.box_rows = np.arange(L.input_box, L.input_rate)
        A = qp.A
        ids = sp.csc_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr),
                            shape=A.shape)[self.g_rows].tocsc()

        def part(c0, c1):
            m = ids[:, c0:c1].tocsr()
            m.sort_indices()
            gather = m.data.astype(np.int64) - 1
            return sp.csr_matrix((np.zeros(m.nnz), m.indices, m.indptr), shape=m.shape), gather

        (self._Gx, self._igx), (self._Gu, self._igu) = part(0, iu), part(iu, ier)
        Ge = ids[:, ier:].tocsc()  # the slack columns, for A_eps^T y
        Ge.sort_indices()
        self._Ge = sp.csc_matrix((np.zeros(Ge.nnz), Ge.indices, Ge.indptr), shape=Ge.shape)
        self._ige = Ge.data.astype(np.int64) - 1
        P = qp.P.tocsc()
        Pfull = (P + sp.triu(P, 1).T).toarray()
        self._pd = np.diag(Pfull)[:iu].copy()
        if np.count_nonzero(Pfull[:iu, :iu] - np.diag(self._pd)) or np.count_nonzero(
                Pfull[:iu, iu:]) or np.count_nonzero(Pfull[:ier, ier:]):
            raise ValueError("DAQPBackend needs a state cost that is diagonal and uncoupled "
                             "from inputs and slacks")
        self._puu = Pfull[iu:ier, iu:ier].copy()
        self._H, self._f = np.empty_like(self._puu), np.empty(ier - iu)
        self._y = np.zeros(L.n_rows)
        self.fallbacks = 0
        """Solves handed to the fallback (a slack needed, infeasible hard rows, DAQP trouble)."""

    def push(self) -> None:
        """Nothing to do: the condensed QP is built from the QP's values at each solve."""

    def reset(self) -> None:
        """New episode: the fallback is reset (PIQP's preconditioner set up afresh)."""
        self.fallback.reset()

    def solve(self, warm_x: np.ndarray | None = None, warm_y: np.ndarray | None = None,
              budget: int | None = None, eps: float | None = None) -> QPResult:
        """Solve the QP's present values from the working set of ``warm_y``; never raises
        (the fallback's result, with the event "exact", otherwise)."""
        error = None
        try:
            res = self._condensed(warm_y)
        except Exception as e:  # a control loop must not die of a solver failure
            res, error = None, f"daqp error: {type(e).__name__}: {e}"
        if res is not None:
            return res
        self.fallbacks += 1
        self.fallback.push()
        ex = self.fallback.solve(warm_x, warm_y, budget, eps)
        if error is not None:
            ex.detail = f"{ex.detail}, after {error}" if ex.detail else f"after {error}"
        ex.events = (*ex.events, "exact")
        return ex

    def _condensed(self, warm_y: np.ndarray | None) -> QPResult | None:
        qp, L = self.qp, self.qp.layout
        Ax, iu, ier = qp.Ax, L.inputs, L.road_slack
        if not (np.isfinite(Ax).all() and np.isfinite(qp.q).all()
                and np.isfinite(qp.l).all() and np.isfinite(qp.u).all()):
            raise ValueError("non-finite QP data")
        S, s = self.S, self.s
        condense_dynamics(Ax, qp.l, qp.index, S, s)
        q = qp.q
        H, f = self._H, self._f
        condensed_cost(S, s, self._pd, self._puu, q[:iu], q[iu:ier], H, f)
        self._Gx.data[:] = Ax[self._igx]
        self._Gu.data[:] = Ax[self._igu]
        G = self._Gx @ S + self._Gu.toarray()
        off = self._Gx @ s
        lg, ug = qp.l[self.g_rows], qp.u[self.g_rows]
        bl = np.where(lg <= -BIG / 2, -_DAQP_INF, lg - off)
        bu = np.where(ug >= BIG / 2, _DAQP_INF, ug - off)
        nb = self.box_rows.size
        upper = np.concatenate([qp.u[self.box_rows], bu])
        lower = np.concatenate([qp.l[self.box_rows], bl])
        sense = np.zeros(upper.size, dtype=np.int32)
        if warm_y is not None:
            yw = np.concatenate([warm_y[self.box_rows], warm_y[self.g_rows]])
            sense[yw > 0] = _DAQP_ACTIVE
            sense[yw < 0] = _DAQP_ACTIVE | _DAQP_LOWER
        u, _, flag, info = self._daqp.solve(H, f, G, upper, lower, sense)
        if flag not in (1, 2):
            return None  # infeasible without slack, or DAQP trouble: the exact sparse path
        lam = np.asarray(info["lam"], dtype=float)
        y = self._y.copy()
        y[self.box_rows], y[self.g_rows] = lam[:nb], lam[nb:]
        self._Ge.data[:] = Ax[self._ige]
        reduced = q[ier:] + self._Ge.T @ y[self.g_rows]
        if reduced.min(initial=0.0) < -SLACK_DUAL_TOL:
            return None  # a slack would pay: the soft QP's optimum has a slack > 0
        y[L.block("slack")] = -reduced  # the slacks' lower bounds
        x = np.zeros(L.n_vars)
        x[iu:ier] = u
        expand_states(S, s, np.ascontiguousarray(u, dtype=float), x[:iu])
        return QPResult(x=x, y=y, status=QPStatus.SOLVED, iter=0, prim_res=qp.violation(x),
                        exact_iter=int(info["iterations"]), detail="daqp")
