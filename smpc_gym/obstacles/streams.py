"""Obstacle streams: where the obstacles truly are at time t, and how they are detected.

A stream hands the env, at each control step, the TRUE state of up to ``max_obstacles``
obstacles as an :class:`ObstacleFrame`. Built-in: :class:`ScriptedStream` (static,
constant-velocity and waypoint-scripted obstacles). Later traffic sources (highway-env live and
replay) implement the same :class:`ObstacleStream` interface.

Detection (thesis 3.1.5 names it as a source of uncertainty): the observation reports
``true position + per-episode offset + per-step jitter`` (Gaussian, std in
:class:`DetectionNoise`) and that std; clearance and collision are judged on the truth.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from math import atan2

import numpy as np
from numba import njit


@dataclass(frozen=True)
class DetectionNoise:
    """Gaussian detection error of obstacle positions (m). Nonzero by default."""

    offset_std_s: float = 0.5
    """Per-episode offset std along s (m): a biased range estimate."""
    offset_std_ey: float = 0.15
    """Per-episode offset std along e_y (m)."""
    jitter_std_s: float = 0.3
    """Per-step jitter std along s (m)."""
    jitter_std_ey: float = 0.1
    """Per-step jitter std along e_y (m)."""

    def __post_init__(self) -> None:
        for k in ("offset_std_s", "offset_std_ey", "jitter_std_s", "jitter_std_ey"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"detection.{k} must be finite and >= 0 m, got {v!r}")

    @property
    def std(self) -> tuple[float, float]:
        """Total std of a detection (s, e_y): sqrt(offset^2 + jitter^2) (m)."""
        return (float(np.hypot(self.offset_std_s, self.jitter_std_s)),
                float(np.hypot(self.offset_std_ey, self.jitter_std_ey)))


@dataclass(frozen=True)
class ObstacleSpec:
    """One scripted obstacle. Its position at time t is piecewise linear through ``waypoints``
    [(t, s, e_y), ...] if given, else ``(s0 + v_s t, e_y + v_ey t)``. Jitters randomise the
    start per episode (uniform in +-jitter)."""

    s0: float
    """Initial position along the road (m)."""
    e_y: float = 0.0
    """Initial lateral position (m)."""
    v_s: float = 0.0
    """Velocity along s (m/s)."""
    v_ey: float = 0.0
    """Lateral velocity (m/s)."""
    length: float = 4.8
    """Body length (m)."""
    width: float = 1.9
    """Body width (m)."""
    s0_jitter: float = 0.0
    """Half range of the uniform per-episode shift of s0 (m)."""
    e_y_jitter: float = 0.0
    """Half range of the uniform per-episode shift of e_y (m)."""
    v_s_jitter: float = 0.0
    """Half range of the uniform per-episode change of v_s (m/s)."""
    waypoints: tuple[tuple[float, float, float], ...] = ()
    """Optional scripted path (t s, s m, e_y m) with increasing t; held after the last."""

    def __post_init__(self) -> None:
        for k in ("s0", "e_y", "v_s", "v_ey"):
            if not np.isfinite(getattr(self, k)):
                raise ValueError(f"obstacle.{k} must be finite, got {getattr(self, k)!r}")
        for k in ("length", "width"):
            if not getattr(self, k) > 0:
                raise ValueError(f"obstacle.{k} must be > 0 m, got {getattr(self, k)!r}")
        for k in ("s0_jitter", "e_y_jitter", "v_s_jitter"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"obstacle.{k} must be >= 0, got {getattr(self, k)!r}")
        wp = tuple(tuple(float(v) for v in w) for w in self.waypoints)
        if any(len(w) != 3 for w in wp) or any(
                wp[i + 1][0] <= wp[i][0] for i in range(len(wp) - 1)):
            raise ValueError("obstacle.waypoints must be (t, s, e_y) triples with increasing t")
        object.__setattr__(self, "waypoints", wp)


@dataclass
class ObstacleFrame:
    """True obstacle states at one instant, arrays over ``max_obstacles`` slots."""

    pos: np.ndarray
    """(M, 2) true (s, e_y) (m)."""
    vel: np.ndarray
    """(M, 2) true (v_s, v_ey) (m/s)."""
    half: np.ndarray
    """(M, 2) half length and half width of the body (m), NOT inflated."""
    active: np.ndarray
    """(M,) bool: slot holds an obstacle."""
    sigma_rate: np.ndarray
    """(M,) growth of the prediction std per second of lead time (m/s); 0 if the motion is
    known to be constant."""
    heading: np.ndarray = field(default=None)  # type: ignore[assignment]
    """(M,) true body heading relative to the road (rad, CCW); default: the direction of
    the velocity (0 when at rest), as for a vehicle without side slip."""

    def __post_init__(self) -> None:
        if self.heading is None:
            self.heading = np.empty(self.pos.shape[0])
            headings_from_velocity(self.vel, self.heading)

    def truth(self) -> np.ndarray:
        """(M_present, 5) true s, e_y, heading, length, width of the present obstacles
        (m, m, rad, m, m): what collisions and clearances are judged on."""
        return _truth_rows(self.pos, self.heading, self.half, self.active)


#: Below this speed (m/s) an obstacle's heading is taken along the road (a parked vehicle).
AT_REST = 0.1


@njit(cache=True)
def _truth_rows(pos, heading, half, active):
    n = 0
    for i in range(active.shape[0]):
        n += 1 if active[i] else 0
    out = np.empty((n, 5))
    r = 0
    for i in range(active.shape[0]):
        if active[i]:
            out[r, 0], out[r, 1], out[r, 2] = pos[i, 0], pos[i, 1], heading[i]
            out[r, 3], out[r, 4] = 2.0 * half[i, 0], 2.0 * half[i, 1]
            r += 1
    return out


@njit(cache=True)
def headings_from_velocity(vel, out):
    """Fill ``out`` (M,) with the direction of each velocity (v_s, v_ey) (rad; 0 at rest)."""
    for i in range(vel.shape[0]):
        vs, ve = vel[i, 0], vel[i, 1]
        out[i] = atan2(ve, vs) if vs * vs + ve * ve > AT_REST * AT_REST else 0.0


class ObstacleStream(ABC):
    """Source of true obstacle states for an env."""

    max_obstacles: int

    @abstractmethod
    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode (draw randomised starts from ``rng``)."""

    @abstractmethod
    def frame(self, t: float) -> ObstacleFrame:
        """True states at time t (s) since the episode start."""

    @property
    def horizon(self) -> float | None:
        """Time (s) at which the current episode's source ends (the env truncates there), or
        None: no end of its own."""
        return None

    def episode_start(self) -> np.ndarray | None:
        """Optional ego start of the episode just reset: (s m, e_y m, speed m/s, reference
        speed m/s), e.g. where the recorded vehicle the ego replaces was; None: the
        scenario's own start."""
        return None

    def advance(self, t: float, ego_state: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Called after each control step with the ego's new state (reactive streams)."""

    @property
    def traffic_collisions(self) -> int:
        """Collisions that began among the obstacles themselves (not the ego) at the last
        frame; 0 for streams whose obstacles cannot collide."""
        return 0

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources."""


@njit(cache=True)
def waypoint_positions(t, table, n_wp, pos, vel):
    """Positions and velocities at time t from per-obstacle waypoint tables.

    ``table`` (M, W, 3) rows (t_i, s_i, e_y_i); ``n_wp`` (M,) used rows. One row: static at that
    point. Two or more: linear between rows, held after the last (velocity 0 there), and the
    first segment's velocity extrapolated backward before the first row.
    """
    for i in range(table.shape[0]):
        n = n_wp[i]
        if n == 1:
            pos[i, 0], pos[i, 1] = table[i, 0, 1], table[i, 0, 2]
            vel[i, 0], vel[i, 1] = 0.0, 0.0
            continue
        j = 0
        while j < n - 2 and t >= table[i, j + 1, 0]:
            j += 1
        t0, t1 = table[i, j, 0], table[i, j + 1, 0]
        vs = (table[i, j + 1, 1] - table[i, j, 1]) / (t1 - t0)
        ve = (table[i, j + 1, 2] - table[i, j, 2]) / (t1 - t0)
        if t >= table[i, n - 1, 0]:
            pos[i, 0], pos[i, 1] = table[i, n - 1, 1], table[i, n - 1, 2]
            vel[i, 0], vel[i, 1] = 0.0, 0.0
        else:
            pos[i, 0] = table[i, j, 1] + vs * (t - t0)
            pos[i, 1] = table[i, j, 2] + ve * (t - t0)
            vel[i, 0], vel[i, 1] = vs, ve


class ScriptedStream(ObstacleStream):
    """Static, constant-velocity and waypoint obstacles from :class:`ObstacleSpec` s."""

    _FAR_T = 1e6  # constant velocity = a straight segment to a time no episode reaches

    def __init__(self, specs: tuple[ObstacleSpec, ...], max_obstacles: int | None = None):
        self.specs = tuple(specs)
        self.max_obstacles = max(len(self.specs), 1) if max_obstacles is None else max_obstacles
        if len(self.specs) > self.max_obstacles:
            raise ValueError(f"{len(self.specs)} obstacles exceed max_obstacles="
                             f"{self.max_obstacles}")
        m = self.max_obstacles
        w = max([2] + [len(s.waypoints) for s in self.specs])
        self.table = np.zeros((m, w, 3))
        self.n_wp = np.ones(m, dtype=np.int64)
        self._pos, self._vel = np.zeros((m, 2)), np.zeros((m, 2))
        self._half = np.zeros((m, 2))
        self._head = np.zeros(m)
        self._active = np.zeros(m, dtype=bool)
        self._rate0 = np.zeros(m)
        for i, sp in enumerate(self.specs):
            self._half[i] = 0.5 * sp.length, 0.5 * sp.width
            self._active[i] = True
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        u = rng.uniform(-1.0, 1.0, size=(max(len(self.specs), 1), 3))
        for i, sp in enumerate(self.specs):
            if sp.waypoints:
                wp = np.asarray(sp.waypoints)
                wp[:, 1] += sp.s0_jitter * u[i, 0]
                wp[:, 2] += sp.e_y_jitter * u[i, 1]
                self.table[i, : len(wp)] = wp
                self.n_wp[i] = len(wp)
                continue
            s0 = sp.s0 + sp.s0_jitter * u[i, 0]
            e0 = sp.e_y + sp.e_y_jitter * u[i, 1]
            vs = sp.v_s + sp.v_s_jitter * u[i, 2]
            self.table[i, 0] = 0.0, s0, e0
            if vs == 0.0 and sp.v_ey == 0.0:
                self.n_wp[i] = 1
            else:
                self.table[i, 1] = self._FAR_T, s0 + vs * self._FAR_T, e0 + sp.v_ey * self._FAR_T
                self.n_wp[i] = 2

    def frame(self, t: float) -> ObstacleFrame:
        waypoint_positions(t, self.table, self.n_wp, self._pos, self._vel)
        headings_from_velocity(self._vel, self._head)
        return ObstacleFrame(self._pos, self._vel, self._half, self._active, self._rate0,
                             self._head)
