"""Uncertainty propagation and chance-constraint tightening (thesis 3.1.6-3.1.7).

* Covariance: ``Sigma_{k+1} = A_k Sigma_k A_k^T + D Sigma_w D^T`` with ``Sigma_0 = 0``
  (eq. 3.14, D = I), plus the wind-forecast term ``E_k (dY/dw)^2 sigma_w,k^2 E_k^T``
  (MODEL.md 7). With a stabilising feedback K (closed-loop paradigm) ``A_k + B_k K`` replaces
  ``A_k``, which keeps Sigma bounded over long horizons.
* Tightening: ``P(g^T xi <= l) >= p``  ->  ``g^T z <= l - gamma``,
  ``gamma = Phi^{-1}(p) sqrt(g^T Sigma g) = sqrt(2 g^T Sigma g) erfinv(2p - 1)`` (eq. 3.19).
"""

from __future__ import annotations

from math import sqrt

import numpy as np
import scipy.linalg
from numba import njit
from scipy.special import ndtri


def risk_quantile(p: float) -> float:
    """Phi^{-1}(p) for the risk parameter p in [0.5, 1) (0 at p = 0.5: deterministic MPC)."""
    if not (0.5 <= p < 1.0):
        raise ValueError(f"risk parameter p must be in [0.5, 1), got {p!r}")
    return float(ndtri(p))


@njit(cache=True)
def propagate_covariance(A, B, K, W, Sigma):
    """Fill ``Sigma`` (T+1, 6, 6) with eq. 3.14: Sigma_0 = 0, Sigma_{k+1} = Acl Sigma_k Acl^T
    + W_k, Acl = A_k + B_k K (pass K = 0 for the open-loop propagation of the thesis).
    ``W`` (T, 6, 6) is the per-step disturbance covariance."""
    T, n, nu = A.shape[0], A.shape[1], B.shape[2]
    Sigma[0] = 0.0
    Acl = np.empty((n, n))
    M = np.empty((n, n))
    for k in range(T):  # explicit loops: numba's @ calls BLAS, slow for 6 x 6
        for i in range(n):
            for j in range(n):
                v = A[k, i, j]
                for r in range(nu):
                    v += B[k, i, r] * K[r, j]
                Acl[i, j] = v
        for i in range(n):
            for j in range(n):
                v = 0.0
                for r in range(n):
                    v += Acl[i, r] * Sigma[k, r, j]
                M[i, j] = v
        for i in range(n):
            for j in range(i, n):
                v = W[k, i, j]
                for r in range(n):
                    v += M[i, r] * Acl[j, r]
                Sigma[k + 1, i, j] = v
                Sigma[k + 1, j, i] = v
    return Sigma


@njit(cache=True)
def quadratic_form_std(n, S):
    """sqrt(n^T S n) for a 2-vector n and a 2x2 block S."""
    v = n[0] * n[0] * S[0, 0] + 2.0 * n[0] * n[1] * S[0, 1] + n[1] * n[1] * S[1, 1]
    return sqrt(max(v, 0.0))


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Discrete LQR gain K (u = K x) stabilising (A, B) with weights Q, R (DARE)."""
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
