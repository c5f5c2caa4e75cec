"""Recorded highway-env traffic: seeded scenes with a stand-in ego, stored per step.

:func:`record_traffic` runs seeded scenes (the same spawn layout as the live scene,
:func:`~smpc_gym.obstacles.highway_scene.populate`) with a stand-in ego (an IDM vehicle at the
scene's ego speed that keeps its lane) and stores the other vehicles' states in our road
frame; :class:`~smpc_gym.obstacles.replay.ReplayStream` plays them back.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .highway_scene import HighwayScene, _require_highway_env, _Scene, from_highway

RECORDING_FORMAT = 2
"""Version of the recording file layout written. Version 2 stores the per-step arrays
quantised (:data:`QUANTUM`) as integer second differences along the steps (smooth motion
gives small integers that compress ~4x better than float32), and adds the optional per-step
body ``heading`` and the per-episode ``ego_start`` (recorded traffic whose ego replaces a
recorded vehicle). Version 1 files (float32 arrays) are still read; others are refused."""
READABLE_FORMATS = (1, 2)
QUANTUM = {"pos": 1e-3, "vel": 1e-3, "heading": 1e-4}
"""Resolution of the stored per-step arrays in format 2: 1 mm, 1 mm/s, 0.1 mrad."""


def _pack(a: np.ndarray, q: float) -> np.ndarray:
    """Quantise by ``q`` and take second differences along the step axis (axis 1)."""
    ints = np.round(np.asarray(a, float) / q).astype(np.int64)
    d = np.diff(np.diff(ints, axis=1, prepend=0), axis=1, prepend=0)
    if np.abs(d).max(initial=0) >= 2**31:
        raise ValueError("recording values too large to store")
    return d.astype(np.int32)


def _unpack(d: np.ndarray, q: float) -> np.ndarray:
    """Inverse of :func:`_pack` (exact on the quantised values)."""
    return (np.cumsum(np.cumsum(d.astype(np.int64), axis=1), axis=1) * q).astype(np.float32)

RANGES = {"dt": (0.001, 1.0), "lane_width": (2.0, 6.0), "n_lanes": (1, 12),
          "half_length": (0.25, 15.0), "half_width": (0.15, 2.5), "speed": (0.0, 70.0)}
"""What a recording's values may be (s, m, m/s): checked on save and on load."""


def check_out_path(path: str | Path) -> Path:
    """``path`` if a recording can be written there under exactly that name: a file name
    ending in ``.npz`` (numpy would append it otherwise) that is not a folder, in a folder
    that is not a file; else a ``ValueError`` naming the path and what is allowed."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder; name the recording file inside it, e.g. "
                         f"{path / 'traffic.npz'}")
    if path.suffix != ".npz":
        raise ValueError(f"{path}: a recording file name must end in .npz (got "
                         f"{path.suffix or 'no suffix'!r}), e.g. {path.with_suffix('.npz')}")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{path}: {parent} is a file, not a folder")
            break
    return path


_RECORDING_KEYS = ("format_version", "meta", "seeds", "n_steps", "pos", "vel", "half",
                   "active")
_OPTIONAL = ("heading", "ego_start")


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
    heading: np.ndarray | None = field(default=None)
    """Optional (N, T+1, M) float32 body heading relative to the road (rad, CCW); None: the
    direction of the velocity."""
    ego_start: np.ndarray | None = field(default=None)
    """Optional (N, 4) per-episode ego start: s (m), e_y (m), speed (m/s) and reference
    speed (m/s); None: the scenario's start (s = 0 in the ego lane, its v0 and v_ref)."""

    @property
    def n_episodes(self) -> int:
        return int(self.seeds.size)

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (format :data:`RECORDING_FORMAT`) to exactly ``path``
        (:func:`check_out_path`), through a temporary file and a rename."""
        from ..benchmark.store import save_npz_atomic

        path = check_out_path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.validate(str(path))
        extra = {} if self.ego_start is None else {"ego_start": self.ego_start}
        if self.heading is not None:
            extra["heading"] = _pack(self.heading, QUANTUM["heading"])
        save_npz_atomic(path, format_version=np.int64(RECORDING_FORMAT),
                        meta=np.array(json.dumps(self.meta)), seeds=self.seeds,
                        n_steps=self.n_steps, pos=_pack(self.pos, QUANTUM["pos"]),
                        vel=_pack(self.vel, QUANTUM["vel"]), half=self.half,
                        active=self.active, **extra)
        return path

    @classmethod
    def load(cls, path: str | Path) -> TrafficRecording:
        """Load and validate; a corrupt, truncated or foreign file raises ``ValueError``."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"traffic recording {path} does not exist")
        with path.open("rb") as f:
            magic = f.read(4)
        if magic != b"PK\x03\x04":  # an .npz is a zip archive
            raise ValueError(f"traffic recording {path} is not an .npz archive (it starts with "
                             f"{magic!r}); record one with `smpc-gym record-traffic`")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in _RECORDING_KEYS if k not in z.files]
                if missing:
                    raise ValueError(f"traffic recording {path}: missing arrays {missing}")
                version = int(z["format_version"])
                if version not in READABLE_FORMATS:
                    raise ValueError(f"traffic recording {path} has format version {version}; "
                                     f"this smpc-gym reads versions {READABLE_FORMATS}")
                data = {k: z[k] for k in _RECORDING_KEYS[2:]}
                if version >= 2:
                    data.update({k: z[k] for k in _OPTIONAL if k in z.files})
                    for k, q in QUANTUM.items():
                        if k in data:
                            if data[k].dtype != np.int32:
                                raise ValueError(f"traffic recording {path}: {k} must be "
                                                 f"int32 differences in format 2")
                            data[k] = _unpack(data[k], q)
                meta = json.loads(str(z["meta"]))
                if not isinstance(meta, dict):
                    raise ValueError(f"traffic recording {path}: meta must be a JSON object, "
                                     f"got a {type(meta).__name__}")
        except (zipfile.BadZipFile, OSError, EOFError, json.JSONDecodeError) as exc:
            raise ValueError(f"traffic recording {path} is corrupt or truncated: {exc}") from exc
        except ValueError as exc:  # numpy's: an object array, a bad header
            if str(exc).startswith("traffic recording"):
                raise
            raise ValueError(f"traffic recording {path}: {exc}") from None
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
        if self.heading is not None and self.heading.shape != (n, t1, m):
            raise ValueError(f"traffic recording {name}: heading has shape "
                             f"{self.heading.shape}, expected {(n, t1, m)}")
        if self.ego_start is not None and (self.ego_start.shape != (n, 4) or not np.all(
                np.isfinite(self.ego_start)) or np.any(self.ego_start[:, 2:] < 1.0)):
            raise ValueError(f"traffic recording {name}: ego_start must be finite (N, 4) rows "
                             f"(s, e_y, speed >= 1, reference speed >= 1), got shape "
                             f"{self.ego_start.shape}")
        if np.any(self.n_steps < 1) or np.any(self.n_steps > t1 - 1):
            raise ValueError(f"traffic recording {name}: n_steps out of range [1, {t1 - 1}]")
        if not (np.all(np.isfinite(self.pos)) and np.all(np.isfinite(self.vel))):
            raise ValueError(f"traffic recording {name}: non-finite vehicle states")
        for k in ("dt", "n_lanes", "lane_width", "reference_lane"):
            if k not in self.meta:
                raise ValueError(f"traffic recording {name}: meta lacks {k!r}")
        self._validate_physics(name)

    def _validate_physics(self, name: str) -> None:
        """Units and physics, as the env's config checks its own: the time step, the lanes,
        vehicle sizes (of every vehicle that is ever active) and speeds (while active)."""
        meta = self.meta

        def number(k: str, lo: float, hi: float, unit: str, integer: bool = False) -> None:
            v = meta[k]
            ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
                v, bool) and np.isfinite(v) and lo <= v <= hi and (not integer or v == int(v))
            if not ok:
                raise ValueError(f"traffic recording {name}: meta {k} is {v!r}; allowed "
                                 f"{'integers ' if integer else ''}[{lo:g}, {hi:g}]"
                                 f"{' ' + unit if unit else ''}")

        number("dt", *RANGES["dt"], "s")
        number("lane_width", *RANGES["lane_width"], "m")
        number("n_lanes", *RANGES["n_lanes"], "", integer=True)
        number("reference_lane", 0, meta["n_lanes"] - 1, "", integer=True)
        if not np.all(np.isfinite(self.half)) or np.any(self.half < 0):
            raise ValueError(f"traffic recording {name}: half sizes must be finite and >= 0 "
                             "(m)")
        ever = self.active.any(axis=1)  # (N, M): vehicles that appear in an episode
        for j, (what, (lo, hi)) in enumerate((("half length", RANGES["half_length"]),
                                              ("half width", RANGES["half_width"]))):
            h = self.half[..., j][ever]
            bad = (h < lo) | (h > hi)
            if np.any(bad):
                raise ValueError(f"traffic recording {name}: a vehicle's {what} is "
                                 f"{h[bad][0]:g} m; allowed [{lo:g}, {hi:g}] m")
        speed = np.hypot(self.vel[..., 0], self.vel[..., 1])[self.active]
        if speed.size and speed.max() > RANGES["speed"][1]:
            raise ValueError(f"traffic recording {name}: a vehicle's speed is "
                             f"{speed.max():g} m/s; allowed [0, {RANGES['speed'][1]:g}] m/s")
        if self.heading is not None and not np.all(np.isfinite(self.heading)):
            raise ValueError(f"traffic recording {name}: non-finite headings")


def record_traffic(scene: HighwayScene, seeds: list[int] | np.ndarray, duration: float,
                   dt: float = 0.05, ego_lane: int = 1, reference_lane: int = 0,
                   progress: bool = False) -> TrafficRecording:
    """Run seeded highway-env scenes for ``duration`` s and record the other vehicles.

    The ego's spot holds a stand-in: an IDM vehicle at ``scene.ego_speed`` that keeps its lane,
    so the recorded traffic behaves as around a calm driver; it is not recorded.
    """
    _require_highway_env()
    rec = record_scenes(_Scene(scene, ego_lane, reference_lane), scene.vehicles_count,
                        scene.ego_speed, seeds, duration, dt, progress)
    rec.meta.update({"n_lanes": scene.lanes_count, "lane_width": scene.lane_width,
                     "reference_lane": reference_lane, "ego_lane": ego_lane,
                     "scene": dataclasses.asdict(scene)})
    return rec


def record_scenes(sim: Any, max_vehicles: int, ego_speed: float,
                  seeds: list[int] | np.ndarray, duration: float, dt: float,
                  progress: bool = False) -> TrafficRecording:
    """Record the other vehicles of a highway-env scene ``sim`` (the co-simulation's
    interface) for each seed, its ego replaced by a lane-keeping IDM stand-in at
    ``ego_speed``; ``meta`` holds dt and duration (the caller adds the road)."""
    from highway_env.vehicle.behavior import IDMVehicle

    seeds = np.asarray(list(seeds), dtype=np.int64)
    n_steps = int(round(duration / dt))
    m = max(1, max_vehicles)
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
                              target_speed=ego_speed, enable_lane_change=False)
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
    meta = {"dt": dt, "duration": duration}
    return TrafficRecording(meta, seeds, np.full(n, n_steps, np.int64), pos, vel, half, active)


