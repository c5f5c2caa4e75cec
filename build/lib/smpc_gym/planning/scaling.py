"""Ruiz equilibration of the QP, computed once per episode instead of once per update.

OSQP scales its problem (``D`` on the variables, ``E`` on the rows, ``c`` on the cost) with a
few Ruiz iterations on the KKT matrix; that scaling makes ADMM converge to the same accuracy
on rows of very different magnitudes (positions of 100 m next to slopes of 1e-3). But OSQP
re-runs it on EVERY ``update`` of A, which costs more than the refactorisation itself at our
size. Here the same equilibration is computed from the first problem of an episode and kept;
the planner hands OSQP the scaled values (``scaling=0`` there), and maps the solution back:
``x = D x_s``, ``y = E y_s / c``.
"""

from __future__ import annotations

from math import sqrt

import numpy as np
import scipy.sparse as sp
from numba import njit

MIN_SCALING, MAX_SCALING = 1e-4, 1e4  # OSQP's bounds on one scaling factor


@njit(cache=True)
def _limit(v):
    return 1.0 if v < MIN_SCALING else min(v, MAX_SCALING)


@njit(cache=True)
def _ruiz(p_ptr, p_row, p_val, a_ptr, a_row, a_val, q, m, iterations):
    n = p_ptr.shape[0] - 1
    P, A, q = p_val.copy(), a_val.copy(), q.copy()
    D, E, c = np.ones(n), np.ones(m), 1.0
    col, row = np.empty(n), np.empty(m)
    for _ in range(iterations):
        col[:] = 0.0
        row[:] = 0.0
        for j in range(n):
            for k in range(p_ptr[j], p_ptr[j + 1]):  # upper triangle: (i, j) and (j, i)
                v = abs(P[k])
                col[j] = max(col[j], v)
                col[p_row[k]] = max(col[p_row[k]], v)
            for k in range(a_ptr[j], a_ptr[j + 1]):
                v = abs(A[k])
                col[j] = max(col[j], v)
                row[a_row[k]] = max(row[a_row[k]], v)
        for j in range(n):
            col[j] = 1.0 / sqrt(_limit(col[j]))
        for i in range(m):
            row[i] = 1.0 / sqrt(_limit(row[i]))
        for j in range(n):
            for k in range(p_ptr[j], p_ptr[j + 1]):
                P[k] *= col[p_row[k]] * col[j]
            for k in range(a_ptr[j], a_ptr[j + 1]):
                A[k] *= row[a_row[k]] * col[j]
            q[j] *= col[j]
            D[j] *= col[j]
        for i in range(m):
            E[i] *= row[i]
        # cost scaling: mean column norm of P against the size of q
        col[:] = 0.0
        for j in range(n):
            for k in range(p_ptr[j], p_ptr[j + 1]):
                v = abs(P[k])
                col[j] = max(col[j], v)
                col[p_row[k]] = max(col[p_row[k]], v)
        cost = max(col.mean(), np.abs(q).max())
        ct = 1.0 / _limit(cost)
        P *= ct
        q *= ct
        c *= ct
    return D, E, c


def ruiz_equilibration(P_upper: sp.csc_matrix, A: sp.csc_matrix, q: np.ndarray,
                       iterations: int = 10) -> tuple[np.ndarray, np.ndarray, float]:
    """(D, E, c) such that ``c D P D``, ``E A D`` and ``c D q`` have KKT columns of about unit
    infinity norm and a cost of about unit size (OSQP's algorithm and bounds, ``iterations``
    Ruiz passes). ``P_upper`` is the upper triangle of P (OSQP's storage), both CSC."""
    P_upper, A = sp.csc_matrix(P_upper), sp.csc_matrix(A)
    D, E, c = _ruiz(P_upper.indptr.astype(np.int64), P_upper.indices.astype(np.int64),
                    P_upper.data.astype(float), A.indptr.astype(np.int64),
                    A.indices.astype(np.int64), A.data.astype(float),
                    np.asarray(q, float), A.shape[0], iterations)
    return D, E, float(c)
