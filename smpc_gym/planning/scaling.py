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

import numpy as np
import scipy.sparse as sp

MIN_SCALING, MAX_SCALING = 1e-4, 1e4  # OSQP's bounds on one scaling factor


def _limit(v: np.ndarray) -> np.ndarray:
    v = np.where(v < MIN_SCALING, 1.0, v)
    return np.minimum(v, MAX_SCALING)


def ruiz_equilibration(P_upper: sp.csc_matrix, A: sp.csc_matrix, q: np.ndarray,
                       iterations: int = 10) -> tuple[np.ndarray, np.ndarray, float]:
    """(D, E, c) such that ``c D P D``, ``E A D`` and ``c D q`` have KKT columns of about unit
    infinity norm and a cost of about unit size (OSQP's algorithm, ``scaling`` iterations).

    ``P_upper`` is the upper triangle of P (OSQP's storage)."""
    P = (P_upper + sp.triu(P_upper, 1).T).tocsc()
    A = A.tocsc(copy=True)
    q = np.asarray(q, float).copy()
    n, m = P.shape[0], A.shape[0]
    D, E, c = np.ones(n), np.ones(m), 1.0
    for _ in range(iterations):
        col = np.maximum(abs(P).max(axis=0).toarray().ravel(), abs(A).max(axis=0).toarray().ravel())
        row = abs(A).max(axis=1).toarray().ravel()
        d = 1.0 / np.sqrt(_limit(col))
        e = 1.0 / np.sqrt(_limit(row))
        Dd, De = sp.diags(d), sp.diags(e)
        P = (Dd @ P @ Dd).tocsc()
        A = (De @ A @ Dd).tocsc()
        q *= d
        D *= d
        E *= e
        cost = max(float(abs(P).max(axis=0).toarray().mean()), float(np.abs(q).max()))
        ct = 1.0 / float(_limit(np.array([cost]))[0])
        P *= ct
        q *= ct
        c *= ct
    return D, E, c
