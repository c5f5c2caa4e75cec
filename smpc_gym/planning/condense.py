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
def condense_dynamics(Ax, l, a_idx, b_idx, r_init, r_dyn, S, s):
    """Fill ``S`` (NX (T+1), NU T) and ``s`` (NX (T+1)) from the dynamics rows of a
    :class:`~smpc_gym.planning.qp.HorizonQP` (CSC values ``Ax``, bounds ``l``, the stage
    index maps ``a_idx`` / ``b_idx`` (T, NX, NX / NU), -1 where structurally zero): the rows
    read ``x_{k+1} - A_k x_k - B_k u_k = c_k``. Cost O(T^2 NX^2 NU)."""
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
