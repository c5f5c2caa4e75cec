"""highway-env scenes: frames, the scene options and the spawn layout around the ego.

Frames. Ours is road-aligned: ``s`` along the road from the ego's start, ``e_y`` to the LEFT
of the reference lane's centre, ``e_psi`` counter-clockwise, lanes numbered from the right.
highway-env's straight network has lane ``j`` at ``y = j * width`` with ``y`` pointing down
on screen (toward the driver's right), headings counter-clockwise in that mirrored frame and
lanes numbered from the left. So ``x = x0 + s``, ``y = y_ref - e_y``, ``heading = -e_psi``
and our lane ``i`` is highway-env's ``n_lanes - 1 - i`` (:func:`to_highway`,
:func:`from_highway`). The frame is pinned to a FIXED reference lane: the ego's closest-lane
index flips during a lane change and would make every obstacle's ``e_y`` jump.

Spawn layout (:func:`populate`). highway-env's own ``create_random`` places every new vehicle
ahead of the last one, so its ego starts behind all the traffic. Here the ego is placed first
and the other vehicles are laid out lane by lane, ``behind_share`` of them behind the ego and
the rest ahead, at highway-env's density (the same vehicles per metre of road as highway-fast
at ``vehicles_density`` = 1), each with a desired speed drawn around the ego's speed so that
the ego overtakes some and is overtaken by others. All draws come from highway-env's seeded
``road.np_random``: a scene is fixed by its seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import exp
from typing import Any

import numpy as np

from ..options import refuse_unknown

HIGHWAY_SPAWN_SPEED = 22.5
"""Mean spawn speed of highway-env's ``create_random`` on its 30 m/s network (m/s); sets the
density unit: its spawn offset is ``(12 + speed) exp(-5 lanes / 40) / density`` m."""
AGGRESSIVE = "highway_env.vehicle.behavior.AggressiveVehicle"
DEFENSIVE = "highway_env.vehicle.behavior.DefensiveVehicle"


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
    """A highway-env scene on its straight multi-lane network, the ego inside the traffic
    (highway-fast's density by default)."""

    lanes_count: int = 3
    """Number of lanes."""
    vehicles_count: int = 20
    """Other vehicles spawned at reset."""
    vehicles_density: float = 1.0
    """highway-env's density factor: the mean gap between consecutive vehicles in a lane is
    ``lanes (12 + 22.5) exp(-5 lanes / 40) / density`` m (71 m for 3 lanes at 1.0)."""
    behind_share: float = 0.4
    """Share of the other vehicles spawned behind the ego (spread over the lanes; the rest
    ahead). 0 puts them all ahead, as highway-env does."""
    ego_spacing: float = 1.5
    """Free spacing around the ego at spawn, in highway-env's spawn offsets: the nearest
    vehicles ahead and behind in the ego's lane start ``ego_spacing`` offsets away (36 m for
    3 lanes at 1.5), in other lanes at least a quarter of a lane gap."""
    ego_speed: float = 25.0
    """Speed of the ego at spawn and of the recording's stand-in ego (m/s); the centre of the
    other vehicles' desired speeds."""
    speed_spread: float = 5.0
    """Desired (and initial) speeds of the other vehicles are uniform in ``ego_speed +-
    speed_spread`` (m/s); IDM vehicles cap them at the lane's 30 m/s limit."""
    aggressive_share: float = 0.0
    """Share of other vehicles of highway-env's ``AggressiveVehicle`` (linear IDM variant)."""
    defensive_share: float = 0.0
    """Share of other vehicles of highway-env's ``DefensiveVehicle``."""
    other_vehicles_type: str = "highway_env.vehicle.behavior.IDMVehicle"
    """Class of the remaining other vehicles (IDM longitudinal + MOBIL lane changes)."""
    traffic_crashes: bool = False
    """highway-env's collision physics among the other vehicles (crashed vehicles stop, as in
    highway-v0). False, as in highway-fast: they pass through each other. Either way their
    overlaps are counted (``info["traffic_collisions"]``) and never charged to the ego."""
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
                          ("ego_speed", 5.0, 40.0), ("sigma_rate", 0.0, 5.0),
                          ("behind_share", 0.0, 1.0), ("speed_spread", 0.0, 15.0),
                          ("aggressive_share", 0.0, 1.0), ("defensive_share", 0.0, 1.0)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    np.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"traffic.{k} must be a number in [{lo}, {hi}], got {v!r}")
        if self.aggressive_share + self.defensive_share > 1.0:
            raise ValueError(f"traffic.aggressive_share + traffic.defensive_share must be <= 1, "
                             f"got {self.aggressive_share} + {self.defensive_share}")
        if not self.ego_speed - self.speed_spread >= 1.0:
            raise ValueError(f"traffic.speed_spread ({self.speed_spread} m/s) must leave the "
                             f"slowest desired speed >= 1 m/s (ego_speed {self.ego_speed})")
        if not isinstance(self.traffic_crashes, bool):
            raise ValueError(f"traffic.traffic_crashes must be true or false, got "
                             f"{self.traffic_crashes!r}")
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

    @property
    def spawn_offset(self) -> float:
        """highway-env's spawn offset at this density (m): the mean gap between consecutive
        spawns over all lanes."""
        return (12.0 + HIGHWAY_SPAWN_SPEED) * exp(-5.0 / 40.0 * self.lanes_count) \
            / self.vehicles_density

    @property
    def lane_gap(self) -> float:
        """Mean gap between consecutive vehicles in one lane at spawn (m, centre to centre)."""
        return self.lanes_count * self.spawn_offset

    def highway_config(self, ego_lane_hw: int) -> dict[str, Any]:
        """The highway-env config dict of this scene (``populate`` places the vehicles)."""
        return {"lanes_count": self.lanes_count, "vehicles_count": self.vehicles_count,
                "vehicles_density": self.vehicles_density, "ego_spacing": self.ego_spacing,
                "other_vehicles_type": self.other_vehicles_type, "initial_lane_id": ego_lane_hw,
                "action": {"type": "ContinuousAction"}, "duration": 1e6}


def spawn_counts(scene: HighwayScene, ego_lane_hw: int) -> np.ndarray:
    """(lanes, 2) vehicles behind / ahead of the ego per highway-env lane: ``behind_share`` of
    ``vehicles_count`` behind, dealt round-robin from the ego's lane outward, the rest ahead
    likewise (so with >= 2 vehicles per lane, every lane has one behind and one ahead)."""
    n, total = scene.lanes_count, scene.vehicles_count
    behind = int(round(scene.behind_share * total))
    order = sorted(range(n), key=lambda j: (abs(j - ego_lane_hw), j))
    counts = np.zeros((n, 2), int)
    for col, m in ((0, behind), (1, total - behind)):
        for i in range(m):
            counts[order[i % n], col] += 1
    return counts


def populate(env, scene: HighwayScene) -> None:
    """Place the ego and the other vehicles of ``scene`` on ``env.road`` (a reset highway-env
    env of the straight network; replaces its ``_create_vehicles``)."""
    from highway_env import utils

    road = env.road
    rng = road.np_random
    n = scene.lanes_count
    ego_lane = int(env.config["initial_lane_id"])
    counts = spawn_counts(scene, ego_lane)
    gap, near = scene.lane_gap, scene.ego_spacing * scene.spawn_offset
    x_ego = 50.0 + max(near, gap) + 1.3 * gap * counts[:, 0].max()  # all behind at x > 0
    lanes = [road.network.get_lane(("0", "1", j)) for j in range(n)]
    ego = env.action_type.vehicle_class(road, lanes[ego_lane].position(x_ego, 0.0),
                                        lanes[ego_lane].heading_at(x_ego), scene.ego_speed)
    env.controlled_vehicles = [ego]
    road.vehicles = [ego]
    default_cls = utils.class_from_path(scene.other_vehicles_type)
    agg, dfn = utils.class_from_path(AGGRESSIVE), utils.class_from_path(DEFENSIVE)
    for j in range(n):
        for direction, m in ((-1.0, counts[j, 0]), (1.0, counts[j, 1])):
            first = near if j == ego_lane else gap * rng.uniform(0.25, 1.0)
            x = x_ego + direction * first
            for _ in range(m):
                u = rng.uniform()
                cls = agg if u < scene.aggressive_share else dfn if u < (
                    scene.aggressive_share + scene.defensive_share) else default_cls
                v_des = scene.ego_speed + scene.speed_spread * rng.uniform(-1.0, 1.0)
                v = cls(road, lanes[j].position(x, 0.0), lanes[j].heading_at(x), v_des,
                        target_speed=v_des)
                if cls in (agg, dfn):
                    v.collecting_data = False  # its regression log grows every step
                else:
                    v.randomize_behavior()
                v.check_collisions = scene.traffic_crashes
                road.vehicles.append(v)
                x += direction * gap * rng.uniform(0.7, 1.3)


class RoadSim:
    """A highway-env env stepped directly through its ``Road`` (no highway-env observation or
    reward: the Kinematics observation alone costs milliseconds). The co-simulation's
    interface: reset, road, ego, x0, y_ref, others, step, close; subclasses build ``env``."""

    env: Any
    y_ref: float
    x0: float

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


class _Scene(RoadSim):
    """A reset straight highway scene (:class:`HighwayScene`)."""

    def __init__(self, scene: HighwayScene, ego_lane: int, reference_lane: int):
        self.scene = scene
        self.env = make_highway_env(scene, scene.lanes_count - 1 - ego_lane)
        self.y_ref = (scene.lanes_count - 1 - reference_lane) * scene.lane_width
        self.x0 = 0.0


def make_highway_env(scene: HighwayScene, ego_lane_hw: int, **config: Any):
    """highway-env's ``HighwayEnvFast`` whose reset lays the vehicles out by :func:`populate`
    (``config`` updates its config, e.g. ``simulation_frequency``)."""
    _require_highway_env()
    from highway_env.envs.highway_env import HighwayEnvFast

    class _SurroundedHighway(HighwayEnvFast):
        def _create_vehicles(self) -> None:
            populate(self, scene)

    return _SurroundedHighway(config=scene.highway_config(ego_lane_hw) | config)
