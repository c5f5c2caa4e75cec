"""Condensing of the horizon QP: the states eliminated through the dynamics rows, one
compiled forward pass over the stage values the planner has just written into the QP.

With ``x_{k+1} = A_k x_k + B_k u_k + c_k`` (the QP's dynamics rows, thesis eq. 3.13a) the
stacked states are ``X = S U + s``: ``S`` (6 (T+1), 2T) is block lower triangular (step k's
rows depend on the inputs before k) and ``s`` the free response from ``x_0``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..vehicle.dynamics import NU, NX


@njit(cache=True)
def condense_dynamics(Ax, l, index, S, s):
    """Fill ``S`` (NX (T+1), NU T) and ``s`` (NX (T+1)) from the dynamics rows of a
    :class:`~smpc_gym.planning.qp.HorizonQP` (CSC values ``Ax``, bounds ``l``, its
    :class:`~smpc_gym.planning.qp.StageIndex` ``index``): the rows read
    ``x_{k+1} - A_k x_k - B_k u_k = c_k``. Cost O(T^2 NX^2 NU)."""
    a_idx, b_idx = index.a, index.b
    r_init, r_dyn = index.rows.initial, index.rows.dynamics
    T = a_idx.shape[0]
    S[:, :] = 0.0
    for i in range(NX):
        s[i] = l[r_init + i]
    for k in range(T):
        base, nxt = NX * k, NX * (k + 1)
        for i in range(NX):
            acc = l[r_dyn + NX * k + i]
            for j in range(NX):
                p = a_idx[k, i, j]
                if p >= 0:
                    a = -Ax[p]
                    acc += a * s[base + j]
                    for c in range(NU * k):
                        S[nxt + i, c] += a * S[base + j, c]
            s[nxt + i] = acc
            for j in range(NU):
                p = b_idx[k, i, j]
                if p >= 0:
                    S[nxt + i, NU * k + j] = -Ax[p]


def empty_condensed(T: int) -> tuple[np.ndarray, np.ndarray]:
    """Work arrays (S, s) for :func:`condense_dynamics`."""
    return np.zeros((NX * (T + 1), NU * T)), np.zeros(NX * (T + 1))


@njit(cache=True)
def condensed_cost(S, s, pd, Puu, qx, qu, H, f):
    """Hessian ``H = Puu + S^T diag(pd) S`` and gradient ``f = qu + S^T (pd s + qx)`` of the
    condensed QP (state cost diagonal ``pd``), using that the states of step k depend only on
    the first NU k inputs; serial compiled loops (no BLAS threads: a multi-threaded BLAS call
    on these small matrices collapsed on a loaded 2-core host)."""
    n = Puu.shape[0]
    H[:, :] = Puu
    for j in range(n):
        f[j] = qu[j]
    for r in range(S.shape[0]):
        w = pd[r]
        g = w * s[r] + qx[r]
        width = NU * (r // NX)  # nonzero columns of this row
        for i in range(width):
            v = S[r, i]
            if v == 0.0:
                continue
            f[i] += v * g
            if w == 0.0:
                continue
            wv = w * v
            for j in range(i + 1):
                H[i, j] += wv * S[r, j]
    for i in range(n):
        for j in range(i):
            H[j, i] = H[i, j]


@njit(cache=True)
def expand_states(S, s, u, out):
    """``out = S u + s``: the stacked states of inputs ``u`` (serial, triangular)."""
    for r in range(S.shape[0]):
        acc = s[r]
        for i in range(NU * (r // NX)):
            acc += S[r, i] * u[i]
        out[r] = acc
