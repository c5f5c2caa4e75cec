"""Live co-simulation with highway-env: its IDM/MOBIL traffic reacts to our ego.

:class:`HighwayLiveStream` writes the ego's pose and speed from OUR plant into highway-env's
ego every control step, advances highway-env's traffic by the same ``dt``, and reads the other
vehicles back. No agent reads highway-env's future: the stream only hands the env the current
states. Collisions among the other vehicles (their true body rectangles overlapping) are
counted once per pair and episode, at their first contact
(:attr:`HighwayLiveStream.traffic_collisions`); they are the traffic's,
never the ego's. Frames and the spawn layout: :mod:`smpc_gym.obstacles.highway_scene`.
highway_env is imported lazily (the ``highway`` extra).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from .geometry import rectangles_overlap
from .highway_scene import HighwayScene, _Scene, from_highway, to_highway
from .streams import ObstacleFrame, ObstacleStream


@njit(cache=True)
def overlapping_pairs(pos, head, half, active, out):
    """Fill ``out`` (P, 2) with the slot pairs (i < j) whose bodies overlap (rectangles at
    ``pos`` (M, 2) m, ``head`` (M,) rad, half sizes ``half`` (M, 2) m, on a straight road);
    returns the number of pairs written (at most P)."""
    m, k = pos.shape[0], 0
    for i in range(m):
        if not active[i]:
            continue
        for j in range(i + 1, m):
            if not active[j]:
                continue
            reach = half[i, 0] + half[j, 0] + half[i, 1] + half[j, 1]
            if abs(pos[i, 0] - pos[j, 0]) > reach or abs(pos[i, 1] - pos[j, 1]) > reach:
                continue
            if rectangles_overlap(pos[i, 0], pos[i, 1], head[i], 2.0 * half[i, 0],
                                  2.0 * half[i, 1], pos[j, 0], pos[j, 1], head[j],
                                  2.0 * half[j, 0], 2.0 * half[j, 1]) and k < out.shape[0]:
                out[k, 0], out[k, 1] = i, j
                k += 1
    return k


class HighwayLiveStream(ObstacleStream):
    """Live co-simulation: highway-env's traffic reacts to our ego.

    Call order (the env does this): ``reset(rng)``, ``advance(0, ego)``, then per step
    ``frame(t + dt)`` (writes the last ego pose into highway-env, steps its traffic by dt and
    reads it) and ``advance(t + dt, ego)``. Vehicles keep their slot while they exist; slots of
    vehicles that leave are freed for ones that enter; more vehicles than slots are dropped
    farthest first.
    """

    def __init__(self, scene: HighwayScene, ego_lane: int, reference_lane: int, dt: float,
                 ego_length: float = 4.8, ego_width: float = 1.9,
                 max_obstacles: int | None = None, sim: Any = None):
        """``sim``: another highway-env scene with the same interface as the straight
        network's (reset(seed), road, ego, x0, y_ref, others(), step(dt), close()), e.g.
        :class:`~smpc_gym.obstacles.highway_ramps.RampSim`; ``scene`` then only gives the
        vehicle count and ``sigma_rate``."""
        self.scene = scene
        self.dt = float(dt)
        self.max_obstacles = max(1, scene.vehicles_count if max_obstacles is None
                                 else max_obstacles)
        self._sim = sim if sim is not None else _Scene(scene, ego_lane, reference_lane)
        self._ego_dims = (ego_length, ego_width)
        m = self.max_obstacles
        self._pos, self._vel = np.zeros((m, 2)), np.zeros((m, 2))
        self._half, self._active = np.zeros((m, 2)), np.zeros(m, dtype=bool)
        self._head = np.zeros(m)
        self._rate = np.full(m, scene.sigma_rate)
        self._slots: dict[int, int] = {}
        self._t = 0.0
        self._ego = np.zeros(6)
        self._pairs = np.zeros((4 * m, 2), np.int64)
        self._touching: set[tuple[int, int]] = set()  # pairs that have touched this episode
        self._new_collisions = 0
        self.traffic_collisions_total = 0
        """Collisions among the other vehicles since the reset."""

    @property
    def road(self):
        """highway-env's ``Road`` (for tests and analysis, never for agents)."""
        return self._sim.road

    @property
    def origin(self) -> tuple[float, float]:
        """(x0, y_ref): highway-env's x of our s = 0 and y of our e_y = 0 (m); ``s = x - x0``,
        ``e_y = y_ref - y`` (for tests and analysis)."""
        return float(self._sim.x0), float(self._sim.y_ref)

    @property
    def ego_vehicle(self):
        """highway-env's ego vehicle, driven by our plant."""
        return self._sim.ego

    def reset(self, rng: np.random.Generator) -> None:
        self._sim.reset(int(rng.integers(0, 2**31 - 1)))
        ego = self._sim.ego
        ego.LENGTH, ego.WIDTH = self._ego_dims
        ego.diagonal = float(np.hypot(*self._ego_dims))
        self._slots.clear()
        self._t = 0.0
        self._read()
        self._touching = self._overlaps()
        self._new_collisions = self.traffic_collisions_total = 0

    def advance(self, t: float, ego_state: np.ndarray) -> None:
        self._ego = np.array(ego_state[:6], dtype=float)

    def write_ego(self, ego_state: np.ndarray) -> None:
        """Put our ego's pose and speed into highway-env's ego vehicle."""
        vx, vy, _, e_psi, e_y, s = ego_state[:6]
        x, y, h = to_highway(s, e_y, e_psi, self._sim.x0, self._sim.y_ref)
        ego = self._sim.ego
        ego.position = np.array([float(x), float(y)])
        ego.heading = float(h)
        ego.speed = float(np.hypot(vx, vy))
        ego.action = {"steering": 0.0, "acceleration": 0.0}
        ego.on_state_update()

    def frame(self, t: float) -> ObstacleFrame:
        stepped = False
        while self._t < t - 1e-9:
            self.write_ego(self._ego)
            self._sim.step(self.dt)
            self._t += self.dt
            stepped = True
        self._read()
        if stepped:
            new = self._overlaps() - self._touching
            self._new_collisions = len(new)
            self.traffic_collisions_total += self._new_collisions
            self._touching |= new
        return ObstacleFrame(self._pos, self._vel, self._half, self._active, self._rate,
                             self._head)

    def _overlaps(self) -> set[tuple[int, int]]:
        k = overlapping_pairs(self._pos, self._head, self._half, self._active, self._pairs)
        return {(int(a), int(b)) for a, b in self._pairs[:k]}

    @property
    def traffic_collisions(self) -> int:
        """Collisions that began among highway-env's own vehicles at the last frame."""
        return self._new_collisions

    def _read(self) -> None:
        sim = self._sim
        others = sim.others()
        alive = {id(v) for v in others}
        for k in [k for k in self._slots if k not in alive]:
            del self._slots[k]
        free = sorted(set(range(self.max_obstacles)) - set(self._slots.values()))
        new = [v for v in others if id(v) not in self._slots]
        if len(new) > len(free):  # keep the nearest newcomers
            ex = sim.ego.position[0]
            new.sort(key=lambda v: abs(v.position[0] - ex))
        for v, slot in zip(new, free, strict=False):
            self._slots[id(v)] = slot
        self._active[:] = False
        for v in others:
            slot = self._slots.get(id(v))
            if slot is None:
                continue
            s, e_y, psi = from_highway(v.position[0], v.position[1], v.heading, sim.x0,
                                       sim.y_ref)
            self._pos[slot] = s, e_y
            self._head[slot] = float(psi)
            vel = v.velocity
            self._vel[slot] = vel[0], -vel[1]
            self._half[slot] = 0.5 * v.LENGTH, 0.5 * v.WIDTH
            self._active[slot] = True

    @property
    def ego_crashed(self) -> bool:
        """highway-env's own crash flag of the ego."""
        return bool(self._sim.ego.crashed)

    def close(self) -> None:
        self._sim.close()
