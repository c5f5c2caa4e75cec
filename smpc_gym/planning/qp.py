"""The horizon QP with a FIXED sparsity pattern (MODEL.md section 5), solved by OSQP.

Decision vector ``z = [x_0 .. x_T, u_0 .. u_{T-1}, eps_road (T), eps_obs (K*T)]``. The sparse
matrices are assembled once; every control step writes new values straight into the CSC data
arrays through precomputed index maps and calls OSQP ``update`` + ``solve`` warm-started from
the shifted previous solution.

Rows (OSQP form ``l <= A z <= u``):
  initial state (6), dynamics ``x_{k+1} - A_k x_k - B_k u_k = c_k`` (6T, eq. 3.7/3.13a),
  input boxes (2T) and rates (2T, incl. the step from the last applied input, eq. 3.9),
  road bounds ``e_y +- eps <= / >= bound`` (2T, eq. 3.8 tightened), comfort bounds
  ``|r| <= a_y,max / vx`` sharing the road slack (2T), obstacle half-planes
  ``n_s s + n_e e_y + eps >= rhs`` (K T, eq. 3.21-3.23 tightened), slacks ``>= 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from ..vehicle.dynamics import EY, NU, NX, R, S

YAW_SLACK_SCALE = 0.1  # rad/s of yaw-rate bound relaxed per unit of the step's road slack
BIG = 1e9  # finite "infinity": bounds never switch type, so OSQP never re-classifies a row


@dataclass(frozen=True)
class QPWeights:
    """Cost weights (all >= 0): tracking Q, input R, input rate Rd, exact slack penalty."""

    q: tuple[float, ...] = (1.0, 0.5, 5.0, 20.0, 2.0, 0.0)
    """Diagonal of Q on [vx, vy, r, e_psi, e_y, s]."""
    q_terminal: float = 3.0
    """Factor on Q at the last step."""
    r: tuple[float, float] = (50.0, 0.1)
    """Diagonal of R on [delta_f, a_x]."""
    rd: tuple[float, float] = (2000.0, 1.0)
    """Diagonal of the input-rate weight on [delta_f, a_x] per step difference."""
    slack_linear: float = 1e3
    """Exact (L1) penalty per metre of constraint violation. 1e3 keeps it exact in practice
    (the same plan statuses as 1e4 in bench runs) while OSQP needs far fewer iterations when
    a slack is active (p99 of a T = 40, 5-obstacle step 32 -> 13 ms)."""
    slack_quadratic: float = 1e2
    """Quadratic slack penalty (keeps the QP strictly convex)."""


class HorizonQP:
    """Fixed-pattern QP over a horizon of ``T`` steps with ``K`` obstacle slots."""

    def __init__(self, T: int, K: int, weights: QPWeights, u_min, u_max, du_max,
                 eps: float = 1e-3, max_iter: int = 4000, a_pattern: np.ndarray | None = None,
                 b_pattern: np.ndarray | None = None):
        self.T, self.K, self.w = T, K, weights
        self.a_pattern = np.ones((NX, NX), bool) if a_pattern is None else np.asarray(a_pattern)
        self.b_pattern = np.ones((NX, NU), bool) if b_pattern is None else np.asarray(b_pattern)
        nx_all = NX * (T + 1)
        self.iu = nx_all
        self.ier = nx_all + NU * T
        self.ieo = self.ier + T
        self.nz = self.ieo + K * T
        self.u_min, self.u_max = np.asarray(u_min, float), np.asarray(u_max, float)
        self.du_max = np.asarray(du_max, float)
        self._build_P()
        self._build_A()
        self.q = np.zeros(self.nz)
        self.q[self.ier:] = weights.slack_linear
        self.solver = osqp.OSQP()
        self.solver.setup(self.P, self.q, self.A, self.l, self.u, verbose=False, polishing=False,
                          eps_abs=eps, eps_rel=eps, warm_starting=True, max_iter=max_iter,
                          check_termination=10, adaptive_rho=True, rho=0.1,
                          adaptive_rho_interval=25)

    # --- indices ---------------------------------------------------------------------------
    def ix(self, k: int, i: int) -> int:
        """Column of state component i at step k (0..T)."""
        return NX * k + i

    def iuu(self, k: int, j: int) -> int:
        """Column of input j at step k (0..T-1)."""
        return self.iu + NU * k + j

    # --- assembly (once) -------------------------------------------------------------------
    def _build_P(self) -> None:
        T, w = self.T, self.w
        P = sp.lil_matrix((self.nz, self.nz))
        q = np.asarray(w.q, float)
        for k in range(1, T + 1):
            f = w.q_terminal if k == T else 1.0
            for i in range(NX):
                P[self.ix(k, i), self.ix(k, i)] = 2 * f * q[i]
        r, rd = np.asarray(w.r, float), np.asarray(w.rd, float)
        for k in range(T):
            for j in range(NU):
                c = self.iuu(k, j)
                P[c, c] = 2 * r[j] + 2 * rd[j] + (2 * rd[j] if k < T - 1 else 0.0)
                if k >= 1:
                    P[self.iuu(k - 1, j), c] = -2 * rd[j]
        for c in range(self.ier, self.nz):
            P[c, c] = 2 * w.slack_quadratic
        for c in range(NX):  # x_0 is fixed by equality rows; keep P positive definite
            P[c, c] = 1e-6
        self.P = sp.triu(P).tocsc()

    def _build_A(self) -> None:
        T, K = self.T, self.K
        rows, cols, tags = [], [], []

        def add(r, c, tag=None):
            rows.append(r)
            cols.append(c)
            tags.append(tag)

        r = 0
        self.r_init = r
        for i in range(NX):
            add(r + i, self.ix(0, i), ("one",))
        r += NX
        self.r_dyn = r
        for k in range(T):
            for i in range(NX):
                add(r, self.ix(k + 1, i), ("one",))
                for j in range(NX):  # only the model's structural nonzeros
                    if self.a_pattern[i, j]:
                        add(r, self.ix(k, j), ("A", k, i, j))
                for j in range(NU):
                    if self.b_pattern[i, j]:
                        add(r, self.iuu(k, j), ("B", k, i, j))
                r += 1
        self.r_box = r
        for k in range(T):
            for j in range(NU):
                add(r, self.iuu(k, j), ("one",))
                r += 1
        self.r_rate = r
        for k in range(T):
            for j in range(NU):
                add(r, self.iuu(k, j), ("one",))
                if k > 0:
                    add(r, self.iuu(k - 1, j), ("mone",))
                r += 1
        self.r_road = r
        for k in range(T):  # upper: e_y - eps <= ub ; lower: e_y + eps >= lb
            add(r, self.ix(k + 1, EY), ("one",))
            add(r, self.ier + k, ("mone",))
            add(r + 1, self.ix(k + 1, EY), ("one",))
            add(r + 1, self.ier + k, ("one",))
            r += 2
        self.r_yaw = r
        for k in range(T):  # lateral-acceleration comfort bound on the yaw rate (soft)
            add(r, self.ix(k + 1, R), ("one",))
            add(r, self.ier + k, ("yslack",))
            add(r + 1, self.ix(k + 1, R), ("one",))
            add(r + 1, self.ier + k, ("yslack_p",))
            r += 2
        self.r_obs = r
        for j in range(K):
            for k in range(T):
                add(r, self.ix(k + 1, S), ("Os", j, k))
                add(r, self.ix(k + 1, EY), ("Oe", j, k))
                add(r, self.ieo + j * T + k, ("one",))
                r += 1
        self.r_slack = r
        for c in range(self.ier, self.nz):
            add(r, c, ("one",))
            r += 1
        self.m = r
        n = len(rows)
        ids = sp.csc_matrix((np.arange(1, n + 1, dtype=float), (rows, cols)), shape=(r, self.nz))
        pos = np.empty(n, dtype=np.int64)
        pos[ids.data.astype(np.int64) - 1] = np.arange(n)
        data = np.zeros(n)
        a_idx = np.full((T, NX, NX), -1, dtype=np.int64)  # -1: not stored (structural zero)
        b_idx = np.full((T, NX, NU), -1, dtype=np.int64)
        os_idx = np.zeros((K, T), dtype=np.int64)
        oe_idx = np.zeros((K, T), dtype=np.int64)
        for e, tag in enumerate(tags):
            p = pos[e]
            if tag[0] == "one":
                data[p] = 1.0
            elif tag[0] == "mone":
                data[p] = -1.0
            elif tag[0] == "yslack":
                data[p] = -YAW_SLACK_SCALE
            elif tag[0] == "yslack_p":
                data[p] = YAW_SLACK_SCALE
            elif tag[0] == "A":
                a_idx[tag[1], tag[2], tag[3]] = p
            elif tag[0] == "B":
                b_idx[tag[1], tag[2], tag[3]] = p
            elif tag[0] == "Os":
                os_idx[tag[1], tag[2]] = p
            else:
                oe_idx[tag[1], tag[2]] = p
        self.A = sp.csc_matrix((data, ids.indices, ids.indptr), shape=(r, self.nz))
        self.Ax = self.A.data.copy()
        self.a_idx, self.b_idx, self.os_idx, self.oe_idx = a_idx, b_idx, os_idx, oe_idx
        self.l = np.full(r, -BIG)
        self.u = np.full(r, BIG)
        self.l[self.r_box:self.r_rate] = np.tile(self.u_min, T)
        self.u[self.r_box:self.r_rate] = np.tile(self.u_max, T)
        self.l[self.r_slack:] = 0.0

    # --- per-step values -------------------------------------------------------------------
    def push(self) -> None:
        """Hand the values written into ``Ax``, ``l``, ``u``, ``q`` (by
        :func:`~smpc_gym.planning.assemble.stage_values`) to OSQP."""
        self.solver.update(q=self.q, l=self.l, u=self.u, Ax=self.Ax)

    def solve(self, warm_x: np.ndarray | None = None):
        """Solve; returns the OSQP result. ``warm_x`` is a primal warm start."""
        if warm_x is not None:
            self.solver.warm_start(x=warm_x)
        return self.solver.solve(raise_error=False)

    def split(self, z: np.ndarray):
        """(states (T+1,6), inputs (T,2), road slack (T,), obstacle slack (K,T)) of a solution."""
        T = self.T
        return (z[:self.iu].reshape(T + 1, NX), z[self.iu:self.ier].reshape(T, NU),
                z[self.ier:self.ieo], z[self.ieo:].reshape(self.K, T))

    def shifted(self, z: np.ndarray) -> np.ndarray:
        """The solution shifted one step ahead (last step repeated): the next warm start."""
        X, U, er, eo = self.split(z)
        X2 = np.vstack([X[1:], X[-1:] + (X[-1] - X[-2])])
        U2 = np.vstack([U[1:], U[-1:]])
        return np.concatenate([X2.ravel(), U2.ravel(), np.r_[er[1:], 0.0],
                               np.hstack([eo[:, 1:], np.zeros((self.K, 1))]).ravel()])

    def rebuild_matrices(self) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray, np.ndarray]:
        """(A, l, u, q) of the current values as fresh objects (for cross-checks/benchmarks)."""
        A = sp.csc_matrix((self.Ax.copy(), self.A.indices, self.A.indptr), shape=self.A.shape)
        return A, self.l.copy(), self.u.copy(), self.q.copy()
