"""One compiled pass per linearise-solve iteration: prediction model along the guess (or along
the nonlinear rollout of the guessed inputs), Sigma (eq. 3.14), tightened road bounds at the
predicted positions and obstacle half-planes (eq. 3.19, 3.21-3.23), written straight into the
QP's CSC data and bound vectors (fixed sparsity, values in place). The Python planner only
calls this and OSQP's ``update`` + ``solve``.

The numbers are those of :mod:`.obstacle_constraints`, :mod:`.uncertainty` and the vehicle's
LTV/LPV models; this module only strings them together without per-step numpy temporaries.
"""

from __future__ import annotations

from math import sqrt
from typing import NamedTuple

import numpy as np
from numba import njit

from ..vehicle.dynamics import (
    EY,
    VX,
    S,
    interp1,
    lpv_matrices,
    ltv_matrices,
    rk4_step,
    wind_force_gain,
)
from .layout import RowOffsets
from .obstacle_constraints import minkowski_boxes, obstacle_halfplanes
from .qp import QPValues, StageIndex
from .uncertainty import (
    location_coefficients,
    propagate_covariance,
    propagate_covariance_forecast,
)

GAP_RECOVERY = 1.0  # m/s: how fast a following gap that a cut-in closed is demanded back
GAP_BRAKE = 4.0  # m/s^2: the braking with which the ego is assumed to stop closing on a leader
ROLLOUT_SUBSTEPS = 2  # RK4 sub-steps per control step of the planner's nonlinear rollout


@njit(cache=True)
def _sample(x, ds, values):
    """values[i] lies at i ds: linear between samples, held outside (ds <= 0 or one sample:
    values[0])."""
    n = values.shape[0]
    if ds <= 0.0 or n == 1:
        return values[0]
    f = x / ds
    if f <= 0.0:
        return values[0]
    if f >= n - 1:
        return values[n - 1]
    i = int(f)
    w = f - i
    return values[i] + w * (values[i + 1] - values[i])


@njit(cache=True)
def _wind_at(k, s, wind_ds, wind):
    """The forecast of step k starting at s: by position (wind_ds > 0) or by step index."""
    if wind_ds > 0.0:
        return _sample(s, wind_ds, wind)
    return wind[min(k, wind.shape[0] - 1)]


@njit(cache=True)
def _gradient(y, ds):
    """np.gradient(y, ds): central differences inside, one-sided at the ends."""
    n = y.shape[0]
    g = np.zeros(n)
    if n < 2:
        return g
    g[0] = (y[1] - y[0]) / ds
    g[n - 1] = (y[n - 1] - y[n - 2]) / ds
    for i in range(1, n - 1):
        g[i] = (y[i + 1] - y[i - 1]) / (2.0 * ds)
    return g


class Model(NamedTuple):
    """What stays fixed for a planner: the prediction model, the tightening and the cost."""

    ltv: bool
    """The exact Jacobian (LTV) along the linearisation trajectory; False: LPV (eq. 3.6)."""
    exact: bool
    """Zero-order-hold discretisation; False: forward Euler (eq. 3.7)."""
    rollout: bool
    """Linearise along the nonlinear rollout of the guessed inputs (LTV only)."""
    wind_aware: bool
    """Use the wind forecast (mean as a known disturbance, std in Sigma)."""
    form: int
    """Obstacle constraint form (:data:`~smpc_gym.planning.obstacle_constraints.LINEAR` or
    ``QUADRATIC``)."""
    dt: float
    """Control step (s)."""
    params: np.ndarray
    """The vehicle's parameter vector (:meth:`~smpc_gym.vehicle.params.VehicleParams.as_array`)."""
    mu: np.ndarray
    """(6,) model-mismatch mean added to each step (zeros without bias correction)."""
    sigma_w: np.ndarray
    """(6, 6) model-mismatch covariance per step."""
    theta_min: float
    """Passing-side clamp of the linearisation angle (rad)."""
    a_lat_max: float
    """Comfort bound on |vx r| (m/s^2)."""
    time_gap: float
    """Following time gap behind a leader (s)."""
    du_max: np.ndarray
    """(2,) input change per step allowed (rad, m/s^2)."""
    qd: np.ndarray
    """(6,) diagonal of the state weight Q."""
    q_terminal: float
    """Factor on Q at the last step."""
    rd: np.ndarray
    """(2,) diagonal of the input-rate weight."""
    big: float
    """The finite "infinity" of the QP's bounds."""
    ego_half: np.ndarray
    """(2,) half length and half width of the planner's vehicle (m)."""
    stretch: float
    """Enclosing-ellipse stretch (``PlannerSettings.ellipse_stretch``)."""
    heading_margin: float
    """Added to the predicted |heading| when sizing the ego's body (rad)."""


class Scene(NamedTuple):
    """What the planner is told at one control step (from
    :class:`~smpc_gym.planning.PlannerInput`), as arrays."""

    x0: np.ndarray
    """(6,) measured state."""
    u_prev: np.ndarray
    """(2,) input applied last step."""
    obstacles: np.ndarray
    """(K, 10) obstacle rows (docs/contract.md)."""
    wind_mean: np.ndarray
    """Forecast mean (m/s), by position (``wind_ds`` > 0) or by step."""
    wind_std: np.ndarray
    """Forecast std (m/s), on the same grid."""
    wind_ds: float
    """Forecast grid spacing (m); <= 0: one value per step."""
    curvature: np.ndarray
    """Road curvature ahead (1/m)."""
    curvature_ds: float
    """Its grid spacing (m)."""
    road_lo: np.ndarray
    """Lower e_y bound ahead (m)."""
    road_hi: np.ndarray
    """Upper e_y bound ahead (m)."""
    road_ds: float
    """Their grid spacing (m)."""
    ey_ref: float
    """Lateral reference (m)."""
    v_ref: float
    """Speed reference (m/s)."""
    forecast_error: np.ndarray
    """(bias std, trend std, turbulence std, phi) of the forecast; empty: independent."""


class Diagnostics(NamedTuple):
    """What the pass leaves for the plan, filled in place (``K`` obstacle slots, ``T`` steps)."""

    Sigma: np.ndarray
    """(T+1, 6, 6) predicted state covariance (eq. 3.14)."""
    gamma_road: np.ndarray
    """(T,) tightening of the road bounds (m)."""
    normals: np.ndarray
    """(K, T, 2) obstacle half-plane normals on (s, e_y)."""
    rhs: np.ndarray
    """(K, T) right-hand sides of the obstacle rows."""
    gamma_obstacles: np.ndarray
    """(K, T) tightening of the obstacle rows."""
    centers: np.ndarray
    """(K, T, 2) predicted obstacle centres."""
    axes: np.ndarray
    """(K, T, 2) enclosing ellipses' semi-axes."""
    road_bounds: np.ndarray
    """(2, T) untightened e_y bounds at the predicted s."""


def stage_values(model: Model, scene: Scene, Xg: np.ndarray, Ug: np.ndarray, Kfb: np.ndarray,
                 zq: float, sides: np.ndarray, order: np.ndarray, index: StageIndex,
                 values: QPValues, out: Diagnostics) -> float:
    """Fill the QP values for one iteration and the plan's diagnostics in place.

    ``model`` (:class:`Model`), ``scene`` (:class:`Scene`); ``Xg`` (T+1, 6), ``Ug`` (T, 2)
    the linearisation guess; with ``model.rollout`` the LTV model is linearised along the
    nonlinear model rolled out from ``x0`` under ``Ug`` and the forecast mean instead, each
    step's affine term taken from that rollout (the nominal of ``Ug`` is then the nonlinear
    prediction), and the rollout written back into ``Xg``. ``Kfb`` (2, 6) the feedback gain
    of the closed-loop prediction, ``zq`` the risk quantile (eq. 3.19), ``sides`` (K,) the
    passing sides, ``order`` the observation slot of each QP obstacle slot (-1: a void row).
    ``index`` (:class:`~smpc_gym.planning.qp.StageIndex`) says where to write in ``values``
    (:class:`~smpc_gym.planning.qp.QPValues`); ``out`` (:class:`Diagnostics`). The forecast
    is sampled at the predicted s_k when ``wind_ds`` > 0, else by step. The e_y bounds of the
    state at step k + 1 are ``road_lo`` / ``road_hi`` at its predicted s (eq. 3.8 with
    s-varying bounds). Returns the largest model entry outside the stored pattern (0 when
    the pattern holds)."""
    return _stage_values_flat(*model, *scene, Xg, Ug, Kfb, zq, sides, order, *index[:4],
                              *index.rows, *values, *out)


# The compiled entry takes the structures' fields flat (numba's dispatcher types a flat array
# argument in C, a named tuple of arrays in Python) and rebuilds them; the slices follow the
# field counts checked here.
_SIZES = (len(Model._fields), len(Scene._fields), len(StageIndex._fields),
          len(RowOffsets._fields), len(QPValues._fields), len(Diagnostics._fields))
assert _SIZES == (20, 14, 5, 9, 4, 8), _SIZES


@njit(cache=True)
def _stage_values_flat(*a):
    return _stage_values(Model(*a[0:20]), Scene(*a[20:34]), a[34], a[35], a[36], a[37], a[38],
                         a[39], StageIndex(a[40], a[41], a[42], a[43], RowOffsets(*a[44:53])),
                         QPValues(*a[53:57]), Diagnostics(*a[57:65]))


@njit(cache=True)
def _stage_values(model, scene, Xg, Ug, Kfb, zq, sides, order, index, values, out):
    ltv, exact, rollout, wind_aware, form = (model.ltv, model.exact, model.rollout,
                                             model.wind_aware, model.form)
    dt, p, mu, sigma_w = model.dt, model.params, model.mu, model.sigma_w
    theta_min, a_lat_max, time_gap = model.theta_min, model.a_lat_max, model.time_gap
    du_max, qd, q_terminal, rd, big = (model.du_max, model.qd, model.q_terminal, model.rd,
                                       model.big)
    ego_half, stretch, heading_margin = model.ego_half, model.stretch, model.heading_margin
    x0, u_prev, ob = scene.x0, scene.u_prev, scene.obstacles
    wind_mean, wind_std, wind_ds = scene.wind_mean, scene.wind_std, scene.wind_ds
    curv, curv_ds = scene.curvature, scene.curvature_ds
    road_lo, road_hi, road_ds = scene.road_lo, scene.road_hi, scene.road_ds
    ey_ref, v_ref, forecast_error = scene.ey_ref, scene.v_ref, scene.forecast_error
    a_idx, b_idx, os_idx, oe_idx = index.a, index.b, index.obstacle_s, index.obstacle_ey
    r_dyn, r_rate, r_road = index.rows.dynamics, index.rows.input_rate, index.rows.road
    r_yaw, r_obs, iu = index.rows.comfort, index.rows.obstacle, index.rows.inputs
    Ax, l, u, q = values.Ax, values.l, values.u, values.q
    Sigma, g_road, n, rhs = out.Sigma, out.gamma_road, out.normals, out.rhs
    gam, centers, axes, road_b = out.gamma_obstacles, out.centers, out.axes, out.road_bounds
    T = Ug.shape[0]
    K = ob.shape[0]
    s_grid = np.arange(curv.shape[0]) * curv_ds
    # --- the linearisation trajectory: the guess, or the nonlinear rollout of its inputs ---
    w_mean = np.zeros(T)
    w_std = np.zeros(T)
    if rollout and ltv:
        Xg[0] = x0
        for k in range(T):
            if wind_aware:
                w_mean[k] = _wind_at(k, Xg[k, S], wind_ds, wind_mean)
            Xg[k + 1] = rk4_step(Xg[k], Ug[k], dt, ROLLOUT_SUBSTEPS, s_grid, curv, 0.0,
                                 w_mean[k], p)
    elif wind_aware:
        for k in range(T):
            w_mean[k] = _wind_at(k, Xg[k, S], wind_ds, wind_mean)
    if wind_aware:
        for k in range(T):
            w_std[k] = _wind_at(k, Xg[k, S], wind_ds, wind_std)
    # --- the model along it (vx kept >= 1 m/s: away from the slip singularity) ---
    xs = Xg[:T].copy()
    for k in range(T):
        xs[k, VX] = max(xs[k, VX], 1.0)
    dcurv = _gradient(curv, curv_ds)
    kappa = np.empty(T)
    dkap = np.zeros(T)
    for k in range(T):
        kappa[k] = interp1(xs[k, S], s_grid, curv)
        if curv.shape[0] > 1:
            dkap[k] = interp1(xs[k, S], s_grid, dcurv)
    if ltv:
        # Ew: the side force's slope averaged over the wind's spread (zero spread: the exact
        # slope), so the covariance follows the plant across the saturation of C_y; only the
        # covariance reads Ew, so without one (zq <= 0, the MPC) the exact slope is kept
        if zq > 0:
            A, B, c, Ew = ltv_matrices(xs, Ug, kappa, dkap, np.zeros(T), w_mean, dt, p, exact,
                                       w_std)
        else:
            A, B, c, Ew = ltv_matrices(xs, Ug, kappa, dkap, np.zeros(T), w_mean, dt, p, exact)
        if rollout:  # the affine term that makes the model exact along the rollout
            for k in range(T):
                for i in range(6):
                    acc = Xg[k + 1, i]
                    for j in range(6):
                        acc -= A[k, i, j] * Xg[k, j]
                    for j in range(2):
                        acc -= B[k, i, j] * Ug[k, j]
                    c[k, i] = acc
    else:
        vx = xs[:, VX].copy()
        A, B, E = lpv_matrices(vx, kappa, dt, p, exact)
        c = np.empty((T, 6))
        Ew = np.empty((T, 6))
        for k in range(T):
            gk = wind_force_gain(vx[k], p)
            for i in range(6):
                Ew[k, i] = E[k, i] * gk
                c[k, i] = Ew[k, i] * w_mean[k]
    for k in range(T):
        for i in range(6):
            c[k, i] += mu[i]
    # --- Sigma (eq. 3.14) and the tightened road bounds (eq. 3.19 on eq. 3.8) ---
    if zq <= 0:
        Sigma[:] = 0.0
    elif wind_aware and forecast_error.shape[0] == 4:
        if wind_ds > 0.0:  # the forecast along the predicted positions, one value per step
            c_loc = location_coefficients(w_mean, w_std, dt, forecast_error, T, np.empty(T))
        else:
            c_loc = location_coefficients(wind_mean, wind_std, dt, forecast_error, T,
                                          np.empty(T))
        propagate_covariance_forecast(A, B, Kfb, sigma_w, Ew, dt, forecast_error, c_loc, Sigma)
    else:
        W = np.empty((T, 6, 6))
        for k in range(T):
            for i in range(6):
                for j in range(6):
                    W[k, i, j] = sigma_w[i, j] + w_std[k] * w_std[k] * Ew[k, i] * Ew[k, j]
        propagate_covariance(A, B, Kfb, W, Sigma)
    lb = np.empty(T)
    ub = np.empty(T)
    for k in range(T):
        g_road[k] = zq * sqrt(max(Sigma[k + 1, EY, EY], 0.0))
        s_next = Xg[k + 1, S]
        road_b[0, k] = _sample(s_next, road_ds, road_lo)
        road_b[1, k] = _sample(s_next, road_ds, road_hi)
        lo, hi = road_b[0, k] + g_road[k], road_b[1, k] - g_road[k]
        mid = 0.5 * (lo + hi)
        lb[k], ub[k] = min(lo, mid), max(hi, mid)
    # --- obstacles: predicted centres and covariances at steps 1..T, half-planes ---
    Sig_obs = np.zeros((K, T, 2, 2))
    active = np.zeros(K, dtype=np.bool_)
    gaps = np.empty((K, T))
    boxes = np.empty((K, T, 2))
    minkowski_boxes(ob, ego_half, Xg[1:, 3], heading_margin, boxes)
    for j in range(K):
        active[j] = ob[j, 0] > 0.5
        free0 = max(ob[j, 1] - ob[j, 5], 0.0)  # free distance to a leader now (m)
        dv = max(x0[VX] - ob[j, 3], 0.0)  # closing speed now (m/s)
        t_stop = dv / GAP_BRAKE  # when braking at GAP_BRAKE has stopped the closing (s)
        for k in range(T):  # the time gap: the free distance may first shrink as the ego
            t = (k + 1) * dt  # brakes at GAP_BRAKE, then is opened at GAP_RECOVERY m/s
            if t < t_stop:
                reach = free0 - dv * t + 0.5 * GAP_BRAKE * t * t
            else:
                reach = free0 - 0.5 * dv * t_stop + GAP_RECOVERY * (t - t_stop)
            gaps[j, k] = min(time_gap * max(ob[j, 3], 0.0), reach)
        for k in range(T):
            t = (k + 1) * dt
            centers[j, k, 0] = ob[j, 1] + ob[j, 3] * t
            centers[j, k, 1] = x0[EY] + ob[j, 2] + ob[j, 4] * t
            grow = (ob[j, 9] * t) ** 2
            Sig_obs[j, k, 0, 0] = ob[j, 7] ** 2 + grow
            Sig_obs[j, k, 1, 1] = ob[j, 8] ** 2 + grow
    Sig_ego = np.empty((T, 2, 2))
    pts = np.empty((T, 2))
    for k in range(T):
        Sig_ego[k, 0, 0] = Sigma[k + 1, S, S]
        Sig_ego[k, 0, 1] = Sigma[k + 1, S, EY]
        Sig_ego[k, 1, 0] = Sigma[k + 1, EY, S]
        Sig_ego[k, 1, 1] = Sigma[k + 1, EY, EY]
        pts[k, 0], pts[k, 1] = Xg[k + 1, S], Xg[k + 1, EY]
    obstacle_halfplanes(form, pts, centers, boxes, stretch, sides, Sig_ego, Sig_obs, zq,
                        theta_min, active, n, rhs, gam, gaps, axes)
    # --- write into the QP (its layout: planning/layout.py) ---
    miss = 0.0  # largest model entry outside the stored structural pattern (must stay 0)
    for k in range(T):
        for i in range(6):
            for j in range(6):
                if a_idx[k, i, j] >= 0:
                    Ax[a_idx[k, i, j]] = -A[k, i, j]
                elif i != j:
                    miss = max(miss, abs(A[k, i, j]))
            for j in range(2):
                if b_idx[k, i, j] >= 0:
                    Ax[b_idx[k, i, j]] = -B[k, i, j]
                else:
                    miss = max(miss, abs(B[k, i, j]))
    for qj in range(order.shape[0]):  # QP obstacle slot qj holds observation slot order[qj]
        j = order[qj]
        for k in range(T):
            Ax[os_idx[qj, k]] = n[j, k, 0] if j >= 0 else 0.0
            Ax[oe_idx[qj, k]] = n[j, k, 1] if j >= 0 else 0.0
    for i in range(6):
        l[i] = x0[i]
        u[i] = x0[i]
    for k in range(T):
        for i in range(6):
            l[r_dyn + 6 * k + i] = c[k, i]
            u[r_dyn + 6 * k + i] = c[k, i]
        for j in range(2):
            base = u_prev[j] if k == 0 else 0.0
            l[r_rate + 2 * k + j] = base - du_max[j]
            u[r_rate + 2 * k + j] = base + du_max[j]
        u[r_road + 2 * k] = ub[k]
        l[r_road + 2 * k + 1] = lb[k]
        r_max = a_lat_max / max(Xg[k + 1, VX], 1.0)
        u[r_yaw + 2 * k] = r_max
        l[r_yaw + 2 * k + 1] = -r_max
    for qj in range(order.shape[0]):
        j = order[qj]
        for k in range(T):
            # an exploding prediction must not break OSQP's l <= u: clip
            l[r_obs + qj * T + k] = min(max(rhs[j, k], -big), 0.1 * big) if j >= 0 else -big
    for k in range(T):
        f = q_terminal if k == T - 1 else 1.0
        for i in range(6):
            ref = v_ref if i == VX else (ey_ref if i == EY else 0.0)
            q[6 + 6 * k + i] = -2.0 * f * qd[i] * ref
    for j in range(2):
        q[iu + j] = -2.0 * rd[j] * u_prev[j]
    return miss
