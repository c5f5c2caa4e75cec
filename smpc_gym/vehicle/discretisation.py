"""Exact zero-order-hold discretisation of a linear(ised) model (docs/model.md, section
Discretisation).

The thesis discretises its LPV model with forward Euler (eq. 3.7): ``A = I + A_c dt``. At
dt = 0.05 s the lateral modes have dt lambda of about -0.45, where Euler gives 0.55 and the
true transition exp(-0.45) = 0.64: a plan's predicted mean then drifts from the plant's by
several of its own standard deviations. The plant holds input and wind over the control step
(zero-order hold), so the exact discrete model of ``x' = J x + G v`` (``v`` held) is

    x_{k+1} = Phi x_k + Gamma v_k,   Phi = exp(J dt),   Gamma = int_0^dt exp(J t) dt G,

both read off ``exp([[J, G], [0, 0]] dt) = [[Phi, Gamma], [0, I]]``, computed here by scaling
and squaring with a Taylor series (Higham, "The scaling and squaring method for the matrix
exponential revisited", 2005), compiled and allocation-light: it runs at every horizon step.
"""

from __future__ import annotations

from math import sqrt

import numpy as np
from numba import njit

_TAYLOR_ORDER = 8  # with rho(J h) <= 0.5: truncation 0.5^9 / 9! ~ 5e-9 relative
_SCALE_TARGET = 0.5
_N = 6  # the state dimension of the road-aligned bicycle model


@njit(cache=True)
def _spectral_scale(J):
    """A cheap estimate of the spectral radius of J (1/s): the largest diagonal entry plus the
    largest geometric mean of a symmetric pair of couplings (balanced Gershgorin). Unlike a
    norm it ignores the lopsided unit coupling ``vy' = -vx r`` that is not a fast mode."""
    n = _N
    d = 0.0
    c = 0.0
    for i in range(n):
        d = max(d, abs(J[i, i]))
        for j in range(i + 1, n):
            c = max(c, sqrt(abs(J[i, j] * J[j, i])))
    return d + c


@njit(cache=True)
def zoh_work(m):
    """Scratch buffers for :func:`zoh_discretise_into` with ``m`` input columns."""
    return np.empty((3, _N, _N)), np.empty((_N, m))


@njit(cache=True)
def zoh_discretise(J, G, dt, Phi, Gamma):
    """Fill ``Phi`` (6, 6) = exp(J dt) and ``Gamma`` (6, m) = int_0^dt exp(J t) dt G in place.

    ``J`` (6, 6) continuous state matrix (1/s), ``G`` (6, m) continuous input columns (held
    over the step: inputs, a constant affine term, a wind force), ``dt`` (s). Taylor series
    of order 8 on dt / 2^s, s chosen so the step's spectral scale is <= 0.5, then s squarings
    (``[[P, Q], [0, I]]^2 = [[P P, P Q + Q], [0, I]]``): relative error below 1e-6 on the
    vehicle models, checked against scipy.linalg.expm in the tests."""
    work, gwork = zoh_work(G.shape[1])
    zoh_discretise_into(J, G, dt, Phi, Gamma, work, gwork)


@njit(cache=True)
def zoh_discretise_into(J, G, dt, Phi, Gamma, work, gwork):
    """:func:`zoh_discretise` with caller-owned scratch (:func:`zoh_work`): no allocation,
    for the per-horizon-step loops of the planner."""
    n, m = _N, G.shape[1]  # a compile-time n lets LLVM unroll the 6 x 6 products
    rho = _spectral_scale(J) * dt
    squarings = 0
    while rho > _SCALE_TARGET and squarings < 30:
        rho *= 0.5
        squarings += 1
    h = dt / 2.0 ** squarings
    term, tmp, psi = work[0], work[1], work[2]  # psi = sum_k (J h)^k / (k + 1)!
    for i in range(n):
        for j in range(n):
            e = 1.0 if i == j else 0.0
            term[i, j] = J[i, j] * h
            Phi[i, j] = e + term[i, j]
            psi[i, j] = e + 0.5 * term[i, j]
    fact = 1.0
    for k in range(2, _TAYLOR_ORDER + 1):
        fact *= k
        c_phi = 1.0 / fact
        c_psi = c_phi / (k + 1)
        for i in range(n):
            for j in range(n):
                v = 0.0
                for r in range(n):
                    v += term[i, r] * J[r, j]
                tmp[i, j] = v * h
        for i in range(n):
            for j in range(n):
                term[i, j] = tmp[i, j]
                Phi[i, j] += c_phi * tmp[i, j]
                psi[i, j] += c_psi * tmp[i, j]
    for i in range(n):
        for j in range(m):
            v = 0.0
            for r in range(n):
                v += psi[i, r] * G[r, j]
            Gamma[i, j] = v * h
    for _ in range(squarings):
        for i in range(n):
            for j in range(m):
                v = Gamma[i, j]
                for r in range(n):
                    v += Phi[i, r] * Gamma[r, j]
                gwork[i, j] = v
        for i in range(n):
            for j in range(n):
                v = 0.0
                for r in range(n):
                    v += Phi[i, r] * Phi[r, j]
                tmp[i, j] = v
        for i in range(n):
            for j in range(n):
                Phi[i, j] = tmp[i, j]
            for j in range(m):
                Gamma[i, j] = gwork[i, j]
