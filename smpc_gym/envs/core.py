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

# --- per-env constants ------------------------------------------------------------------
(C_DT, C_NSUB, C_DMAX, C_DRATE, C_AMIN, C_AMAX, C_ARATE, C_VREF, C_EREF, C_HL, C_HW,
 C_BLO, C_BHI, C_EDGE_LO, C_EDGE_HI, C_WBASE, C_WX, C_WSIGN, C_WBIAS, C_WSHIFT, C_PHI, C_SIGU,
 C_BIAS_STD, C_GROWTH, C_W_EY, C_W_LAT, C_W_JERK, C_W_STEER, C_CRASH, C_LANE_W, C_JIT_S,
 C_JIT_EY, C_SIG_S, C_SIG_EY, C_WTREND, C_WLOC) = range(36)
N_CFG = 36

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
    return cfg[C_WSIGN] * mean_profile(st[S_S], cfg[C_WBASE], wtab, 0.0) + st[S_TURB]


@njit(cache=True)
def body_clearance(st, cfg, o_pos, o_head, o_half, o_active, rtab):
    """The truth: signed distance (m) between the ego's body and the nearest obstacle body,
    oriented rectangles in the world (the road frame placed by ``rtab``, road.world_table);
    negative = penetration depth, inf without obstacles. The ego's rectangle is centred at its
    CoG with heading e_psi relative to the road."""
    xe, ye, he = road_to_world(st[S_S], st[S_EY], st[S_EPSI], rtab, WORLD_DS)
    le, we = 2.0 * cfg[C_HL], 2.0 * cfg[C_HW]
    clearance = np.inf
    for i in range(o_pos.shape[0]):
        if o_active[i]:
            xo, yo, ho = road_to_world(o_pos[i, 0], o_pos[i, 1], o_head[i], rtab, WORLD_DS)
            clearance = min(clearance, rectangles_signed_distance(
                xe, ye, he, le, we, xo, yo, ho, 2.0 * o_half[i, 0], 2.0 * o_half[i, 1]))
    return clearance


@njit(cache=True)
def edges_at(s, etab):
    """(right, left) road edges (m) at s from ``etab`` rows (s, right, left) (road.edge_table):
    linear between rows, held outside."""
    n = etab.shape[0]
    if n == 1 or s <= etab[0, 0]:
        return etab[0, 1], etab[0, 2]
    if s >= etab[n - 1, 0]:
        return etab[n - 1, 1], etab[n - 1, 2]
    i = 0
    while etab[i + 1, 0] < s:
        i += 1
    w = (s - etab[i, 0]) / (etab[i + 1, 0] - etab[i, 0])
    return (etab[i, 1] + w * (etab[i + 1, 1] - etab[i, 1]),
            etab[i, 2] + w * (etab[i + 1, 2] - etab[i, 2]))


@njit(cache=True)
def bounds_at(s, cfg, etab):
    """(e_y bound low, high, road edge right, left) at s (m). A one-row ``etab`` (constant
    edges) gives the constants themselves, bit for bit."""
    if etab.shape[0] == 1:
        return cfg[C_BLO], cfg[C_BHI], cfg[C_EDGE_LO], cfg[C_EDGE_HI]
    right, left = edges_at(s, etab)
    return (right + (cfg[C_BLO] - cfg[C_EDGE_LO]), left - (cfg[C_EDGE_HI] - cfg[C_BHI]),
            right, left)


@njit(cache=True)
def observe(st, cfg, ks, kv, wtab, o_pos, o_vel, o_head, o_half, o_active, o_rate, det_off, key,
            obs, lo, hi, rtab, etab, lay):
    """Fill ``obs`` (layout.py; ``lay`` LAYOUT_V0 or LAYOUT_V1) from the state and the TRUE
    obstacle frame; returns the true clearance (m) between the bodies (:func:`body_clearance`).
    The e_y bounds are those of the road edges (``etab``, road.edge_table): at the ego's s in
    v0, along the road-ahead grid in v1."""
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
        det[i, 0] = o_pos[i, 0] + det_off[i, 0] + cfg[C_JIT_S] * hash_normal(key, step, 2 + 2 * i)
        det[i, 1] = o_pos[i, 1] + det_off[i, 1] + cfg[C_JIT_EY] * hash_normal(key, step,
                                                                              3 + 2 * i)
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
        obs[j + 5] = o_half[i, 0] + cfg[C_HL]
        obs[j + 6] = o_half[i, 1] + cfg[C_HW]
        obs[j + 7], obs[j + 8], obs[j + 9] = cfg[C_SIG_S], cfg[C_SIG_EY], o_rate[i]
    if lay == LAYOUT_V0:
        forecast_along(obs[WIND0:WIND0 + H_FORECAST], obs[WIND0 + H_FORECAST:ROAD0], s,
                       st[S_VX], cfg[C_DT], cfg[C_WBASE], wtab, cfg[C_WSIGN], cfg[C_WBIAS],
                       cfg[C_WSHIFT], st[S_TURB], cfg[C_PHI], cfg[C_SIGU], cfg[C_BIAS_STD],
                       cfg[C_GROWTH], cfg[C_WTREND], cfg[C_WLOC])
        obs[ROAD0], obs[ROAD0 + 1], _, _ = bounds_at(s, cfg, etab)
        obs[ROAD0 + 2], obs[ROAD0 + 3] = cfg[C_EREF], cfg[C_VREF]
        for j in range(R_ROAD):
            obs[ROAD0 + 4 + j] = interp1(s + j * DS_ROAD, ks, kv)
    else:
        forecast_ahead(obs[WIND0:WIND0 + N_AHEAD], obs[WIND0 + N_AHEAD:V1_ROAD0], s,
                       st[S_VX], DS_AHEAD, cfg[C_DT], cfg[C_WBASE], wtab, cfg[C_WSIGN],
                       cfg[C_WBIAS], cfg[C_WSHIFT], st[S_TURB], cfg[C_PHI], cfg[C_SIGU],
                       cfg[C_BIAS_STD], cfg[C_GROWTH], cfg[C_WTREND], cfg[C_WLOC])
        obs[V1_ROAD0], obs[V1_ROAD0 + 1] = cfg[C_EREF], cfg[C_VREF]
        r_lo, r_hi, r_k = V1_ROAD0 + 2, V1_ROAD0 + 2 + N_AHEAD, V1_ROAD0 + 2 + 2 * N_AHEAD
        for j in range(N_AHEAD):
            sj = s + j * DS_AHEAD
            obs[r_lo + j], obs[r_hi + j], _, _ = bounds_at(sj, cfg, etab)
            obs[r_k + j] = interp1(sj, ks, kv)
    for i in range(obs.shape[0]):
        obs[i] = min(max(obs[i], lo[i]), hi[i])
    return clearance


@njit(cache=True)
def env_step(st, action, cfg, p, ks, kv, wtab, o_pos, o_vel, o_head, o_half, o_active, o_rate,
             det_off, key, obs, lo, hi, out, rtab, etab, lay):
    """One control step in place: ``st`` advances, ``obs`` and ``out`` (R_* fields) are filled.
    ``o_*`` is the true obstacle frame at the END of the step."""
    dt = cfg[C_DT]
    # Actuators: normalised action -> physical command, then rate limits (thesis eq. 3.9).
    a0 = min(max(action[0], -1.0), 1.0)
    a1 = min(max(action[1], -1.0), 1.0)
    d_cmd = a0 * cfg[C_DMAX]
    ax_cmd = a1 * cfg[C_AMAX] if a1 >= 0 else -a1 * cfg[C_AMIN]
    dd = min(max(d_cmd - st[S_DELTA], -cfg[C_DRATE] * dt), cfg[C_DRATE] * dt)
    da = min(max(ax_cmd - st[S_AX], -cfg[C_ARATE] * dt), cfg[C_ARATE] * dt)
    u = np.empty(2)
    u[0], u[1] = st[S_DELTA] + dd, st[S_AX] + da
    # Plant with the true wind, held over the step.
    w_y = true_lateral_wind(st, cfg, wtab)
    x = st[0:6].copy()
    xn = rk4_step(x, u, dt, int(cfg[C_NSUB]), ks, kv, cfg[C_WX], w_y, p)
    ay = (xn[1] - x[1]) / dt + 0.5 * (x[0] + xn[0]) * 0.5 * (x[2] + xn[2])
    jerk = (ay - st[S_AY]) / dt if st[S_STEP] > 0 else 0.0
    for i in range(6):
        st[i] = xn[i]
    st[S_DELTA], st[S_AX], st[S_AY] = u[0], u[1], ay
    phi = cfg[C_PHI]
    st[S_TURB] = phi * st[S_TURB] + cfg[C_SIGU] * sqrt(1.0 - phi * phi) * hash_normal(
        key, np.int64(st[S_STEP]), 1)
    st[S_T] += dt
    st[S_STEP] += 1.0
    clearance = observe(st, cfg, ks, kv, wtab, o_pos, o_vel, o_head, o_half, o_active, o_rate,
                        det_off, key, obs, lo, hi, rtab, etab, lay)
    # Scoring on the truth: bodies overlap (collision), body over the road edge (offroad).
    ey = st[S_EY]
    collision = clearance < 0.0
    b_lo, b_hi, right, left = bounds_at(st[S_S], cfg, etab)
    offroad = (ey - cfg[C_HW] < right) or (ey + cfg[C_HW] > left)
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
    progress = (xn[5] - x[5]) / (cfg[C_VREF] * dt)
    drate = dd / dt
    ey_n = (ey - cfg[C_EREF]) / cfg[C_LANE_W]
    reward = (min(progress, 1.0) - cfg[C_W_EY] * ey_n * ey_n
              - cfg[C_W_LAT] * (ay / 3.0) ** 2 - cfg[C_W_JERK] * (jerk / 10.0) ** 2
              - cfg[C_W_STEER] * (drate / 0.5) ** 2)
    if reason != 0:
        reward -= cfg[C_CRASH]
        if not isfinite(reward):
            reward = -cfg[C_CRASH]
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
