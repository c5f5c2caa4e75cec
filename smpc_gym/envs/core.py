"""Compiled glue of one control step: actuator limits -> plant -> wind -> detection ->
observation -> reward/cost. The physics live in ``vehicle``, ``wind`` and ``obstacles``; this
module only calls them. The same per-env kernels serve the single env and, in the loops of
:mod:`.vector_core`, the vector env, so both are one code path.

Per-step random numbers come from a counter-based generator keyed by the episode's key (drawn
from the env's ``np_random`` at reset) and the step index: one seed fixes an episode, whatever
the process or the batch it runs in.
"""

from __future__ import annotations

from math import cos, isfinite, log, pi, sqrt

import numpy as np
from numba import njit

from ..obstacles.geometry import rectangles_signed_distance
from ..road import WORLD_DS, road_to_world
from ..vehicle.dynamics import EPSI, EY, NX, VX, VY, R, S, interp1, rk4_step
from ..wind import forecast_ahead, forecast_along, mean_profile
from .layout import (
    DS_AHEAD,
    DS_ROAD,
    H_FORECAST,
    K_OBSTACLES,
    LAYOUT_V0,
    N_AHEAD,
    OBST0,
    OBSTACLE_FIELDS,
    R_ROAD,
    ROAD0,
    SENSOR_RANGE_AHEAD,
    SENSOR_RANGE_BEHIND,
    V1_ROAD0,
    WIND0,
)

# --- per-env state vector: the plant state (vehicle.dynamics' indices), then bookkeeping ---
S_VX, S_VY, S_R, S_EPSI, S_EY, S_S = VX, VY, R, EPSI, EY, S
S_DELTA, S_AX, S_AY, S_T, S_TURB, S_STEP = range(NX, NX + 6)
N_STATE = NX + 6

# --- per-env constants: one record of this dtype per env (the compiled kernels read fields) ---
CONSTANTS = np.dtype([
    ("dt", np.float64), ("n_substeps", np.float64),             # control step (s), RK4 sub-steps
    ("delta_max", np.float64), ("delta_rate_max", np.float64),  # rad, rad/s
    ("a_min", np.float64), ("a_max", np.float64), ("a_rate_max", np.float64),  # m/s^2, m/s^3
    ("v_ref", np.float64), ("e_ref", np.float64),               # reference speed (m/s), e_y (m)
    ("half_length", np.float64), ("half_width", np.float64),    # the ego's body (m)
    ("ey_min", np.float64), ("ey_max", np.float64),             # CoG bounds, eq. 3.8 (m)
    ("right_edge", np.float64), ("left_edge", np.float64),      # road edges (m)
    ("wind_mean", np.float64), ("wind_longitudinal", np.float64),  # m/s
    ("wind_sign", np.float64), ("wind_bias", np.float64), ("wind_shift", np.float64),  # draws
    ("turbulence_phi", np.float64), ("turbulence_std", np.float64),  # AR(1) per step, m/s
    ("forecast_bias_std", np.float64), ("forecast_error_growth", np.float64),
    ("w_ey", np.float64), ("w_lat", np.float64), ("w_jerk", np.float64),  # reward weights
    ("w_steer", np.float64), ("crash_penalty", np.float64),
    ("lane_width", np.float64),                                 # m
    ("jitter_std_s", np.float64), ("jitter_std_ey", np.float64),  # per-step detection error (m)
    ("detection_std_s", np.float64), ("detection_std_ey", np.float64),  # its total std (m)
    ("wind_trend", np.float64), ("forecast_location_std", np.float64),  # episode draw, m
])
"""The constants of one env as the compiled step reads them: every kernel takes ``cfg``, a (1,)
array of this dtype (the vector env passes its row ``cfg[e:e + 1]``), and reads ``cfg[0].dt``,
``cfg[0].wind_sign``, ...; built by :func:`smpc_gym.envs.road_env.constants`, the wind fields
holding the episode's draws."""

# --- per-step outputs -------------------------------------------------------------------
(R_REWARD, R_COST, R_COLLISION, R_OFFROAD, R_CLEARANCE, R_WIND, R_DELTA, R_AX, R_REASON,
 R_ALAT, R_JERK, R_PROGRESS, R_DRATE, R_BOUND) = range(14)
N_OUT = 14

REASONS = ("", "collision", "offroad", "spun_out", "stalled", "non_finite")
STALL_SPEED = 0.5  # m/s: the episode ends (reason "stalled") below this speed


@njit(cache=True)
def _splitmix(z):
    z = (z + np.uint64(0x9E3779B97F4A7C15))
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def hash_normal(key, step, channel):
    """Standard normal draw fixed by (episode key, step, channel) (splitmix64 + Box-Muller)."""
    z = _splitmix(np.uint64(key) ^ _splitmix(np.uint64(step) * np.uint64(1000003)
                                              + np.uint64(channel)))
    z2 = _splitmix(z)
    u1 = (float(z >> np.uint64(11)) + 1.0) / 9007199254740993.0
    u2 = float(z2 >> np.uint64(11)) / 9007199254740992.0
    return sqrt(-2.0 * log(u1)) * cos(2.0 * pi * u2)


@njit(cache=True)
def true_lateral_wind(st, cfg, wtab):
    """True lateral wind at the ego now (m/s)."""
    c = cfg[0]  # the env's CONSTANTS record
    return c.wind_sign * mean_profile(st[S_S], c.wind_mean, wtab, 0.0) + st[S_TURB]


@njit(cache=True)
def body_clearance(st, cfg, o_pos, o_head, o_half, o_active, rtab):
    """The truth: signed distance (m) between the ego's body and the nearest obstacle body,
    oriented rectangles in the world (the road frame placed by ``rtab``, road.world_table);
    negative = penetration depth, inf without obstacles. The ego's rectangle is centred at its
    CoG with heading e_psi relative to the road."""
    c = cfg[0]  # the env's CONSTANTS record
    xe, ye, he = road_to_world(st[S_S], st[S_EY], st[S_EPSI], rtab, WORLD_DS)
    le, we = 2.0 * c.half_length, 2.0 * c.half_width
    clearance = np.inf
    for i in range(o_pos.shape[0]):
        if o_active[i]:
            xo, yo, ho = road_to_world(o_pos[i, 0], o_pos[i, 1], o_head[i], rtab, WORLD_DS)
            clearance = min(clearance, rectangles_signed_distance(
                xe, ye, he, le, we, xo, yo, ho, 2.0 * o_half[i, 0], 2.0 * o_half[i, 1]))
    return clearance


@njit(cache=True)
def _edges_from(s, etab, i):
    # (right, left, row) at s, the segment search starting at row i (at or before s's row)
    n = etab.shape[0]
    if n == 1 or s <= etab[0, 0]:
        return etab[0, 1], etab[0, 2], i
    if s >= etab[n - 1, 0]:
        return etab[n - 1, 1], etab[n - 1, 2], i
    while etab[i + 1, 0] < s:
        i += 1
    w = (s - etab[i, 0]) / (etab[i + 1, 0] - etab[i, 0])
    return (etab[i, 1] + w * (etab[i + 1, 1] - etab[i, 1]),
            etab[i, 2] + w * (etab[i + 1, 2] - etab[i, 2]), i)


@njit(cache=True)
def edges_at(s, etab):
    """(right, left) road edges (m) at s from ``etab`` rows (s, right, left) (road.edge_table):
    linear between rows, held outside."""
    right, left, _ = _edges_from(s, etab, 0)
    return right, left


@njit(cache=True)
def bounds_at(s, cfg, etab):
    """(e_y bound low, high, road edge right, left) at s (m). A one-row ``etab`` (constant
    edges) gives the constants themselves, bit for bit."""
    c = cfg[0]  # the env's CONSTANTS record
    if etab.shape[0] == 1:
        return c.ey_min, c.ey_max, c.right_edge, c.left_edge
    right, left = edges_at(s, etab)
    return (right + (c.ey_min - c.right_edge), left - (c.left_edge - c.ey_max),
            right, left)


@njit(cache=True)
def bounds_along(s, ds, cfg, etab, out_lo, out_hi):
    """:func:`bounds_at`'s e_y bounds at s + j ds, j = 0 .. len(out_lo) - 1 (ds >= 0), into
    ``out_lo`` / ``out_hi``: the constants once for a one-row ``etab``, else one forward walk
    over its rows (:func:`edges_at`'s interpolation)."""
    if not ds >= 0.0:
        raise ValueError("bounds_along: the grid spacing ds must be >= 0")
    c = cfg[0]  # the env's CONSTANTS record
    n_pts = out_lo.shape[0]
    if etab.shape[0] == 1:
        for j in range(n_pts):
            out_lo[j], out_hi[j] = c.ey_min, c.ey_max
        return
    d_lo, d_hi = c.ey_min - c.right_edge, c.left_edge - c.ey_max
    i = 0  # the grid runs forward: each point's segment search starts at the last one's row
    for j in range(n_pts):
        right, left, i = _edges_from(s + j * ds, etab, i)
        out_lo[j], out_hi[j] = right + d_lo, left - d_hi


@njit(cache=True)
def observe(st, cfg, ks, kv, wtab, o_pos, o_vel, o_head, o_half, o_active, o_rate, det_off, key,
            obs, lo, hi, rtab, etab, lay):
    """Fill ``obs`` (layout.py; ``lay`` LAYOUT_V0 or LAYOUT_V1) from the state and the TRUE
    obstacle frame; returns the true clearance (m) between the bodies (:func:`body_clearance`).
    The e_y bounds are those of the road edges (``etab``, road.edge_table): at the ego's s in
    v0, along the road-ahead grid in v1."""
    c = cfg[0]  # the env's CONSTANTS record
    for i in range(obs.shape[0]):
        obs[i] = 0.0
    s, ey = st[S_S], st[S_EY]
    obs[0], obs[1], obs[2], obs[3], obs[4] = st[S_VX], st[S_VY], st[S_R], st[S_EPSI], ey
    obs[5], obs[6] = st[S_DELTA], st[S_AX]
    m = o_pos.shape[0]
    clearance = body_clearance(st, cfg, o_pos, o_head, o_half, o_active, rtab)
    dist = np.full(m, np.inf)
    det = np.empty((m, 2))
    step = np.int64(st[S_STEP])
    for i in range(m):
        if not o_active[i]:
            continue
        jit_s = c.jitter_std_s * hash_normal(key, step, 2 + 2 * i)
        jit_ey = c.jitter_std_ey * hash_normal(key, step, 3 + 2 * i)
        det[i, 0] = o_pos[i, 0] + det_off[i, 0] + jit_s
        det[i, 1] = o_pos[i, 1] + det_off[i, 1] + jit_ey
        ds = det[i, 0] - s
        if -SENSOR_RANGE_BEHIND <= ds <= SENSOR_RANGE_AHEAD:
            dist[i] = sqrt(ds * ds + (det[i, 1] - ey) ** 2)
    order = np.argsort(dist)
    for k in range(min(K_OBSTACLES, m)):
        i = order[k]
        if not isfinite(dist[i]):
            break
        j = OBST0 + k * OBSTACLE_FIELDS
        obs[j] = 1.0
        obs[j + 1] = det[i, 0] - s
        obs[j + 2] = det[i, 1] - ey
        obs[j + 3], obs[j + 4] = o_vel[i, 0], o_vel[i, 1]
        obs[j + 5] = o_half[i, 0] + c.half_length
        obs[j + 6] = o_half[i, 1] + c.half_width
        obs[j + 7], obs[j + 8], obs[j + 9] = c.detection_std_s, c.detection_std_ey, o_rate[i]
    if lay == LAYOUT_V0:
        forecast_along(obs[WIND0:WIND0 + H_FORECAST], obs[WIND0 + H_FORECAST:ROAD0], s,
                       st[S_VX], c.dt, c.wind_mean, wtab, c.wind_sign, c.wind_bias,
                       c.wind_shift, st[S_TURB], c.turbulence_phi, c.turbulence_std,
                       c.forecast_bias_std, c.forecast_error_growth, c.wind_trend,
                       c.forecast_location_std)
        obs[ROAD0], obs[ROAD0 + 1], _, _ = bounds_at(s, cfg, etab)
        obs[ROAD0 + 2], obs[ROAD0 + 3] = c.e_ref, c.v_ref
        for j in range(R_ROAD):
            obs[ROAD0 + 4 + j] = interp1(s + j * DS_ROAD, ks, kv)
    else:
        forecast_ahead(obs[WIND0:WIND0 + N_AHEAD], obs[WIND0 + N_AHEAD:V1_ROAD0], s,
                       st[S_VX], DS_AHEAD, c.dt, c.wind_mean, wtab, c.wind_sign,
                       c.wind_bias, c.wind_shift, st[S_TURB], c.turbulence_phi,
                       c.turbulence_std, c.forecast_bias_std, c.forecast_error_growth,
                       c.wind_trend, c.forecast_location_std)
        obs[V1_ROAD0], obs[V1_ROAD0 + 1] = c.e_ref, c.v_ref
        r_lo, r_hi, r_k = V1_ROAD0 + 2, V1_ROAD0 + 2 + N_AHEAD, V1_ROAD0 + 2 + 2 * N_AHEAD
        bounds_along(s, DS_AHEAD, cfg, etab, obs[r_lo:r_hi], obs[r_hi:r_k])
        for j in range(N_AHEAD):
            obs[r_k + j] = interp1(s + j * DS_AHEAD, ks, kv)
    for i in range(obs.shape[0]):
        obs[i] = min(max(obs[i], lo[i]), hi[i])
    return clearance


@njit(cache=True)
def env_step(st, action, cfg, p, ks, kv, wtab, o_pos, o_vel, o_head, o_half, o_active, o_rate,
             det_off, key, obs, lo, hi, out, rtab, etab, lay):
    """One control step in place: ``st`` advances, ``obs`` and ``out`` (R_* fields) are filled.
    ``o_*`` is the true obstacle frame at the END of the step."""
    c = cfg[0]  # the env's CONSTANTS record
    dt = c.dt
    # Actuators: normalised action -> physical command, then rate limits (thesis eq. 3.9).
    a0 = min(max(action[0], -1.0), 1.0)
    a1 = min(max(action[1], -1.0), 1.0)
    d_cmd = a0 * c.delta_max
    ax_cmd = a1 * c.a_max if a1 >= 0 else -a1 * c.a_min
    dd = min(max(d_cmd - st[S_DELTA], -c.delta_rate_max * dt), c.delta_rate_max * dt)
    da = min(max(ax_cmd - st[S_AX], -c.a_rate_max * dt), c.a_rate_max * dt)
    u = np.empty(2)
    u[0], u[1] = st[S_DELTA] + dd, st[S_AX] + da
    # Plant with the true wind, held over the step.
    w_y = true_lateral_wind(st, cfg, wtab)
    x = st[0:6].copy()
    xn = rk4_step(x, u, dt, int(c.n_substeps), ks, kv, c.wind_longitudinal, w_y, p)
    ay = (xn[1] - x[1]) / dt + 0.5 * (x[0] + xn[0]) * 0.5 * (x[2] + xn[2])
    jerk = (ay - st[S_AY]) / dt if st[S_STEP] > 0 else 0.0
    for i in range(6):
        st[i] = xn[i]
    st[S_DELTA], st[S_AX], st[S_AY] = u[0], u[1], ay
    phi = c.turbulence_phi
    st[S_TURB] = phi * st[S_TURB] + c.turbulence_std * sqrt(1.0 - phi * phi) * hash_normal(
        key, np.int64(st[S_STEP]), 1)
    st[S_T] += dt
    st[S_STEP] += 1.0
    clearance = observe(st, cfg, ks, kv, wtab, o_pos, o_vel, o_head, o_half, o_active, o_rate,
                        det_off, key, obs, lo, hi, rtab, etab, lay)
    # Scoring on the truth: bodies overlap (collision), body over the road edge (offroad).
    ey = st[S_EY]
    collision = clearance < 0.0
    b_lo, b_hi, right, left = bounds_at(st[S_S], cfg, etab)
    offroad = (ey - c.half_width < right) or (ey + c.half_width > left)
    bound = (ey < b_lo) or (ey > b_hi)
    reason = 0
    finite = True
    for i in range(6):
        finite = finite and isfinite(st[i])
    if not finite:
        reason = 5
    elif collision:
        reason = 1
    elif offroad:
        reason = 2
    elif abs(st[S_EPSI]) > 0.5 * pi:
        reason = 3
    elif st[S_VX] < STALL_SPEED:
        reason = 4
    progress = (xn[5] - x[5]) / (c.v_ref * dt)
    drate = dd / dt
    ey_n = (ey - c.e_ref) / c.lane_width
    reward = (min(progress, 1.0) - c.w_ey * ey_n * ey_n
              - c.w_lat * (ay / 3.0) ** 2 - c.w_jerk * (jerk / 10.0) ** 2
              - c.w_steer * (drate / 0.5) ** 2)
    if reason != 0:
        reward -= c.crash_penalty
        if not isfinite(reward):
            reward = -c.crash_penalty
    out[R_REWARD] = reward
    out[R_COST] = 1.0 if (collision or offroad or bound) else 0.0
    out[R_COLLISION] = 1.0 if collision else 0.0
    out[R_OFFROAD] = 1.0 if offroad else 0.0
    out[R_CLEARANCE] = clearance
    out[R_WIND] = w_y
    out[R_DELTA], out[R_AX] = u[0], u[1]
    out[R_REASON] = reason
    out[R_ALAT], out[R_JERK], out[R_PROGRESS], out[R_DRATE] = ay, jerk, progress, drate
    out[R_BOUND] = 1.0 if bound else 0.0
    return reason
