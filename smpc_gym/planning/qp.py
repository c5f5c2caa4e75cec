"""The horizon QP with a FIXED sparsity pattern (docs/model.md, section The QP): the problem,
not its solver.

The layout (which column and row holds what) is :class:`~smpc_gym.planning.layout.QPLayout`.
The sparse matrices are assembled once per shape; every control step the compiled value pass
(:mod:`.assemble`) writes new values straight into the CSC data array ``Ax`` and the vectors
``l``, ``u``, ``q`` through the index maps of :attr:`HorizonQP.index`. A backend
(:mod:`.backends`) hands those values to its solver.

Rows (form ``l <= A z <= u``): initial state, dynamics ``x_{k+1} - A_k x_k - B_k u_k = c_k``
(eq. 3.7/3.13a), input boxes and rates (incl. the step from the last applied input, eq. 3.9),
road bounds ``e_y +- eps <= / >= bound`` (eq. 3.8 tightened), comfort bounds
``|r| <= a_y,max / vx`` sharing the road slack, obstacle half-planes
``n_s s + n_e e_y + eps >= rhs`` (eq. 3.21-3.23 tightened), slacks ``>= 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from numba import njit

from ..vehicle.dynamics import EY, NU, NX, R, S
from .layout import QPLayout, RowOffsets

YAW_SLACK_SCALE = 0.1  # rad/s of yaw-rate bound relaxed per unit of the step's road slack
PIN_BAND = 1e-5  # half width (rad, m/s^2) of a pinned first input's box (set_first_input)
BIG = 1e9  # finite "infinity": bounds never switch type, so a solver never re-classifies a row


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
    """Exact (L1) penalty per metre of constraint violation (cost per m). Large enough that a
    feasible problem's solution has zero slack, small enough that ADMM converges quickly when
    a slack is active."""
    slack_quadratic: float = 1e2
    """Quadratic slack penalty (keeps the QP strictly convex)."""


class StageIndex(NamedTuple):
    """Where the value pass writes the stage matrices and obstacle normals in ``Ax``, and the
    row offsets (for :func:`~smpc_gym.planning.assemble.stage_values`)."""

    a: np.ndarray
    """(T, NX, NX) position of -A_k[i, j] in ``Ax``; -1: a structural zero, not stored."""
    b: np.ndarray
    """(T, NX, NU) position of -B_k[i, j] in ``Ax``; -1: not stored."""
    obstacle_s: np.ndarray
    """(K, T) position of an obstacle row's coefficient on s."""
    obstacle_ey: np.ndarray
    """(K, T) position of an obstacle row's coefficient on e_y."""
    rows: RowOffsets


class QPValues(NamedTuple):
    """The per-step values of a :class:`HorizonQP` (views of its arrays)."""

    Ax: np.ndarray
    l: np.ndarray
    u: np.ndarray
    q: np.ndarray


@njit(cache=True)
def _violation(indptr, indices, data, x, lo, up):
    """max_i dist((A x)_i, [lo_i, up_i]) for A in CSC form (inf if not finite)."""
    Az = np.zeros(lo.shape[0])
    for j in range(x.shape[0]):
        for k in range(indptr[j], indptr[j + 1]):
            Az[indices[k]] += data[k] * x[j]
    worst = 0.0
    for i in range(Az.shape[0]):
        if not np.isfinite(Az[i]):
            return np.inf
        worst = max(worst, lo[i] - Az[i], Az[i] - up[i])
    return worst


_SHARED = ("P", "A", "index")  # read-only parts of a template
_TEMPLATES: dict[tuple, dict] = {}  # (T, K, weights, bounds, patterns) -> assembled pattern


class HorizonQP:
    """Fixed-pattern QP over a horizon of ``T`` steps with ``K`` obstacle slots: the matrices
    P (constant) and A (pattern fixed, values ``Ax`` written per step), the bounds ``l``,
    ``u`` and the linear cost ``q``, laid out as :attr:`layout` says."""

    def __init__(self, T: int, K: int, weights: QPWeights, u_min, u_max, du_max,
                 a_pattern: np.ndarray | None = None, b_pattern: np.ndarray | None = None,
                 first_weight: np.ndarray | None = None):
        self.T, self.K, self.w = T, K, weights
        self.layout = QPLayout(T, K)
        self.first_weight = None if first_weight is None else np.asarray(first_weight, float)
        """u_0's input weight (delta_f, a_x) in place of ``weights.r``: the distance weight W of
        :meth:`set_first_input` (``target``), built into P once. None: ``weights.r``."""
        self.a_pattern = np.ones((NX, NX), bool) if a_pattern is None else np.asarray(a_pattern)
        self.b_pattern = np.ones((NX, NU), bool) if b_pattern is None else np.asarray(b_pattern)
        self.u_min, self.u_max = np.asarray(u_min, float), np.asarray(u_max, float)
        self.du_max = np.asarray(du_max, float)
        key = (T, K, weights, tuple(self.u_min), tuple(self.u_max), self.a_pattern.tobytes(),
               self.b_pattern.tobytes(),
               None if first_weight is None else tuple(self.first_weight))
        tpl = _TEMPLATES.get(key)
        if tpl is None:  # assemble once per process and shape; later QPs copy the values
            self.P = self._build_P()
            self.A, self.index, Ax, lo, up = self._build_A()
            for v in self.index[:4]:  # shared by every QP of this shape
                v.setflags(write=False)
            _TEMPLATES[key] = {"P": self.P, "A": self.A, "index": self.index,
                               "Ax": Ax, "l": lo, "u": up}
        else:
            self.P, self.A, self.index = tpl["P"], tpl["A"], tpl["index"]
        self.Ax = _TEMPLATES[key]["Ax"].copy()
        self.l, self.u = _TEMPLATES[key]["l"].copy(), _TEMPLATES[key]["u"].copy()
        self.q = np.zeros(self.layout.n_vars)
        self.q[self.layout.road_slack:] = weights.slack_linear
        self.values = QPValues(self.Ax, self.l, self.u, self.q)
        """The arrays the value pass writes (the same objects as ``Ax``, ``l``, ``u``, ``q``)."""
        self._first_q: np.ndarray | None = None  # the distance term's part of u_0's q
        self._dual_maps: dict[tuple[int, bool], np.ndarray] = {}  # shifted_dual's gathers
        L = self.layout
        self._shift_x = self._shift_index(np.arange(L.n_vars), [  # shifted's gather
            (0, NX, T + 1, "repeat"), (L.inputs, NU, T, "repeat"),
            *((L.road_slack + j * T, 1, T, "zero") for j in range(K + 1))])

    @property
    def A_now(self) -> sp.csc_matrix:
        """A with the values of the last write (shares ``Ax``: no copy)."""
        return sp.csc_matrix((self.Ax, self.A.indices, self.A.indptr), shape=self.A.shape,
                             copy=False)

    # --- assembly (once) -------------------------------------------------------------------
    def _build_P(self) -> sp.csc_matrix:
        T, w, L = self.T, self.w, self.layout
        P = sp.lil_matrix((L.n_vars, L.n_vars))
        q = np.asarray(w.q, float)
        for k in range(1, T + 1):
            f = w.q_terminal if k == T else 1.0
            for i in range(NX):
                P[L.state(k, i), L.state(k, i)] = 2 * f * q[i]
        r, rd = np.asarray(w.r, float), np.asarray(w.rd, float)
        r0 = r if self.first_weight is None else self.first_weight
        for k in range(T):
            for j in range(NU):
                c = L.input(k, j)
                rk = r0[j] if k == 0 else r[j]
                P[c, c] = 2 * rk + 2 * rd[j] + (2 * rd[j] if k < T - 1 else 0.0)
                if k >= 1:
                    P[L.input(k - 1, j), c] = -2 * rd[j]
        for c in range(L.road_slack, L.n_vars):
            P[c, c] = 2 * w.slack_quadratic
        for c in range(NX):  # x_0 is fixed by equality rows; keep P positive definite
            P[c, c] = 1e-6
        return sp.triu(P).tocsc()

    def _build_A(self):
        """A's pattern with its constant entries, the index maps of the per-step entries, and
        the constant bounds, row block by row block in :class:`QPLayout`'s order."""
        T, K, L = self.T, self.K, self.layout
        rows, cols, tags = [], [], []

        def add(r, c, tag=None):
            rows.append(r)
            cols.append(c)
            tags.append(tag)

        for i in range(NX):
            add(L.initial + i, L.state(0, i), ("one",))
        r = L.dynamics
        for k in range(T):
            for i in range(NX):
                add(r, L.state(k + 1, i), ("one",))
                for j in range(NX):  # only the model's structural nonzeros
                    if self.a_pattern[i, j]:
                        add(r, L.state(k, j), ("A", k, i, j))
                for j in range(NU):
                    if self.b_pattern[i, j]:
                        add(r, L.input(k, j), ("B", k, i, j))
                r += 1
        for k in range(T):
            for j in range(NU):
                add(L.input_box + NU * k + j, L.input(k, j), ("one",))
        for k in range(T):
            for j in range(NU):
                add(L.input_rate + NU * k + j, L.input(k, j), ("one",))
                if k > 0:
                    add(L.input_rate + NU * k + j, L.input(k - 1, j), ("mone",))
        for k in range(T):  # upper: e_y - eps <= ub ; lower: e_y + eps >= lb
            r = L.road + 2 * k
            add(r, L.state(k + 1, EY), ("one",))
            add(r, L.road_slack + k, ("mone",))
            add(r + 1, L.state(k + 1, EY), ("one",))
            add(r + 1, L.road_slack + k, ("one",))
        for k in range(T):  # lateral-acceleration comfort bound on the yaw rate (soft)
            r = L.comfort + 2 * k
            add(r, L.state(k + 1, R), ("one",))
            add(r, L.road_slack + k, ("yslack",))
            add(r + 1, L.state(k + 1, R), ("one",))
            add(r + 1, L.road_slack + k, ("yslack_p",))
        for j in range(K):
            for k in range(T):
                r = L.obstacle + j * T + k
                add(r, L.state(k + 1, S), ("Os", j, k))
                add(r, L.state(k + 1, EY), ("Oe", j, k))
                add(r, L.obstacle_slack + j * T + k, ("one",))
        for c in range(L.road_slack, L.n_vars):
            add(L.slack + c - L.road_slack, c, ("one",))
        m, n = L.n_rows, len(rows)
        assert max(rows) == m - 1 and max(cols) == L.n_vars - 1
        ids = sp.csc_matrix((np.arange(1, n + 1, dtype=float), (rows, cols)),
                            shape=(m, L.n_vars))
        pos = np.empty(n, dtype=np.int64)
        pos[ids.data.astype(np.int64) - 1] = np.arange(n)
        data = np.zeros(n)
        a_idx = np.full((T, NX, NX), -1, dtype=np.int64)  # -1: not stored (structural zero)
        b_idx = np.full((T, NX, NU), -1, dtype=np.int64)
        os_idx = np.zeros((K, T), dtype=np.int64)
        oe_idx = np.zeros((K, T), dtype=np.int64)
        constant = {"one": 1.0, "mone": -1.0, "yslack": -YAW_SLACK_SCALE,
                    "yslack_p": YAW_SLACK_SCALE}
        for e, tag in enumerate(tags):
            p = pos[e]
            if tag[0] in constant:
                data[p] = constant[tag[0]]
            elif tag[0] == "A":
                a_idx[tag[1], tag[2], tag[3]] = p
            elif tag[0] == "B":
                b_idx[tag[1], tag[2], tag[3]] = p
            elif tag[0] == "Os":
                os_idx[tag[1], tag[2]] = p
            else:
                oe_idx[tag[1], tag[2]] = p
        A = sp.csc_matrix((data, ids.indices, ids.indptr), shape=(m, L.n_vars))
        lo, up = np.full(m, -BIG), np.full(m, BIG)
        box = L.block("input_box")
        lo[box], up[box] = np.tile(self.u_min, T), np.tile(self.u_max, T)
        lo[L.block("slack")] = 0.0
        index = StageIndex(a_idx, b_idx, os_idx, oe_idx, L.rows())
        return A, index, A.data.copy(), lo, up

    # --- the first input (the safety filter, smpc_gym/agents/safety_filter.py) -------------
    def set_first_input(self, pin: np.ndarray | None = None,
                        target: np.ndarray | None = None) -> None:
        """Constrain or re-weight u_0 = (delta_f [rad], a_x [m/s^2]) from the next write on.

        ``pin``: u_0 held in the box ``pin +- PIN_BAND`` (the box rows' bounds). ``target``:
        u_0's cost is ``||u_0 - target||^2_W`` with W = :attr:`first_weight` (a QP built with
        one), through ``q`` alone: ``W target^2`` is a constant, ``u_0^T W u_0`` is in P from
        the set-up. Neither: the QP's own problem. P never changes."""
        lo, hi = self.layout.input_box, self.layout.input_box + NU
        if pin is not None:  # a band of PIN_BAND, not an equality: interior-point solvers
            # (PIQP) and ADMM both slow down tenfold on a box with no interior
            c = np.clip(np.asarray(pin, float), self.u_min + PIN_BAND, self.u_max - PIN_BAND)
            self.l[lo:hi], self.u[lo:hi] = c - PIN_BAND, c + PIN_BAND
        else:
            self.l[lo:hi], self.u[lo:hi] = self.u_min, self.u_max
        self._first_q = None
        if target is not None:
            if self.first_weight is None:
                raise ValueError("set_first_input(target=...) needs a QP built with "
                                 "first_weight (the distance weight W)")
            self._first_q = -2.0 * self.first_weight * np.asarray(target, float)

    def apply_first_input(self) -> None:
        """Add the distance term's linear part ``-2 W target`` to u_0's entries of ``q`` (call
        after each write of the stage values, which rewrite them)."""
        if self._first_q is not None:
            iu = self.layout.inputs
            self.q[iu:iu + NU] += self._first_q

    # --- solutions -------------------------------------------------------------------------
    def violation(self, x: np.ndarray) -> float:
        """Largest violation of ``l <= A x <= u`` by ``x`` (inf if not finite), in the rows'
        own units (m, m/s, rad)."""
        return _violation(self.A.indptr, self.A.indices, self.Ax, x, self.l, self.u)

    def split(self, z: np.ndarray):
        """(states (T+1,6), inputs (T,2), road slack (T,), obstacle slack (K,T)) of a solution."""
        return self.layout.split(z)

    def shifted(self, z: np.ndarray) -> np.ndarray:
        """The solution shifted one step ahead (the last state extrapolated, the last input
        repeated, the last slacks 0): the next primal warm start."""
        out = np.append(z, 0.0)[self._shift_x]
        n = self.layout.inputs
        out[n - NX:n] = 2.0 * z[n - NX:n] - z[n - 2 * NX:n - NX]  # extrapolate the last state
        return out

    def shifted_dual(self, y: np.ndarray, K_prev: int, same_obstacles: bool) -> np.ndarray:
        """The multipliers ``y`` of the previous solve (a QP with ``K_prev`` obstacle slots)
        shifted one step ahead, per row block (last step repeated): the dual warm start of the
        next solve. The obstacle rows keep theirs only if the same obstacles fill the same
        slots (else 0); the initial-state rows take the old first dynamics rows'."""
        key = (K_prev, same_obstacles and K_prev == self.K)
        if key not in self._dual_maps:
            T, keep, L = self.T, key[1], self.layout
            slack_prev = QPLayout(T, K_prev).slack  # the previous QP's slack rows start here
            src = np.full(L.n_rows, -1)
            src[:NX] = np.arange(L.dynamics, L.dynamics + NX)
            blocks = [(L.dynamics, NX), (L.input_box, NU), (L.input_rate, NU), (L.road, 2),
                      (L.comfort, 2)]
            for r0, w in blocks:
                src[r0:r0 + w * T] = self._shift_index(np.arange(r0, r0 + w * T), [
                    (0, w, T, "repeat")])
            src[L.slack:L.slack + T] = self._shift_index(
                np.arange(slack_prev, slack_prev + T), [(0, 1, T, "repeat")])
            if keep:
                for j in range(self.K):
                    for dst, s0 in ((L.obstacle + j * T, L.obstacle + j * T),
                                    (L.slack + T + j * T, slack_prev + T + j * T)):
                        src[dst:dst + T] = self._shift_index(np.arange(s0, s0 + T),
                                                             [(0, 1, T, "repeat")])
            self._dual_maps[key] = src
        return np.append(y, 0.0)[self._dual_maps[key]]

    @staticmethod
    def _shift_index(idx: np.ndarray, blocks) -> np.ndarray:
        """Gather index shifting each block of ``n`` steps of width ``w`` (starting at ``start``
        within ``idx``) one step ahead; the last step is repeated or, for "zero", points at -1
        (the 0 appended to the gathered vector)."""
        out = idx.copy()
        for start, w, n, last in blocks:
            seg = idx[start:start + w * n]
            new = np.empty_like(seg)
            new[:w * (n - 1)] = seg[w:]
            new[w * (n - 1):] = seg[w * (n - 1):] if last == "repeat" else -1
            out[start:start + w * n] = new
        return out

    def rebuild_matrices(self) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray, np.ndarray]:
        """(A, l, u, q) of the current values as fresh objects (for cross-checks/benchmarks)."""
        A = sp.csc_matrix((self.Ax.copy(), self.A.indices, self.A.indptr), shape=self.A.shape)
        return A, self.l.copy(), self.u.copy(), self.q.copy()
