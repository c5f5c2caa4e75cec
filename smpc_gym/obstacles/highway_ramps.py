"""highway-env scenes with lanes that start or end: an on-ramp merge and a lane drop.

* ``merge``: highway-env's ``merge-v0`` network (a two-lane highway; an on-ramp that runs
  beside it from x = 0, converges over x = 150..230 m and becomes a merge lane on the right
  of the highway for x = 230..310 m, which ends at a barrier), extended straight to x = 2 km.
  Vehicles on the ramp must merge into the ego's lane (the highway's right lane).
* ``lane_drop``: a three-lane highway whose right lane ends at ``drop_x`` (a barrier there,
  as at the end of highway-env's merge lane); its vehicles merge into the ego's (middle) lane.

The frame is HighwayTraffic-v0's: our lane 0 is the rightmost lane that exists anywhere
(the merge lane, the dropped lane), ``e_y = y_ref - y`` with ``y_ref`` its centre, the ego in
our lane 1. The road edges vary along ``s`` (:meth:`RampScene.edges`), so the observation's
e_y bounds show the merge lane opening and closing and the dropped lane ending. Spawn draws
come from highway-env's seeded ``road.np_random``: a scene is fixed by its seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..options import refuse_unknown
from .highway_scene import RoadSim, _require_highway_env

KINDS = ("merge", "lane_drop")
MERGE_START, MERGE_END = 230.0, 310.0
"""Extent of highway-env merge-v0's merge lane (x, m)."""
ROAD_END = 2000.0
"""Length of the networks (m): 40 s at 30 m/s from the ego's start fit."""
LANE_W = 4.0


@dataclass(frozen=True)
class RampScene:
    """A merge or lane-drop scene on highway-env's network (see the module docstring)."""

    kind: str = "merge"
    """``"merge"`` (on-ramp) or ``"lane_drop"`` (3 -> 2 lanes)."""
    vehicles_count: int = 10
    """Vehicles on the highway lanes (spread over them, ahead of and behind the ego)."""
    ramp_vehicles: int = 3
    """merge: vehicles on the on-ramp (arriving at the merge lane with the ego); lane_drop:
    extra vehicles placed in the dropped lane shortly ahead of the ego."""
    ego_x: float = 80.0
    """Ego's start along the network (m)."""
    drop_x: float = 330.0
    """lane_drop: where the right lane ends (m along the network)."""
    ego_speed: float = 25.0
    """Speed of the ego at spawn (m/s); centre of the other vehicles' desired speeds."""
    speed_spread: float = 4.0
    """Desired speeds uniform in ``ego_speed +- speed_spread`` (m/s)."""
    gap: float = 45.0
    """Mean gap between consecutive vehicles in a highway lane (m, centre to centre)."""
    taper: float = 60.0
    """Length over which the road's right edge closes in on the ending lane (merge lane,
    dropped lane) before its barrier (m): the observation's bound rises with it, as a lane
    drop's taper marking does, so a planner that reads only the bound at its own s is moved
    out of the lane in time (highway-env's vehicles may still use the lane to its end)."""
    sigma_rate: float = 0.35
    """Growth of the constant-velocity prediction std per second of lead time (m/s)."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"traffic.kind must be one of {KINDS}, got {self.kind!r}")
        for k, lo, hi in (("vehicles_count", 0, 60), ("ramp_vehicles", 0, 10)):
            v = getattr(self, k)
            if isinstance(v, bool) or int(v) != v or not lo <= v <= hi:
                raise ValueError(f"traffic.{k} must be an integer in [{lo}, {hi}], got {v!r}")
        for k, lo, hi in (("ego_x", 20.0, 200.0), ("drop_x", 150.0, 1500.0),
                          ("taper", 0.5, 75.0),
                          ("ego_speed", 5.0, 40.0), ("speed_spread", 0.0, 10.0),
                          ("gap", 15.0, 200.0), ("sigma_rate", 0.0, 5.0)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    np.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"traffic.{k} must be a number in [{lo}, {hi}], got {v!r}")
        if self.kind == "lane_drop" and self.drop_x < self.ego_x + 100.0:
            raise ValueError(f"traffic.drop_x ({self.drop_x} m) must be >= ego_x + 100 m")

    @classmethod
    def from_options(cls, options: dict[str, Any] | RampScene | None,
                     kind: str | None = None) -> RampScene:
        """Build from a dict (naming any unknown option); ``kind`` fills a missing kind."""
        if isinstance(options, RampScene):
            return options
        options = dict(options or {})
        refuse_unknown(cls, options, "traffic option")
        if kind is not None:
            options.setdefault("kind", kind)
        return cls(**options)

    lanes_count = 3
    """Lanes of our frame (the merge / dropped lane and the two through lanes)."""
    lane_width = LANE_W

    @property
    def y_ref(self) -> float:
        """highway-env y of our lane 0's centre (m)."""
        return 2 * LANE_W

    def edges(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """Road-edge profile in our frame: knots s (m, from the ego's start), right and left
        edges (e_y, m). Merge: the right edge steps out by a lane where the merge lane begins
        and closes in over ``taper`` m to its barrier; lane drop: it closes in by a lane over
        the ``taper`` m before ``drop_x``."""
        x0, out, through, left = self.ego_x, -0.5 * LANE_W, 0.5 * LANE_W, 2.5 * LANE_W
        if self.kind == "merge":
            xs = (MERGE_START - 0.5, MERGE_START, MERGE_END - self.taper, MERGE_END)
            right = (through, out, out, through)
        else:
            xs = (self.drop_x - self.taper, self.drop_x)
            right = (out, through)
        return tuple(x - x0 for x in xs), right, (left,) * len(xs)

    def lane_end(self) -> float:
        """s (m, our frame) of the ending lane's barrier."""
        return (MERGE_END if self.kind == "merge" else self.drop_x) - self.ego_x


def _network(scene: RampScene, np_random):
    from highway_env.road.lane import LineType, StraightLane
    from highway_env.road.road import Road, RoadNetwork
    from highway_env.vehicle.objects import Obstacle

    c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
    net = RoadNetwork()
    drop = scene.drop_x
    for j in range(3):
        net.add_lane("a", "b", StraightLane([0.0, j * LANE_W], [drop, j * LANE_W],
                                            line_types=[c if j == 0 else s,
                                                        c if j == 2 else n],
                                            forbidden=j == 2))
    for j in range(2):
        net.add_lane("b", "c", StraightLane([drop, j * LANE_W], [ROAD_END, j * LANE_W],
                                            line_types=[c if j == 0 else s, c if j else n]))
    road = Road(network=net, np_random=np_random, record_history=False)
    road.objects.append(Obstacle(road, [drop, 2 * LANE_W]))
    return road


def make_ramp_env(scene: RampScene, **config: Any):
    """highway-env's env of ``scene`` (merge: its ``MergeEnv`` network extended to
    :data:`ROAD_END`; lane drop: a three-to-two-lane network on its ``HighwayEnvFast``),
    whose reset lays the vehicles out around the ego (``config`` updates its config)."""
    _require_highway_env()
    from highway_env.envs.highway_env import HighwayEnvFast
    from highway_env.envs.merge_env import MergeEnv
    from highway_env.road.lane import LineType, StraightLane

    base = {"action": {"type": "ContinuousAction"}, "duration": 1e6,
            "other_vehicles_type": "highway_env.vehicle.behavior.IDMVehicle"}
    if scene.kind == "merge":
        class _Merge(MergeEnv):
            def _make_road(self) -> None:
                super()._make_road()
                c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
                for j, lt in ((0, [c, s]), (1, [n, c])):
                    self.road.network.add_lane("d", "e", StraightLane(
                        [460.0, j * LANE_W], [ROAD_END, j * LANE_W], line_types=lt))

            def _make_vehicles(self) -> None:
                _populate(self, scene)

            def _rewards(self, action) -> dict[str, float]:
                # merge-v0's rewards assume discrete actions; ours are continuous and its
                # reward is never used here (only for highway-env's own step in the bench)
                return {"collision_reward": float(self.vehicle.crashed)}

            def _is_terminated(self) -> bool:
                return bool(self.vehicle.crashed)

        return _Merge(config=base | config)

    class _LaneDrop(HighwayEnvFast):
        def _create_road(self) -> None:
            self.road = _network(scene, self.np_random)

        def _create_vehicles(self) -> None:
            _populate(self, scene)

    return _LaneDrop(config=base | config)


def _populate(env, scene: RampScene) -> None:
    """Ego on highway-env lane 1 at ``ego_x``; ``vehicles_count`` IDM/MOBIL vehicles on the
    through lanes (0, 1; lane drop: also 2 before the drop), every ``gap`` m (+-30 %) ahead
    and behind; ``ramp_vehicles`` on the ramp (merge) or in the dropped lane (lane drop)."""
    from highway_env import utils

    road, rng = env.road, env.road.np_random
    net = road.network
    first = ("a", "b")
    ego_lane = net.get_lane((*first, 1))
    ego = env.action_type.vehicle_class(road, ego_lane.position(scene.ego_x, 0.0),
                                        ego_lane.heading_at(scene.ego_x), scene.ego_speed)
    env.controlled_vehicles = [ego]
    env.vehicle = ego
    road.vehicles = [ego]
    cls = utils.class_from_path(env.config["other_vehicles_type"])

    def add(lane_index, x, speed_offset=0.0):
        lane = net.get_lane(lane_index)
        v_des = scene.ego_speed + scene.speed_spread * rng.uniform(-1.0, 1.0)
        v = cls(road, lane.position(x, 0.0), lane.heading_at(x), v_des + speed_offset,
                target_speed=v_des)
        v.randomize_behavior()
        v.check_collisions = False
        road.vehicles.append(v)

    lanes = (0, 1) if scene.kind == "merge" else (0, 1, 2)
    behind = int(round(0.4 * scene.vehicles_count))
    for i in range(scene.vehicles_count):
        j = lanes[i % len(lanes)]
        k = i // len(lanes)
        ahead = i >= behind
        base = scene.ego_x + (1 if ahead else -1) * scene.gap * (0.6 + k)
        x = base + scene.gap * rng.uniform(-0.3, 0.3)
        if j == 1 and abs(x - scene.ego_x) < 20.0:  # keep the ego's lane clear at spawn
            x = scene.ego_x + np.copysign(20.0 + scene.gap * 0.3, x - scene.ego_x)
        if x < 5.0 or (j == 2 and x > scene.drop_x - 40.0):
            continue
        add((*first, j), x)
    for i in range(scene.ramp_vehicles):
        if scene.kind == "merge":  # ramp starts at x = 0: reach the merge lane with the ego
            add(("j", "k", 0), 115.0 - 35.0 * i + rng.uniform(-10.0, 10.0), -5.0)
        else:
            x = scene.ego_x + 30.0 + 40.0 * i + rng.uniform(-10.0, 10.0)
            if x < scene.drop_x - 40.0:
                add((*first, 2), x, -3.0)


class RampSim(RoadSim):
    """A reset ramp scene stepped through its ``Road`` (:class:`RoadSim`)."""

    def __init__(self, scene: RampScene):
        self.scene = scene
        self.env = make_ramp_env(scene)
        self.y_ref = scene.y_ref
        self.x0 = scene.ego_x
