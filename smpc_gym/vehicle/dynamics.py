"""Nonlinear road-aligned bicycle model with crosswind (thesis eq. 3.1-3.4; docs/model.md,
section Plant) and its linearisations: the LPV model of eq. 3.5-3.7 and the exact Jacobian
(LTV), each discretised by forward Euler (the thesis's eq. 3.7) or exactly (zero-order hold).

All functions are pure and compiled with numba; parameters come as the flat array of
:meth:`VehicleParams.as_array`. State ``x = [vx, vy, r, e_psi, e_y, s]`` (m/s, m/s, rad/s,
rad, m, m), input ``u = [delta_f, a_x]`` (rad, m/s^2). Wind ``(w_x, w_y)`` is given in the
road frame (m/s): ``w_x`` along the road, ``w_y`` positive blowing toward +e_y (left).
Curvature ``kappa(s)`` is piecewise linear through the knots ``(kappa_s, kappa_v)``.
"""

from __future__ import annotations

from math import atan, atan2, cos, sin

import numpy as np
from numba import njit, prange

from .discretisation import zoh_discretise_into, zoh_work
from .params import P_A, P_AREA, P_B, P_BSAT, P_CF, P_CR, P_CYB, P_IZ, P_M, P_RHO, P_VMIN, P_XCP

NX, NU = 6, 2
VX, VY, R, EPSI, EY, S = range(6)
DELTA, AX = 0, 1
MIN_DEN = 0.1  # guard on 1 - kappa e_y (the vehicle at the centre of curvature)


@njit(cache=True)
def interp1(x, xp, fp):
    """Piecewise-linear interpolation held constant outside [xp[0], xp[-1]] (as np.interp),
    by bisection; ``xp`` increasing."""
    n = xp.shape[0]
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    t = (x - xp[lo]) / (xp[hi] - xp[lo])
    return fp[lo] + t * (fp[hi] - fp[lo])


@njit(cache=True)
def relative_wind(vx, vy, e_psi, w_x, w_y):  # used by the Jacobian
    """Air velocity relative to the vehicle in the body frame: (u_x, u_y) with u_x = vx - w_xb
    (head-on component) and u_y = w_yb - vy (m/s), so beta = atan2(u_y, u_x)."""
    c, s = cos(e_psi), sin(e_psi)
    w_xb = w_x * c + w_y * s
    w_yb = -w_x * s + w_y * c
    return vx - w_xb, w_yb - vy


@njit(cache=True)
def _aero(vx, vy, ce, se, w_x, w_y, p):
    # Y_w from the body-frame relative wind, given cos/sin of e_psi.
    ux = vx - (w_x * ce + w_y * se)
    uy = (-w_x * se + w_y * ce) - vy
    beta = atan2(uy, ux)
    bs = p[P_BSAT]
    beta = min(max(beta, -bs), bs)
    return 0.5 * p[P_RHO] * p[P_AREA] * p[P_CYB] * beta * (ux * ux + uy * uy)


@njit(cache=True)
def aero_side_force(vx, vy, e_psi, w_x, w_y, p):
    """Aerodynamic side force Y_w = 0.5 rho A C_y(beta) V_rel^2 (N), C_y = C_ybeta * beta
    saturated at |beta| = beta_sat, beta = atan2(w_yb - vy, vx - w_xb) (docs/model.md, section
    Wind force).
    Positive toward +y (left): a wind blowing toward +e_y pushes the vehicle to +e_y."""
    return _aero(vx, vy, cos(e_psi), sin(e_psi), w_x, w_y, p)


@njit(cache=True)
def _rhs(vx, vy, r, ep, ey, delta, cd, ax, kappa, w_x, w_y, p):
    # Thesis eq. 3.1 with exact slip angles (3.3) and the aerodynamic force (docs/model.md,
    # sections Plant and Wind force).
    # cd = cos(delta) is passed in: it is constant over a control step.
    m, iz, a, b = p[P_M], p[P_IZ], p[P_A], p[P_B]
    vxe = max(vx, p[P_VMIN])  # low-speed guard
    fyf = -p[P_CF] * (-delta + atan((vy + a * r) / vxe))  # eq. 3.2a, 3.3a (exact)
    fyr = -p[P_CR] * atan((vy - b * r) / vxe)  # eq. 3.2b, 3.3b (exact)
    ce, se = cos(ep), sin(ep)
    yw = _aero(vx, vy, ce, se, w_x, w_y, p)
    sdot = (vx * ce - vy * se) / max(1.0 - kappa * ey, MIN_DEN)
    return (
        vy * r + ax,  # 3.1a
        -vx * r + 2.0 / m * (fyf * cd + fyr) + yw / m,  # 3.1b
        2.0 / iz * (a * fyf * cd - b * fyr) + p[P_XCP] * yw / iz,  # 3.1c
        r - kappa * sdot,  # 3.1d
        vx * se + vy * ce,  # 3.1e
        sdot,  # 3.1f
    )


@njit(cache=True)
def vehicle_rhs(x, u, kappa, w_x, w_y, p):
    """Time derivative of the state, thesis eq. 3.4 ``xi' = f(xi, u, kappa)`` plus wind."""
    d = _rhs(x[0], x[1], x[2], x[3], x[4], u[0], cos(u[0]), u[1], kappa, w_x, w_y, p)
    out = np.empty(6)
    for i in range(6):
        out[i] = d[i]
    return out


@njit(cache=True)
def rk4_step(x, u, dt, n_sub, kappa_s, kappa_v, w_x, w_y, p):
    """The "real vehicle": ``n_sub`` RK4 sub-steps of ``dt / n_sub`` with input and wind held
    (zero-order hold over the control step). Curvature is re-evaluated at each stage.
    The speed is kept >= 0 (no reversing). Returns the new state (new array)."""
    h = dt / n_sub
    x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
    d, ax = u[0], u[1]
    cd = cos(d)
    for _ in range(n_sub):
        k1 = _rhs(x0, x1, x2, x3, x4, d, cd, ax, interp1(x5, kappa_s, kappa_v), w_x, w_y, p)
        y5 = x5 + 0.5 * h * k1[5]
        k2 = _rhs(x0 + 0.5 * h * k1[0], x1 + 0.5 * h * k1[1], x2 + 0.5 * h * k1[2],
                  x3 + 0.5 * h * k1[3], x4 + 0.5 * h * k1[4], d, cd, ax,
                  interp1(y5, kappa_s, kappa_v), w_x, w_y, p)
        y5 = x5 + 0.5 * h * k2[5]
        k3 = _rhs(x0 + 0.5 * h * k2[0], x1 + 0.5 * h * k2[1], x2 + 0.5 * h * k2[2],
                  x3 + 0.5 * h * k2[3], x4 + 0.5 * h * k2[4], d, cd, ax,
                  interp1(y5, kappa_s, kappa_v), w_x, w_y, p)
        y5 = x5 + h * k3[5]
        k4 = _rhs(x0 + h * k3[0], x1 + h * k3[1], x2 + h * k3[2], x3 + h * k3[3],
                  x4 + h * k3[4], d, cd, ax, interp1(y5, kappa_s, kappa_v), w_x, w_y, p)
        c = h / 6.0
        x0 += c * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        x1 += c * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        x2 += c * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        x3 += c * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        x4 += c * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])
        x5 += c * (k1[5] + 2 * k2[5] + 2 * k3[5] + k4[5])
        x0 = max(x0, 0.0)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = x0, x1, x2, x3, x4, x5
    return out


@njit(cache=True, parallel=True)
def rk4_step_batch(xs, us, dt, n_sub, kappa_s, kappa_v, w_x, w_y, p):
    """:func:`rk4_step` over rows of ``xs`` (N, 6), ``us`` (N, 2), winds ``w_x, w_y`` (N,)."""
    out = np.empty_like(xs)
    for i in prange(xs.shape[0]):
        out[i] = rk4_step(xs[i], us[i], dt, n_sub, kappa_s, kappa_v, w_x[i], w_y[i], p)
    return out


@njit(cache=True)
def wind_force_gain(vx, p):
    """dY_w/dw_y at small angles: 0.5 rho A C_ybeta vx (N per m/s); docs/model.md, section
    Wind force."""
    return 0.5 * p[P_RHO] * p[P_AREA] * p[P_CYB] * max(vx, p[P_VMIN])


# 5-point Gauss-Hermite rule of the standard normal (weights normalised to sum 1)
_z, _w = np.polynomial.hermite_e.hermegauss(5)
_GH_Z, _GH_W = tuple(float(v) for v in _z), tuple(float(v) for v in _w / _w.sum())


@njit(cache=True)
def _side_force_partials(vx, vy, e_psi, w_x, w_y, p):
    # dY_w / du_x and dY_w / du_y of the body-frame relative wind (u_x, u_y); 0 at rest air
    ux, uy = relative_wind(vx, vy, e_psi, w_x, w_y)
    if ux * ux + uy * uy <= 1e-12:
        return 0.0, 0.0
    beta = atan2(uy, ux)
    bs = p[P_BSAT]
    if abs(beta) < bs:
        sat, dsat = beta, 1.0
    else:
        sat, dsat = (bs if beta > 0 else -bs), 0.0
    k_aero = 0.5 * p[P_RHO] * p[P_AREA] * p[P_CYB]
    return k_aero * (-dsat * uy + 2 * sat * ux), k_aero * (dsat * ux + 2 * sat * uy)


@njit(cache=True)
def side_force_slope(vx, vy, e_psi, w_x, w_y, p):
    """dY_w/dw_y (N per m/s) of :func:`aero_side_force`: the wind column of the exact
    Jacobian. It jumps where the relative wind angle reaches ``beta_sat`` (C_y saturates)."""
    dy_dux, dy_duy = _side_force_partials(vx, vy, e_psi, w_x, w_y, p)
    return -dy_dux * sin(e_psi) + dy_duy * cos(e_psi)


@njit(cache=True)
def expected_side_force_slope(vx, vy, e_psi, w_x, w_y, w_std, p):
    """E[dY_w/dw_y] over a lateral wind ``w ~ N(w_y, w_std^2)``: the slope of the best linear
    fit of Y_w(w) over the wind's spread (statistical linearisation), computed by Stein's
    lemma as ``E[Y_w(w_y + w_std z) z] / w_std`` with the 5-point Gauss-Hermite rule (Y_w is
    continuous where its slope jumps, so the rule stays accurate there). Across the
    saturation of C_y it is what carries the wind's variance into the state (docs/model.md,
    section Covariance propagation)."""
    if w_std <= 0.0:
        return side_force_slope(vx, vy, e_psi, w_x, w_y, p)
    ce, se = cos(e_psi), sin(e_psi)
    g = 0.0
    for i in range(5):
        g += _GH_W[i] * _GH_Z[i] * _aero(vx, vy, ce, se, w_x, w_y + w_std * _GH_Z[i], p)
    return g / w_std


@njit(cache=True)
def lpv_continuous(v, kappa, p):
    """Continuous LPV model of thesis eq. 3.5-3.6 at speed ``v`` (>= vx_min) and curvature
    ``kappa``: (A_c (6,6), B_c (6,2), E_c (6,) per newton of side force)."""
    m, iz, a, b, cf, cr = p[P_M], p[P_IZ], p[P_A], p[P_B], p[P_CF], p[P_CR]
    cs, cm, cq = cf + cr, a * cf - b * cr, a * a * cf + b * b * cr
    Ac = np.zeros((6, 6))
    Ac[1, 1] = -2 * cs / (m * v)
    Ac[1, 2] = -2 * cm / (m * v) - v
    Ac[2, 1] = -2 * cm / (iz * v)
    Ac[2, 2] = -2 * cq / (iz * v)
    Ac[3, 0] = -kappa
    Ac[3, 2] = 1.0
    Ac[4, 1] = 1.0
    Ac[4, 3] = v
    Ac[5, 0] = 1.0
    Bc = np.zeros((6, 2))
    Bc[0, 1] = 1.0
    Bc[1, 0] = 2 * cf / m
    Bc[2, 0] = 2 * a * cf / iz
    Ec = np.zeros(6)
    Ec[1] = 1.0 / m
    Ec[2] = p[P_XCP] / iz
    return Ac, Bc, Ec


@njit(cache=True)
def lpv_matrices(vx, kappa, dt, p, exact=False):
    """Discrete LPV model of thesis eq. 3.5-3.7 along a horizon.

    ``vx``, ``kappa``: (T,) scheduling parameters. Returns ``A`` (T, 6, 6), ``B`` (T, 6, 2) and
    the wind input ``E`` (T, 6) with ``x_{k+1} = A_k x_k + B_k u_k + E_k Y_k`` (Y_k in N).
    ``exact=False`` is the thesis's forward Euler (eq. 3.7: ``A = I + A_c dt``); ``True`` the
    exact zero-order hold (:mod:`.discretisation`).
    """
    T = vx.shape[0]
    A = np.zeros((T, 6, 6))
    B = np.zeros((T, 6, 2))
    E = np.zeros((T, 6))
    G = np.empty((6, 3))
    Phi = np.empty((6, 6))
    Gam = np.empty((6, 3))
    work, gwork = zoh_work(3)
    for k in range(T):
        Ac, Bc, Ec = lpv_continuous(max(vx[k], p[P_VMIN]), kappa[k], p)
        if exact:
            for i in range(6):
                G[i, 0], G[i, 1], G[i, 2] = Bc[i, 0], Bc[i, 1], Ec[i]
            zoh_discretise_into(Ac, G, dt, Phi, Gam, work, gwork)
            for i in range(6):
                for j in range(6):
                    A[k, i, j] = Phi[i, j]
                B[k, i, 0], B[k, i, 1], E[k, i] = Gam[i, 0], Gam[i, 1], Gam[i, 2]
        else:
            for i in range(6):
                for j in range(6):
                    A[k, i, j] = (1.0 if i == j else 0.0) + dt * Ac[i, j]
                B[k, i, 0], B[k, i, 1], E[k, i] = dt * Bc[i, 0], dt * Bc[i, 1], dt * Ec[i]
    return A, B, E


@njit(cache=True)
def continuous_jacobian(x, u, kappa, dkappa_ds, w_x, w_y, p):
    """Exact Jacobian of :func:`vehicle_rhs`: returns (df/dx (6,6), df/du (6,2), df/dw_y (6,)).

    ``dkappa_ds`` is the curvature slope at s (1/m^2). Valid where vx > vx_min, |beta| < beta_sat
    and 1 - kappa e_y > MIN_DEN (elsewhere the guards make f flat in those directions).
    """
    vx, vy, r, ep, ey = x[0], x[1], x[2], x[3], x[4]
    delta = u[0]
    m, iz, a, b, cf, cr = p[P_M], p[P_IZ], p[P_A], p[P_B], p[P_CF], p[P_CR]
    vxe = max(vx, p[P_VMIN])
    dv = 1.0 if vx > p[P_VMIN] else 0.0
    qf = (vy + a * r) / vxe
    qr = (vy - b * r) / vxe
    gf = 1.0 / (1.0 + qf * qf)
    gr = 1.0 / (1.0 + qr * qr)
    alpha_f = -delta + atan(qf)
    fyf = -cf * alpha_f
    # d alpha / d (vx, vy, r)
    daf = (-qf / vxe * gf * dv, gf / vxe, a * gf / vxe)
    dar = (-qr / vxe * gr * dv, gr / vxe, -b * gr / vxe)
    cd, sd = cos(delta), sin(delta)
    # aerodynamics
    dy_dux, dy_duy = _side_force_partials(vx, vy, ep, w_x, w_y, p)
    ce, se = cos(ep), sin(ep)
    dux_dep = w_x * se - w_y * ce
    duy_dep = -w_x * ce - w_y * se
    dY = (dy_dux, -dy_duy, 0.0, dy_dux * dux_dep + dy_duy * duy_dep)  # wrt vx, vy, r, e_psi
    dY_dwy = dy_dux * (-se) + dy_duy * ce

    J = np.zeros((6, 6))
    Ju = np.zeros((6, 2))
    Jw = np.zeros(6)
    J[0, 1] = r
    J[0, 2] = vy
    Ju[0, 1] = 1.0
    for j in range(3):
        dfyf = -cf * daf[j]
        dfyr = -cr * dar[j]
        J[1, j] = 2.0 / m * (dfyf * cd + dfyr) + dY[j] / m
        J[2, j] = 2.0 / iz * (a * dfyf * cd - b * dfyr) + p[P_XCP] * dY[j] / iz
    J[1, 0] += -r
    J[1, 2] += -vx
    J[1, 3] = dY[3] / m
    J[2, 3] = p[P_XCP] * dY[3] / iz
    dfyf_dd = cf * cd - fyf * sd  # d(F_yf cos(delta))/d delta
    Ju[1, 0] = 2.0 / m * dfyf_dd
    Ju[2, 0] = 2.0 / iz * a * dfyf_dd
    Jw[1] = dY_dwy / m
    Jw[2] = p[P_XCP] * dY_dwy / iz
    # kinematics
    den_raw = 1.0 - kappa * ey
    den = max(den_raw, MIN_DEN)
    dd = 1.0 if den_raw > MIN_DEN else 0.0
    num = vx * ce - vy * se
    sdot = num / den
    ds = np.zeros(6)  # d sdot / d x
    ds[0] = ce / den
    ds[1] = -se / den
    ds[3] = (-vx * se - vy * ce) / den
    ds[4] = num * kappa / (den * den) * dd
    ds[5] = num * ey * dkappa_ds / (den * den) * dd
    for j in range(6):
        J[3, j] = -kappa * ds[j]
        J[5, j] = ds[j]
    J[3, 2] += 1.0
    J[3, 5] += -dkappa_ds * sdot
    J[4, 0] = se
    J[4, 1] = ce
    J[4, 3] = vx * ce - vy * se
    return J, Ju, Jw


@njit(cache=True)
def ltv_matrices(xs, us, kappa, dkappa, w_x, w_y, dt, p, exact=False, w_std=None):
    """Discretised exact linearisation along a trajectory (LTV model).

    ``xs`` (T, 6), ``us`` (T, 2), per-step ``kappa``, ``dkappa``, ``w_x``, ``w_y`` (T,).
    Returns ``A`` (T,6,6), ``B`` (T,6,2), affine ``c`` (T,6) and ``Ew`` (T,6) such that
    ``x_{k+1} ~ A_k x_k + B_k u_k + c_k + Ew_k (w_y - w_y,k)``. ``exact=False``: forward
    Euler of the Jacobian (as eq. 3.7); ``True``: exact zero-order hold of the linearisation
    ``x' = J x + J_u u + d + J_w (w - w_k)``, ``d = f - J x_k - J_u u_k``. With ``w_std``
    (T,), the std of the wind at each step (m/s), ``Ew`` takes the side force's expected
    slope over that spread (:func:`expected_side_force_slope`) instead of its slope at
    ``w_y,k``; ``A``, ``B`` and ``c`` are unchanged.
    """
    T = xs.shape[0]
    A = np.zeros((T, 6, 6))
    B = np.zeros((T, 6, 2))
    c = np.zeros((T, 6))
    Ew = np.zeros((T, 6))
    G = np.empty((6, 4))
    Phi = np.empty((6, 6))
    Gam = np.empty((6, 4))
    work, gwork = zoh_work(4)
    for k in range(T):
        J, Ju, Jw = continuous_jacobian(xs[k], us[k], kappa[k], dkappa[k], w_x[k], w_y[k], p)
        if w_std is not None:
            g = expected_side_force_slope(xs[k, 0], xs[k, 1], xs[k, 3], w_x[k], w_y[k],
                                          w_std[k], p)
            Jw[1], Jw[2] = g / p[P_M], p[P_XCP] * g / p[P_IZ]
        f = vehicle_rhs(xs[k], us[k], kappa[k], w_x[k], w_y[k], p)
        for i in range(6):
            acc = f[i]
            for j in range(6):
                acc -= J[i, j] * xs[k, j]
            for j in range(2):
                acc -= Ju[i, j] * us[k, j]
            G[i, 0], G[i, 1], G[i, 2], G[i, 3] = Ju[i, 0], Ju[i, 1], acc, Jw[i]
        if exact:
            zoh_discretise_into(J, G, dt, Phi, Gam, work, gwork)
        else:
            for i in range(6):
                for j in range(6):
                    Phi[i, j] = (1.0 if i == j else 0.0) + dt * J[i, j]
                for j in range(4):
                    Gam[i, j] = dt * G[i, j]
        for i in range(6):
            for j in range(6):
                A[k, i, j] = Phi[i, j]
            B[k, i, 0], B[k, i, 1] = Gam[i, 0], Gam[i, 1]
            c[k, i], Ew[k, i] = Gam[i, 2], Gam[i, 3]
    return A, B, c, Ew


def structural_pattern(p: np.ndarray, n_samples: int = 400, seed: int = 0, exact: bool = True
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Entries of the discrete A (6x6) and B (6x2) that are nonzero anywhere: the union over
    random states, inputs, curvatures and winds of the LTV and LPV models (plus the diagonal),
    discretised exactly (``exact``: nearly dense, the matrix exponential couples every state)
    or by Euler (28 of 48 entries). The QP stores only these, which keeps its factorisation
    small; the planner checks at every step that no dropped entry became nonzero."""
    rng = np.random.default_rng(seed)
    T = n_samples
    xs = np.column_stack([rng.uniform(0.5, 40, T), rng.uniform(-3, 3, T), rng.uniform(-1, 1, T),
                          rng.uniform(-0.6, 0.6, T), rng.uniform(-6, 6, T), rng.uniform(0, 500, T)])
    us = np.column_stack([rng.uniform(-0.5, 0.5, T), rng.uniform(-6, 3, T)])
    kappa, dk = rng.uniform(-0.05, 0.05, T), rng.uniform(-1e-3, 1e-3, T)
    wx, wy = rng.uniform(-10, 10, T), rng.uniform(-25, 25, T)
    a_pat, b_pat = np.eye(6, dtype=bool), np.zeros((6, 2), dtype=bool)
    A, B, _, _ = ltv_matrices(xs, us, kappa, dk, wx, wy, 0.05, p, exact)
    A2, B2, _ = lpv_matrices(xs[:, 0].copy(), kappa, 0.05, p, exact)
    a_pat |= (np.abs(A).max(0) > 0) | (np.abs(A2).max(0) > 0)
    b_pat |= (np.abs(B).max(0) > 0) | (np.abs(B2).max(0) > 0)
    return a_pat, b_pat
