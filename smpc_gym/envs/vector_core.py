"""Compiled loops of the vector env: every sub-env advanced by :func:`core.env_step`, the
NEXT_STEP autoreset, the float32 observation and the per-step outputs written in the same pass.

A sub-env's next episode is drawn ahead (by :class:`~smpc_gym.envs.vector.RoadVectorEnv`, from
its own generator in the order :class:`~smpc_gym.envs.road_env.RoadEnv` draws it) into the
``p_*`` arrays; the loop starts it in place when the last step ended the episode. The serial
and the parallel driver run the same per-env body, so results do not depend on the thread
count.
"""

from __future__ import annotations

from numba import njit, prange

from ..obstacles.streams import headings_from_velocity, waypoint_positions
from . import core

# --- per-env draws of a pending episode (p_wind columns) -------------------------------
W_SIGN, W_BIAS, W_SHIFT, W_TREND = range(4)
N_WIND = 4

# --- per-env step flags (flags columns) ---------------------------------------------------
F_TERMINATED, F_TRUNCATED, F_RESET = range(3)
N_FLAGS = 3


@njit(cache=True)
def _frame(e, t, tables, n_wp, pos, vel, head):
    waypoint_positions(t, tables[e], n_wp[e], pos[e], vel[e])
    headings_from_velocity(vel[e], head[e])


@njit(cache=True)
def _start_episode(e, st, cfg, base_cfg, tables, n_wp, det_off, keys, p_st, p_wind, p_tables,
                   p_nwp, p_det, p_keys):
    # The pending draws of sub-env e become its live episode (road_env.constants: only the
    # wind fields of the constant vector depend on the episode).
    st[e, :] = p_st[e]
    cfg[e, :] = base_cfg
    cfg[e, core.C_WSIGN] = p_wind[e, W_SIGN]
    cfg[e, core.C_WBIAS] = p_wind[e, W_BIAS]
    cfg[e, core.C_WSHIFT] = p_wind[e, W_SHIFT]
    cfg[e, core.C_WTREND] = p_wind[e, W_TREND]
    tables[e, :, :, :] = p_tables[e]
    n_wp[e, :] = p_nwp[e]
    det_off[e, :, :] = p_det[e]
    keys[e] = p_keys[e]


@njit(cache=True)
def _one(e, st, action, cfg, base_cfg, p, ks, kv, wtab, tables, n_wp, o_half, o_active,
         det_off, keys, lo, hi, rtab, etab, lay, steps, max_steps, start, p_st, p_wind, p_tables,
         p_nwp,
         p_det, p_keys, pos, vel, head, rate, obs64, obs32, out, flags, truth):
    """Sub-env e: start its pending episode (``start[e]``) or advance it one step; write its
    float32 observation, outputs, flags and obstacle truth."""
    o = out[e]
    if start[e]:
        _start_episode(e, st, cfg, base_cfg, tables, n_wp, det_off, keys, p_st, p_wind,
                       p_tables, p_nwp, p_det, p_keys)
        _frame(e, st[e, core.S_T], tables, n_wp, pos, vel, head)
        o[:] = 0.0
        o[core.R_CLEARANCE] = core.observe(
            st[e], cfg[e], ks, kv, wtab, pos[e], vel[e], head[e], o_half[e], o_active[e], rate,
            det_off[e], keys[e], obs64[e], lo, hi, rtab, etab, lay)
        o[core.R_WIND] = core.true_lateral_wind(st[e], cfg[e], wtab)
        o[core.R_DELTA], o[core.R_AX] = st[e, core.S_DELTA], st[e, core.S_AX]
        steps[e] = 0
        flags[e, F_TERMINATED] = False
        flags[e, F_TRUNCATED] = False
        flags[e, F_RESET] = True
    else:
        _frame(e, st[e, core.S_T] + cfg[e, core.C_DT], tables, n_wp, pos, vel, head)
        reason = core.env_step(st[e], action[e], cfg[e], p, ks, kv, wtab, pos[e], vel[e],
                               head[e], o_half[e], o_active[e], rate, det_off[e], keys[e],
                               obs64[e], lo, hi, o, rtab, etab, lay)
        steps[e] += 1
        flags[e, F_TERMINATED] = reason != 0
        flags[e, F_TRUNCATED] = reason == 0 and 0 <= max_steps <= steps[e]
        flags[e, F_RESET] = False
    for j in range(obs64.shape[1]):
        obs32[e, j] = obs64[e, j]
    for i in range(o_half.shape[1]):
        truth[e, i, 0], truth[e, i, 1], truth[e, i, 2] = pos[e, i, 0], pos[e, i, 1], head[e, i]
        truth[e, i, 3], truth[e, i, 4] = 2.0 * o_half[e, i, 0], 2.0 * o_half[e, i, 1]


@njit(cache=True)
def vector_step_serial(st, action, cfg, base_cfg, p, ks, kv, wtab, tables, n_wp, o_half,
                       o_active, det_off, keys, lo, hi, rtab, etab, lay, steps, max_steps, start,
                       p_st,
                       p_wind, p_tables, p_nwp, p_det, p_keys, pos, vel, head, rate, obs64,
                       obs32, out, flags, truth):
    """One vector step, sub-envs in order on the calling thread (arguments: :func:`_one`)."""
    for e in range(st.shape[0]):
        _one(e, st, action, cfg, base_cfg, p, ks, kv, wtab, tables, n_wp, o_half, o_active,
             det_off, keys, lo, hi, rtab, etab, lay, steps, max_steps, start, p_st, p_wind,
             p_tables,
             p_nwp, p_det, p_keys, pos, vel, head, rate, obs64, obs32, out, flags, truth)


@njit(cache=True, parallel=True)
def vector_step_parallel(st, action, cfg, base_cfg, p, ks, kv, wtab, tables, n_wp, o_half,
                         o_active, det_off, keys, lo, hi, rtab, etab, lay, steps, max_steps, start,
                         p_st,
                         p_wind, p_tables, p_nwp, p_det, p_keys, pos, vel, head, rate, obs64,
                         obs32, out, flags, truth):
    """:func:`vector_step_serial` with the sub-envs spread over numba's threads."""
    for e in prange(st.shape[0]):
        _one(e, st, action, cfg, base_cfg, p, ks, kv, wtab, tables, n_wp, o_half, o_active,
             det_off, keys, lo, hi, rtab, etab, lay, steps, max_steps, start, p_st, p_wind,
             p_tables,
             p_nwp, p_det, p_keys, pos, vel, head, rate, obs64, obs32, out, flags, truth)
