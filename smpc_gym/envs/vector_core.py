"""Compiled loops of the vector env: every sub-env advanced by :func:`core.env_step`, the
NEXT_STEP autoreset, the float32 observation and the per-step outputs written in the same pass.

A sub-env's next episode is drawn ahead (by :class:`~smpc_gym.envs.vector.RoadVectorEnv`, from
its own generator in the order :class:`~smpc_gym.envs.road_env.RoadEnv` draws it) into
:class:`Pending`; the loop starts it in place when the last step ended the episode. The serial
and the parallel driver run the same per-env body, so results do not depend on the thread
count.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from ..obstacles.streams import headings_from_velocity, waypoint_positions
from . import core

# --- per-env draws of a pending episode (p_wind columns) -------------------------------
W_SIGN, W_BIAS, W_SHIFT, W_TREND = range(4)
N_WIND = 4

# --- per-env step flags (flags columns) ---------------------------------------------------
F_TERMINATED, F_TRUNCATED, F_RESET = range(3)
N_FLAGS = 3


class World(NamedTuple):
    """What every sub-env shares, read-only: plant, road, wind, observation layout, limits."""

    params: np.ndarray
    """The vehicle's parameter vector (``VehicleParams.as_array``)."""
    knots_s: np.ndarray
    """Road curvature knots: arc length (m)."""
    knots_kappa: np.ndarray
    """Road curvature at the knots (1/m)."""
    wind_table: np.ndarray
    """The wind profile's table (``WindSpec.table``)."""
    world_table: np.ndarray
    """Road-to-world table (``Road.world_table``)."""
    edge_table: np.ndarray
    """Road edges along s (``Road.edge_table``)."""
    obs_low: np.ndarray
    """Lower clip of every observation value."""
    obs_high: np.ndarray
    """Upper clip of every observation value."""
    layout: int
    """Observation layout code (``layout.LAYOUT_V0`` / ``LAYOUT_V1``)."""
    base_cfg: np.ndarray
    """(1,) record of ``core.CONSTANTS`` before an episode's wind draws."""
    max_steps: int
    """Truncation after this many steps; -1: none."""
    obstacle_rate: np.ndarray
    """(M,) growth rate of each obstacle's position std (m/s), as observed."""


class Episodes(NamedTuple):
    """The live episode of each of the N sub-envs (one row each)."""

    state: np.ndarray
    """(N, core.N_STATE) plant and bookkeeping state."""
    cfg: np.ndarray
    """(N,) records of ``core.CONSTANTS``, with this episode's wind draws."""
    tables: np.ndarray
    """(N, M, W, 3) obstacle waypoint tables."""
    n_wp: np.ndarray
    """(N, M) waypoints used per obstacle."""
    half: np.ndarray
    """(N, M, 2) obstacle half length and width (m)."""
    active: np.ndarray
    """(N, M) whether each obstacle slot holds an obstacle."""
    det_off: np.ndarray
    """(N, M, 2) the episode's constant detection offsets (s, e_y) (m)."""
    keys: np.ndarray
    """(N,) the random-number key of each episode."""
    steps: np.ndarray
    """(N,) steps taken in the episode."""


class Pending(NamedTuple):
    """The next episode of each sub-env, drawn ahead (started in place at an autoreset)."""

    state: np.ndarray
    wind: np.ndarray
    """(N, N_WIND) the wind draws (W_* columns)."""
    tables: np.ndarray
    n_wp: np.ndarray
    det_off: np.ndarray
    keys: np.ndarray


class Frame(NamedTuple):
    """Scratch of the loop: the true obstacle frame and the float64 observation."""

    pos: np.ndarray
    """(N, M, 2) obstacle positions (s, e_y)."""
    vel: np.ndarray
    """(N, M, 2) obstacle velocities."""
    head: np.ndarray
    """(N, M) obstacle headings."""
    obs64: np.ndarray
    """(N, dim) observation before the float32 cast."""


class Outputs(NamedTuple):
    """What one vector step returns (fresh arrays per step)."""

    obs: np.ndarray
    """(N, dim) float32 observation."""
    out: np.ndarray
    """(N, core.N_OUT) per-step outputs (``core.R_*``)."""
    flags: np.ndarray
    """(N, N_FLAGS) terminated, truncated, reset."""
    truth: np.ndarray
    """(N, M, 5) true s, e_y, heading, length, width of each obstacle."""


@njit(cache=True)
def _frame(e, t, live, frame):
    waypoint_positions(t, live.tables[e], live.n_wp[e], frame.pos[e], frame.vel[e])
    headings_from_velocity(frame.vel[e], frame.head[e])


@njit(cache=True)
def _start_episode(e, world, live, pending):
    # The pending draws of sub-env e become its live episode (road_env.constants: only the
    # wind fields of the constant vector depend on the episode).
    live.state[e, :] = pending.state[e]
    cfg = live.cfg
    cfg[e] = world.base_cfg[0]
    cfg[e].wind_sign = pending.wind[e, W_SIGN]
    cfg[e].wind_bias = pending.wind[e, W_BIAS]
    cfg[e].wind_shift = pending.wind[e, W_SHIFT]
    cfg[e].wind_trend = pending.wind[e, W_TREND]
    live.tables[e, :, :, :] = pending.tables[e]
    live.n_wp[e, :] = pending.n_wp[e]
    live.det_off[e, :, :] = pending.det_off[e]
    live.keys[e] = pending.keys[e]


@njit(cache=True)
def _one(e, world, live, pending, frame, res, action, start):
    """Sub-env e: start its pending episode (``start[e]``) or advance it one step; write its
    float32 observation, outputs, flags and obstacle truth into ``res``."""
    st, o, flags = live.state[e], res.out[e], res.flags
    pos, vel, head, obs64 = frame.pos[e], frame.vel[e], frame.head[e], frame.obs64[e]
    w = world
    if start[e]:
        _start_episode(e, world, live, pending)
        _frame(e, st[core.S_T], live, frame)
        o[:] = 0.0
        o[core.R_CLEARANCE] = core.observe(
            st, live.cfg[e:e + 1], w.knots_s, w.knots_kappa, w.wind_table, pos, vel, head,
            live.half[e], live.active[e], w.obstacle_rate, live.det_off[e], live.keys[e],
            obs64, w.obs_low, w.obs_high, w.world_table, w.edge_table, w.layout)
        o[core.R_WIND] = core.true_lateral_wind(st, live.cfg[e:e + 1], w.wind_table)
        o[core.R_DELTA], o[core.R_AX] = st[core.S_DELTA], st[core.S_AX]
        live.steps[e] = 0
        flags[e, F_TERMINATED] = False
        flags[e, F_TRUNCATED] = False
        flags[e, F_RESET] = True
    else:
        _frame(e, st[core.S_T] + live.cfg[e].dt, live, frame)
        reason = core.env_step(st, action[e], live.cfg[e:e + 1], w.params, w.knots_s,
                               w.knots_kappa, w.wind_table, pos, vel, head, live.half[e],
                               live.active[e],
                               w.obstacle_rate, live.det_off[e], live.keys[e], obs64,
                               w.obs_low, w.obs_high, o, w.world_table, w.edge_table, w.layout)
        live.steps[e] += 1
        flags[e, F_TERMINATED] = reason != 0
        flags[e, F_TRUNCATED] = reason == 0 and 0 <= w.max_steps <= live.steps[e]
        flags[e, F_RESET] = False
    for j in range(obs64.shape[0]):
        res.obs[e, j] = obs64[j]
    half, truth = live.half[e], res.truth[e]
    for i in range(half.shape[0]):
        truth[i, 0], truth[i, 1], truth[i, 2] = pos[i, 0], pos[i, 1], head[i]
        truth[i, 3], truth[i, 4] = 2.0 * half[i, 0], 2.0 * half[i, 1]


# The loops' compiled entries take the structures' fields as flat arguments (numba's
# dispatcher types a flat array argument in C, a named tuple of arrays in Python: about 17 us
# more per call) and put the structures back together inside; _split's slices follow the
# field counts checked below.
_SIZES = (len(World._fields), len(Episodes._fields), len(Pending._fields), len(Frame._fields),
          len(Outputs._fields))
assert _SIZES == (12, 9, 6, 4, 4), _SIZES


@njit(cache=True)
def _split(args):
    return (World(*args[0:12]), Episodes(*args[12:21]), Pending(*args[21:27]),
            Frame(*args[27:31]), Outputs(*args[31:35]), args[35], args[36])


@njit(cache=True)
def _serial(*args):
    world, live, pending, frame, res, action, start = _split(args)
    for e in range(live.state.shape[0]):
        _one(e, world, live, pending, frame, res, action, start)


@njit(cache=True, parallel=True)
def _parallel_loop(world, live, pending, frame, res, action, start):
    for e in prange(live.state.shape[0]):
        _one(e, world, live, pending, frame, res, action, start)


@njit(cache=True)
def _parallel(*args):  # the parallel loop gets the structures built here (numba's parfors
    # cannot capture tuples built inside the parallel function itself)
    _parallel_loop(*_split(args))


def vector_step_serial(world: World, live: Episodes, pending: Pending, frame: Frame,
                       res: Outputs, action: np.ndarray, start: np.ndarray) -> None:
    """One vector step, sub-envs in order on the calling thread: the sub-envs with
    ``start[e]`` begin their pending episode, the others advance by ``action[e]`` (N, 2)."""
    _serial(*world, *live, *pending, *frame, *res, action, start)


def vector_step_parallel(world: World, live: Episodes, pending: Pending, frame: Frame,
                         res: Outputs, action: np.ndarray, start: np.ndarray) -> None:
    """:func:`vector_step_serial` with the sub-envs spread over numba's threads."""
    _parallel(*world, *live, *pending, *frame, *res, action, start)
