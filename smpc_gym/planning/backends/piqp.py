"""PIQP (sparse proximal interior point) on the horizon QP: exact to its tolerance.

PIQP takes ``A z = b`` (the initial-state and dynamics rows), ``h_l <= G z <= h_u`` (rates,
road, comfort and obstacle rows) and ``x_l <= z <= x_u`` (the input boxes and the slacks'
``>= 0``). The row split and the gathers from the CSC data are computed once per QP shape;
every solve only copies values. PIQP's own Ruiz preconditioner is computed at its set-up and
reused on every ``update`` (``preconditioner_reuse_on_update``); :meth:`PIQPBackend.reset`
drops it, so it is fixed by the first QP of an episode. PIQP has no warm start: every solve
starts from its own initial point, which is why a solve is deterministic given the episode.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..qp import BIG, HorizonQP
from .base import QPResult, QPStatus, require

STATUS = {"PIQP_SOLVED": QPStatus.SOLVED, "PIQP_MAX_ITER_REACHED": QPStatus.MAX_ITER,
          "PIQP_PRIMAL_INFEASIBLE": QPStatus.PRIMAL_INFEASIBLE,
          "PIQP_DUAL_INFEASIBLE": QPStatus.DUAL_INFEASIBLE}
"""PIQP's statuses by name; every other one (numerics, invalid settings, unsolved) is
:attr:`QPStatus.UNSOLVED`."""


def require_piqp():
    """The ``piqp`` module, or an ImportError naming the package that installs it."""
    return require("piqp", "solver 'piqp' / 'hybrid' needs PIQP (a dependency of smpc-gym): "
                           "pip install piqp")


def row_gather(qp: HorizonQP, rows: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    """The rows ``rows`` of the QP's A as a CSC matrix with zero values, and where each of its
    entries sits in A's CSC data (``Ax[gather]`` fills it)."""
    A = qp.A
    ids = sp.csc_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr),
                        shape=A.shape)[rows].tocsc()
    ids.sort_indices()
    gather = ids.data.astype(np.int64) - 1
    return sp.csc_matrix((np.zeros(ids.nnz), ids.indices, ids.indptr), shape=ids.shape), gather


class PIQPBackend:
    """PIQP on one :class:`HorizonQP`: set up at the first solve after :meth:`reset`,
    ``update`` of the values after that. ``eps``: PIQP's absolute tolerance (the relative one
    is a tenth of it)."""

    def __init__(self, qp: HorizonQP, eps: float = 1e-8, max_iter: int = 100):
        self._piqp = require_piqp()
        self.qp, self.eps, self.max_iter = qp, float(eps), int(max_iter)
        L = qp.layout
        self.eq_rows = np.arange(L.initial, L.input_box)
        self.g_rows = np.arange(L.input_rate, L.slack)
        self._Ae, self._ia = row_gather(qp, self.eq_rows)
        self._Ge, self._ig = row_gather(qp, self.g_rows)
        self._xl = np.full(L.n_vars, -np.inf)
        self._xu = np.full(L.n_vars, np.inf)
        self._xl[L.road_slack:] = 0.0  # slacks >= 0
        self._solver = None
        self._y = np.zeros(L.n_rows)

    def push(self) -> None:
        """Nothing to do: PIQP reads the QP's values at its solve."""

    def reset(self) -> None:
        """Forget the preconditioner: the next solve sets PIQP up afresh from its QP."""
        self._solver = None

    def _data(self):
        qp, L = self.qp, self.qp.layout
        self._Ae.data[:] = qp.Ax[self._ia]
        self._Ge.data[:] = qp.Ax[self._ig]
        hl, hu = qp.l[self.g_rows].copy(), qp.u[self.g_rows].copy()
        hl[hl <= -BIG / 2] = -np.inf
        hu[hu >= BIG / 2] = np.inf
        # a void obstacle row (n = 0, rhs = -BIG) reads eps_obs >= -BIG: always met. PIQP
        # zeroes and reports rows without any finite bound, and a far finite bound costs it
        # iterations, so the row gets eps_obs >= -1 (met by every eps_obs >= 0) instead
        hl[np.isinf(hl) & np.isinf(hu)] = -1.0
        box, inputs = L.block("input_box"), L.block("inputs")
        self._xl[inputs] = qp.l[box]
        self._xu[inputs] = qp.u[box]
        return qp.l[self.eq_rows], hl, hu

    def solve(self, warm_x: np.ndarray | None = None, warm_y: np.ndarray | None = None,
              budget: int | None = None, eps: float | None = None) -> QPResult:
        """Solve the QP's present values to PIQP's tolerance (the arguments are ignored: PIQP
        neither warm-starts nor stops early). Never raises."""
        qp, L = self.qp, self.qp.layout
        try:
            b, hl, hu = self._data()
            if not (np.isfinite(qp.Ax).all() and np.isfinite(qp.q).all()
                    and np.isfinite(b).all()):
                raise ValueError("non-finite QP data")
            if self._solver is None:
                piqp = self._piqp
                s = piqp.SparseSolver()
                s.settings.kkt_solver = piqp.KKTSolver.sparse_ldlt_cond
                s.settings.preconditioner_reuse_on_update = True
                s.settings.eps_abs, s.settings.eps_rel = self.eps, 0.1 * self.eps
                s.settings.max_iter = self.max_iter
                s.setup(qp.P, qp.q, self._Ae, b, self._Ge, hl, hu, self._xl, self._xu)
                self._solver = s
            else:  # P is fixed per QP (HorizonQP.set_first_input moves only q and bounds)
                self._solver.update(c=qp.q, A=self._Ae, b=b, G=self._Ge, h_l=hl, h_u=hu,
                                    x_l=self._xl, x_u=self._xu)
            status = self._solver.solve()
            r = self._solver.result
            x = np.array(r.x, dtype=float)
            y = self._y.copy()  # y > 0 on an active upper bound
            y[self.eq_rows] = r.y
            y[self.g_rows] = np.asarray(r.z_u) - np.asarray(r.z_l)
            zb = np.asarray(r.z_bu) - np.asarray(r.z_bl)
            y[L.block("input_box")] = zb[L.block("inputs")]
            y[L.block("slack")] = zb[L.road_slack:]
            name = str(status.name)
            st, it = STATUS.get(name, QPStatus.UNSOLVED), int(r.info.iter)
            detail = "" if st is QPStatus.SOLVED else name
        except Exception as e:  # a control loop must not die of a solver failure
            self._solver = None  # set up afresh next time
            x, y = np.full(L.n_vars, np.nan), np.zeros(L.n_rows)
            st, detail, it = QPStatus.UNSOLVED, f"piqp error: {type(e).__name__}: {e}", 0
        return QPResult(x=x, y=y, status=st, iter=0, prim_res=qp.violation(x), exact_iter=it,
                        detail=detail)
