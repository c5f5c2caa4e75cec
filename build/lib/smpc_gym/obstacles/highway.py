"""highway-env traffic as obstacle streams: live co-simulation and recorded replay.

Frames. Ours is road-aligned: ``s`` along the road from the ego's start, ``e_y`` to the LEFT
of the reference lane's centre, ``e_psi`` counter-clockwise, lanes numbered from the right.
highway-env's straight network has lane ``j`` at ``y = j * width`` with ``y`` pointing down
on screen (toward the driver's right), headings counter-clockwise in that mirrored frame and
lanes numbered from the left. So ``x = x0 + s``, ``y = y_ref - e_y``, ``heading = -e_psi``
and our lane ``i`` is highway-env's ``n_lanes - 1 - i`` (:func:`to_highway`,
:func:`from_highway`). The frame is pinned to a FIXED reference lane: the ego's closest-lane
index flips during a lane change and would make every obstacle's ``e_y`` jump.

* :class:`HighwayLiveStream` writes the ego's pose and speed from OUR plant into
  highway-env's ego every control step, advances highway-env's traffic (IDM + MOBIL) by the
  same ``dt``, and reads the other vehicles back: the traffic reacts to the ego.
* :func:`record_traffic` runs seeded scenes with a stand-in ego (an IDM vehicle at the
  scene's ego speed that keeps its lane) and stores the other vehicles' states;
  :class:`ReplayStream` plays them back. Replay is NOT reactive (a log replay): identical for
  every agent, so comparisons use common random numbers, and it needs no highway-env.

No agent reads highway-env's future: the stream only hands the env the current states.
highway_env is imported lazily (the ``highway`` extra).
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..options import refuse_unknown
from .streams import ObstacleFrame, ObstacleStream

RECORDING_FORMAT = 1
"""Version of the recording file layout; files of another version are refused."""

_RECORDING_KEYS = ("format_version", "meta", "seeds", "n_steps", "pos", "vel", "half",
                   "active")


def to_highway(s, e_y, e_psi, x0: float, y_ref: float):
    """Our road-aligned pose -> highway-env's (x, y, heading) (m, m, rad)."""
    return x0 + np.asarray(s), y_ref - np.asarray(e_y), -np.asarray(e_psi)


def from_highway(x, y, heading, x0: float, y_ref: float):
    """highway-env's (x, y, heading) -> our (s, e_y, e_psi) (m, m, rad)."""
    return np.asarray(x) - x0, y_ref - np.asarray(y), -np.asarray(heading)


def _require_highway_env():
    try:
        import highway_env  # noqa: F401
    except ImportError as exc:  # pragma: no cover - exercised without the extra
        raise ImportError("highway-env is not installed: pip install 'smpc-gym[highway]'") \
            from exc


@dataclass(frozen=True)
class HighwayScene:
    """A highway-env scene on its straight multi-lane network (highway-fast-like defaults)."""

    lanes_count: int = 3
    """Number of lanes."""
    vehicles_count: int = 20
    """Other vehicles spawned at reset (all ahead of the ego, as highway-env spawns them)."""
    vehicles_density: float = 1.0
    """highway-env's density factor (spacing = 1 / density)."""
    ego_spacing: float = 1.5
    """highway-env's spacing factor in front of the ego."""
    ego_speed: float = 25.0
    """Speed of the ego at spawn and of the recording's stand-in ego (m/s)."""
    other_vehicles_type: str = "highway_env.vehicle.behavior.IDMVehicle"
    """Class of the other vehicles (IDM longitudinal + MOBIL lane changes)."""
    lane_width: float = 4.0
    """Lane width of highway-env's straight network (m); fixed by highway-env."""
    sigma_rate: float = 0.35
    """Growth of the constant-velocity prediction std per second of lead time (m/s), from
    ``benchmarks/bench_highway.py``'s calibration against what highway-env then did."""

    def __post_init__(self) -> None:
        if int(self.lanes_count) != self.lanes_count or not 1 <= self.lanes_count <= 8:
            raise ValueError(f"traffic.lanes_count must be an integer in [1, 8], got "
                             f"{self.lanes_count!r}")
        if int(self.vehicles_count) != self.vehicles_count or not 0 <= self.vehicles_count <= 200:
            raise ValueError(f"traffic.vehicles_count must be an integer in [0, 200], got "
                             f"{self.vehicles_count!r}")
        for k, lo, hi in (("vehicles_density", 0.05, 5.0), ("ego_spacing", 0.1, 10.0),
                          ("ego_speed", 5.0, 40.0), ("sigma_rate", 0.0, 5.0)):
            v = getattr(self, k)
            if not (np.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"traffic.{k} must be in [{lo}, {hi}], got {v!r}")
        if self.lane_width != 4.0:
            raise ValueError("traffic.lane_width is fixed at 4.0 m by highway-env's network")

    @classmethod
    def from_options(cls, options: dict[str, Any] | HighwayScene | None) -> HighwayScene:
        """Build from a dict, naming any unknown option."""
        if options is None:
            return cls()
        if isinstance(options, HighwayScene):
            return options
        refuse_unknown(cls, options, "traffic option")
        return cls(**options)

    def highway_config(self, ego_lane_hw: int) -> dict[str, Any]:
        """The highway-env config dict of this scene."""
        return {"lanes_count": self.lanes_count, "vehicles_count": self.vehicles_count,
                "vehicles_density": self.vehicles_density, "ego_spacing": self.ego_spacing,
                "other_vehicles_type": self.other_vehicles_type, "initial_lane_id": ego_lane_hw,
                "action": {"type": "ContinuousAction"}, "duration": 1e6}


class _Scene:
    """A reset highway-env scene, stepped directly through its ``Road`` (no highway-env
    observation or reward: the Kinematics observation alone costs milliseconds)."""

    def __init__(self, scene: HighwayScene, ego_lane: int, reference_lane: int):
        _require_highway_env()
        from highway_env.envs.highway_env import HighwayEnvFast

        n = scene.lanes_count
        self.scene = scene
        self.env = HighwayEnvFast(config=scene.highway_config(n - 1 - ego_lane))
        self.y_ref = (n - 1 - reference_lane) * scene.lane_width
        self.x0 = 0.0

    def reset(self, seed: int) -> None:
        self.env.reset(seed=int(seed))
        self.road = self.env.unwrapped.road
        self.ego = self.env.unwrapped.vehicle
        self.x0 = float(self.ego.position[0])

    def others(self) -> list:
        return [v for v in self.road.vehicles if v is not self.ego]

    def step(self, dt: float) -> None:
        self.road.act()
        self.road.step(dt)

    def close(self) -> None:
        self.env.close()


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
                 max_obstacles: int | None = None):
        self.scene = scene
        self.dt = float(dt)
        self.max_obstacles = max(1, scene.vehicles_count if max_obstacles is None
                                 else max_obstacles)
        self._sim = _Scene(scene, ego_lane, reference_lane)
        self._ego_dims = (ego_length, ego_width)
        m = self.max_obstacles
        self._pos, self._vel = np.zeros((m, 2)), np.zeros((m, 2))
        self._half, self._active = np.zeros((m, 2)), np.zeros(m, dtype=bool)
        self._rate = np.full(m, scene.sigma_rate)
        self._slots: dict[int, int] = {}
        self._t = 0.0
        self._ego = np.zeros(6)

    @property
    def road(self):
        """highway-env's ``Road`` (for tests and analysis, never for agents)."""
        return self._sim.road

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
        while self._t < t - 1e-9:
            self.write_ego(self._ego)
            self._sim.step(self.dt)
            self._t += self.dt
        self._read()
        return ObstacleFrame(self._pos, self._vel, self._half, self._active, self._rate)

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
            s, e_y, _ = from_highway(v.position[0], v.position[1], 0.0, sim.x0, sim.y_ref)
            self._pos[slot] = s, e_y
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


# --- recording and replay -------------------------------------------------------------------
@dataclass
class TrafficRecording:
    """Per-step states of the other vehicles of N seeded scenes, in OUR road frame."""

    meta: dict[str, Any]
    """dt (s), n_lanes, lane_width (m), reference_lane, ego_lane, scene options."""
    seeds: np.ndarray
    """(N,) highway-env seeds."""
    n_steps: np.ndarray
    """(N,) recorded steps per episode (states at t = 0, dt, ..., n_steps dt)."""
    pos: np.ndarray
    """(N, T+1, M, 2) float32 (s, e_y) (m)."""
    vel: np.ndarray
    """(N, T+1, M, 2) float32 (v_s, v_ey) (m/s)."""
    half: np.ndarray
    """(N, M, 2) float32 half length and width (m)."""
    active: np.ndarray
    """(N, T+1, M) bool."""

    @property
    def n_episodes(self) -> int:
        return int(self.seeds.size)

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (format :data:`RECORDING_FORMAT`)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, format_version=np.int64(RECORDING_FORMAT),
                            meta=np.array(json.dumps(self.meta)), seeds=self.seeds,
                            n_steps=self.n_steps, pos=self.pos, vel=self.vel, half=self.half,
                            active=self.active)
        return path

    @classmethod
    def load(cls, path: str | Path) -> TrafficRecording:
        """Load and validate; a corrupt, truncated or foreign file raises ``ValueError``."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"traffic recording {path} does not exist")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in _RECORDING_KEYS if k not in z.files]
                if missing:
                    raise ValueError(f"traffic recording {path}: missing arrays {missing}")
                version = int(z["format_version"])
                if version != RECORDING_FORMAT:
                    raise ValueError(f"traffic recording {path} has format version {version}; "
                                     f"this smpc-gym reads version {RECORDING_FORMAT}")
                data = {k: z[k] for k in _RECORDING_KEYS[2:]}
                meta = json.loads(str(z["meta"]))
        except (zipfile.BadZipFile, OSError, EOFError, json.JSONDecodeError) as exc:
            raise ValueError(f"traffic recording {path} is corrupt or truncated: {exc}") from exc
        rec = cls(meta=meta, **data)
        rec.validate(str(path))
        return rec

    def validate(self, name: str = "recording") -> None:
        """Check shapes and values; raise ``ValueError`` naming what is wrong."""
        n = self.seeds.shape[0]
        if n == 0:
            raise ValueError(f"traffic recording {name} holds no episodes")
        t1 = self.pos.shape[1] if self.pos.ndim == 4 else -1
        m = self.pos.shape[2] if self.pos.ndim == 4 else -1
        expect = {"pos": (n, t1, m, 2), "vel": (n, t1, m, 2), "half": (n, m, 2),
                  "active": (n, t1, m), "n_steps": (n,)}
        for k, shape in expect.items():
            if getattr(self, k).shape != shape:
                raise ValueError(f"traffic recording {name}: {k} has shape "
                                 f"{getattr(self, k).shape}, expected {shape}")
        if np.any(self.n_steps < 1) or np.any(self.n_steps > t1 - 1):
            raise ValueError(f"traffic recording {name}: n_steps out of range [1, {t1 - 1}]")
        if not (np.all(np.isfinite(self.pos)) and np.all(np.isfinite(self.vel))):
            raise ValueError(f"traffic recording {name}: non-finite vehicle states")
        for k in ("dt", "n_lanes", "lane_width", "reference_lane"):
            if k not in self.meta:
                raise ValueError(f"traffic recording {name}: meta lacks {k!r}")


def record_traffic(scene: HighwayScene, seeds: list[int] | np.ndarray, duration: float,
                   dt: float = 0.05, ego_lane: int = 1, reference_lane: int = 0,
                   progress: bool = False) -> TrafficRecording:
    """Run seeded highway-env scenes for ``duration`` s and record the other vehicles.

    The ego's spot holds a stand-in: an IDM vehicle at ``scene.ego_speed`` that keeps its lane,
    so the recorded traffic behaves as around a calm driver; it is not recorded.
    """
    _require_highway_env()
    from highway_env.vehicle.behavior import IDMVehicle

    seeds = np.asarray(list(seeds), dtype=np.int64)
    n_steps = int(round(duration / dt))
    sim = _Scene(scene, ego_lane, reference_lane)
    m = max(1, scene.vehicles_count)
    n = seeds.size
    pos = np.zeros((n, n_steps + 1, m, 2), np.float32)
    vel = np.zeros_like(pos)
    half = np.zeros((n, m, 2), np.float32)
    active = np.zeros((n, n_steps + 1, m), bool)
    it = range(n)
    if progress:
        from tqdm import tqdm
        it = tqdm(it, desc="record-traffic", unit="episode")
    for e in it:
        sim.reset(int(seeds[e]))
        ego = sim.ego
        stand_in = IDMVehicle(sim.road, ego.position.copy(), ego.heading, ego.speed,
                              target_speed=scene.ego_speed, enable_lane_change=False)
        sim.road.vehicles[sim.road.vehicles.index(ego)] = stand_in
        sim.ego = stand_in
        others = sim.others()[:m]
        for k in range(n_steps + 1):
            if k:
                sim.step(dt)
            for i, v in enumerate(others):
                s, e_y, _ = from_highway(v.position[0], v.position[1], 0.0, sim.x0, sim.y_ref)
                pos[e, k, i] = s, e_y
                vel[e, k, i] = v.velocity[0], -v.velocity[1]
                active[e, k, i] = v in sim.road.vehicles
        for i, v in enumerate(others):
            half[e, i] = 0.5 * v.LENGTH, 0.5 * v.WIDTH
    sim.close()
    meta = {"dt": dt, "n_lanes": scene.lanes_count, "lane_width": scene.lane_width,
            "reference_lane": reference_lane, "ego_lane": ego_lane,
            "scene": dataclasses.asdict(scene), "duration": duration}
    return TrafficRecording(meta, seeds, np.full(n, n_steps, np.int64), pos, vel, half, active)


class ReplayStream(ObstacleStream):
    """Recorded highway-env traffic, played back (non-reactive).

    ``reset(rng)`` draws the episode from ``rng`` unless :meth:`select` fixed it. Past the
    recorded end the vehicles continue at their last velocity.
    """

    def __init__(self, recording: TrafficRecording, dt: float,
                 sigma_rate: float = HighwayScene.sigma_rate):
        if abs(float(recording.meta["dt"]) - dt) > 1e-12:
            raise ValueError(f"recording was made at dt = {recording.meta['dt']} s; the env "
                             f"steps at dt = {dt} s")
        self.rec = recording
        self.dt = dt
        self.max_obstacles = recording.pos.shape[2]
        self._rate = np.full(self.max_obstacles, float(sigma_rate))
        self._pos = np.zeros((self.max_obstacles, 2))
        self._vel = np.zeros((self.max_obstacles, 2))
        self.episode = 0
        self._fixed: int | None = None
        self._half = self.rec.half[0].astype(float)

    def select(self, episode: int | None) -> None:
        """Fix the episode index used by the next reset (None: draw it from the rng)."""
        if episode is not None and not 0 <= episode < self.rec.n_episodes:
            raise ValueError(f"recording episode must be in [0, {self.rec.n_episodes - 1}], "
                             f"got {episode}")
        self._fixed = episode

    def reset(self, rng: np.random.Generator) -> None:
        draw = int(rng.integers(0, self.rec.n_episodes))
        self.episode = draw if self._fixed is None else self._fixed
        self._fixed = None
        self._half = self.rec.half[self.episode].astype(float)

    def frame(self, t: float) -> ObstacleFrame:
        e = self.episode
        k = int(round(t / self.dt))
        last = int(self.rec.n_steps[e])
        if k <= last:
            self._pos[:] = self.rec.pos[e, k]
            self._vel[:] = self.rec.vel[e, k]
            active = self.rec.active[e, k]
        else:
            self._vel[:] = self.rec.vel[e, last]
            self._pos[:] = self.rec.pos[e, last] + (k - last) * self.dt * self._vel
            active = self.rec.active[e, last]
        return ObstacleFrame(self._pos, self._vel, self._half, active, self._rate)
