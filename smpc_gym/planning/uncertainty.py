"""Uncertainty propagation and chance-constraint tightening (thesis 3.1.6-3.1.7).

* Covariance: ``Sigma_{k+1} = A_k Sigma_k A_k^T + D Sigma_w D^T`` with ``Sigma_0 = 0``
  (eq. 3.14, D = I), plus the wind-forecast term ``E_k (dY/dw)^2 sigma_w,k^2 E_k^T``
  (docs/model.md, section Covariance propagation). With a stabilising feedback K
  (closed-loop paradigm) ``A_k + B_k K`` replaces ``A_k``, which keeps Sigma bounded over
  long horizons.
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
def _closed_loop_matrix(A, B, K, k, Acl):
    """Acl = A_k + B_k K in place (explicit loops: numba's @ calls BLAS, slow for 6 x 6)."""
    n, nu = A.shape[1], B.shape[2]
    for i in range(n):
        for j in range(n):
            v = A[k, i, j]
            for r in range(nu):
                v += B[k, i, r] * K[r, j]
            Acl[i, j] = v


@njit(cache=True)
def _product(X, Y, out):
    """out = X @ Y for small dense matrices (explicit loops)."""
    for i in range(X.shape[0]):
        for j in range(Y.shape[1]):
            v = 0.0
            for r in range(X.shape[1]):
                v += X[i, r] * Y[r, j]
            out[i, j] = v


@njit(cache=True)
def propagate_covariance(A, B, K, W, Sigma):
    """Fill ``Sigma`` (T+1, 6, 6) with eq. 3.14: Sigma_0 = 0, Sigma_{k+1} = Acl Sigma_k Acl^T
    + W_k, Acl = A_k + B_k K (pass K = 0 for the open-loop propagation of the thesis).
    ``W`` (T, 6, 6) is the per-step disturbance covariance."""
    T, n = A.shape[0], A.shape[1]
    Sigma[0] = 0.0
    Acl = np.empty((n, n))
    M = np.empty((n, n))
    for k in range(T):
        _closed_loop_matrix(A, B, K, k, Acl)
        _product(Acl, Sigma[k], M)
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


@njit(cache=True)
def propagate_covariance_forecast(A, B, K, Sigma_w, Ew, dt, err, c_loc, Sigma):
    """Eq. 3.14 with the wind-forecast error carried as augmented states (docs/model.md,
    section Covariance propagation).

    The error of the wind applied in step k is ``omega_k = b + g t_k + tau_k + c_k z``
    (``t_k = k dt``): a per-episode bias ``b ~ N(0, err[0]^2)``, a trend ``g ~ N(0, err[1]^2)``,
    the AR(1) turbulence error ``tau_{k+1} = phi tau_k + sigma_u sqrt(1 - phi^2) eps_k``,
    ``tau_0 = 0`` (``err[2] = sigma_u``, ``err[3] = phi``) and a location error ``z ~ N(0, 1)``
    acting through ``c_k`` (m/s). With ``a = (b, g, tau, z)``:

        x_{k+1} = Acl_k x_k + Ew_k h_k^T a_k + w_k,  a_{k+1} = F a_k + q_k,
        h_k = (1, t_k, 1, c_k), F = diag(1, 1, phi, 1),

    and the joint covariance is propagated blockwise (P_xx is ``Sigma``, P_xa its cross
    covariance with a), so Sigma carries the errors' correlation across steps instead of an
    independent term per step. ``Ew`` (T, 6) is the state response to 1 m/s of wind."""
    T, n = A.shape[0], A.shape[1]
    Sigma[0] = 0.0
    Pxa = np.zeros((n, 4))
    Paa = np.zeros((4, 4))
    Paa[0, 0], Paa[1, 1], Paa[3, 3] = err[0] * err[0], err[1] * err[1], 1.0
    phi = err[3]
    qt = err[2] * err[2] * (1.0 - phi * phi)
    fd = np.array([1.0, 1.0, phi, 1.0])
    Acl = np.empty((n, n))
    M = np.empty((n, n))
    AP = np.empty((n, 4))
    h = np.empty(4)
    Ph = np.empty(4)
    for k in range(T):
        _closed_loop_matrix(A, B, K, k, Acl)
        h[0], h[1], h[2], h[3] = 1.0, k * dt, 1.0, c_loc[k]
        for i in range(4):
            v = 0.0
            for j in range(4):
                v += Paa[i, j] * h[j]
            Ph[i] = v
        hPh = h[0] * Ph[0] + h[1] * Ph[1] + h[2] * Ph[2] + h[3] * Ph[3]
        _product(Acl, Pxa, AP)  # and the cross term Acl Pxa h below
        _product(Acl, Sigma[k], M)
        for i in range(n):
            ci = AP[i, 0] * h[0] + AP[i, 1] * h[1] + AP[i, 2] * h[2] + AP[i, 3] * h[3]
            for j in range(i, n):
                cj = AP[j, 0] * h[0] + AP[j, 1] * h[1] + AP[j, 2] * h[2] + AP[j, 3] * h[3]
                v = Sigma_w[i, j] + ci * Ew[k, j] + Ew[k, i] * cj + hPh * Ew[k, i] * Ew[k, j]
                for r in range(n):
                    v += M[i, r] * Acl[j, r]
                Sigma[k + 1, i, j] = v
                Sigma[k + 1, j, i] = v
        for i in range(n):  # Pxa' = (Acl Pxa + Ew h^T Paa) F^T
            for j in range(4):
                Pxa[i, j] = (AP[i, j] + Ew[k, i] * Ph[j]) * fd[j]
        for i in range(4):  # Paa' = F Paa F^T + Q
            for j in range(4):
                Paa[i, j] *= fd[i] * fd[j]
        Paa[2, 2] += qt
    return Sigma


@njit(cache=True)
def location_coefficients(wind_mean, wind_std, dt, err, T, out):
    """``c_k`` of :func:`propagate_covariance_forecast` from the forecast: its magnitude is the
    part of the forecast std the bias, trend and turbulence do not explain (the location
    error's RMS), its sign the slope of the forecast mean (a shifted feature moves the whole
    profile: errors on a rising and a falling flank have opposite signs); held past the
    forecast's end."""
    H = wind_mean.shape[0]
    phi2 = err[3] * err[3]
    q = 1.0
    last = 0.0
    for k in range(T):
        if k < H:
            t = k * dt
            known = err[0] * err[0] + (err[1] * t) ** 2 + err[2] * err[2] * (1.0 - q)
            loc = sqrt(max(wind_std[k] * wind_std[k] - known, 0.0))
            lo, hi = max(k - 1, 0), min(k + 1, H - 1)
            slope = wind_mean[hi] - wind_mean[lo]
            last = -loc if slope < 0.0 else loc
            q *= phi2
        out[k] = last
    return out
