"""Scenario settings (one frozen dataclass per concern) and the three built-in scenarios.

Keyword arguments to ``gymnasium.make`` override fields: ``vehicle="bus"``,
``wind={"mean": 8.0}``, ``road={"n_lanes": 3}``, ``obstacles=[{"s0": 80.0}]``, ``v_ref=25``.
Unknown names and invalid values fail at construction with the field and the allowed values.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..obstacles.streams import DetectionNoise, ObstacleSpec
from ..options import refuse_unknown
from ..road import RoadSpec
from ..vehicle.params import VehicleParams, vehicle_preset
from ..wind import WindComponent, WindSpec


@dataclass(frozen=True)
class RewardWeights:
    """Per-step reward = min(progress, 1) - w_ey (e_y - e_ref)^2/lane^2 - w_lat (a_y/3)^2
    - w_jerk (jerk/10)^2 - w_steer (delta_rate/0.5)^2, and - crash_penalty on a terminal event.
    Progress is the distance covered along s over v_ref dt."""

    w_ey: float = 0.5
    """Weight of the normalised lateral deviation from the reference lane centre."""
    w_lat: float = 0.1
    """Weight of the lateral acceleration (per 3 m/s^2)."""
    w_jerk: float = 0.02
    """Weight of the lateral jerk (per 10 m/s^3)."""
    w_steer: float = 0.1
    """Weight of the steering rate (per 0.5 rad/s)."""
    crash_penalty: float = 100.0
    """Subtracted on collision, leaving the road, spinning out or stalling."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"reward.{f.name} must be finite and >= 0, got {v!r}")


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines a scenario (seed-independent)."""

    name: str = "custom"
    """Scenario name (for reports)."""
    vehicle: str | VehicleParams = "car"
    """Vehicle preset name (see ``smpc_gym.vehicle.VEHICLE_PRESETS``) or parameters."""
    road: RoadSpec = field(default_factory=RoadSpec)
    """Road geometry."""
    wind: WindSpec = field(default_factory=WindSpec)
    """Crosswind field and forecast quality."""
    obstacles: tuple[ObstacleSpec, ...] = ()
    """Scripted obstacles."""
    detection: DetectionNoise = field(default_factory=DetectionNoise)
    """Obstacle detection error."""
    dt: float = 0.05
    """Control step (s)."""
    n_substeps: int = 5
    """RK4 sub-steps of the plant per control step (0.01 s at dt = 0.05)."""
    v_ref: float = 20.0
    """Reference speed (m/s)."""
    v0: float = 20.0
    """Initial speed (m/s)."""
    v0_jitter: float = 1.0
    """Half range of the uniform initial-speed perturbation (m/s)."""
    e_y0_jitter: float = 0.2
    """Half range of the uniform initial lateral offset (m)."""
    target_lane: int | None = None
    """Lane to drive in (default: the reference lane)."""
    traffic: bool = False
    """A traffic scene: agents switch on their traffic rules (follow a leader in the target
    lane, leave the vehicles behind to keep their distance; ``PlannerSettings.traffic``) and,
    unless ``lane_choice`` says otherwise, choose the lane."""
    lane_choice: bool | None = None
    """Agents choose their target lane among the road's lanes (``LaneChooser``); None: when
    their traffic rules are on (by default in a traffic scene). A recorded scene whose traffic
    does not react to the ego sets it without ``traffic``: its vehicles behind are then
    avoided as well, since they never brake."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Reward weights."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "vehicle", vehicle_preset(self.vehicle))
        if not (np.isfinite(self.dt) and 0.005 <= self.dt <= 0.5):
            raise ValueError(f"dt must be in [0.005, 0.5] s, got {self.dt!r}")
        if int(self.n_substeps) != self.n_substeps or not 1 <= self.n_substeps <= 100:
            raise ValueError(f"n_substeps must be an integer in [1, 100], got {self.n_substeps!r}")
        for k in ("v_ref", "v0"):
            v = getattr(self, k)
            if not (np.isfinite(v) and 1.0 <= v <= 60.0):
                raise ValueError(f"{k} must be a speed in [1, 60] m/s, got {v!r}")
        for k in ("v0_jitter", "e_y0_jitter"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"{k} must be >= 0, got {getattr(self, k)!r}")
        if self.target_lane is not None:
            self.road.lane_center(self.target_lane)  # validates
        if self.lane_choice is not None and not isinstance(self.lane_choice, bool):
            raise ValueError(f"lane_choice must be True, False or None, got "
                             f"{self.lane_choice!r}")
        winds = {"wind.mean": self.wind.mean, "wind.longitudinal": self.wind.longitudinal,
                 **{f"wind.components[{i}].amplitude": c.amplitude
                    for i, c in enumerate(self.wind.components)}}
        for k, v in winds.items():
            if not abs(v) <= WIND_MAX:
                raise ValueError(f"{k} must be in [-{WIND_MAX:g}, {WIND_MAX:g}] m/s, got {v!r}")

    @property
    def params(self) -> VehicleParams:
        """The plant's vehicle parameters."""
        assert isinstance(self.vehicle, VehicleParams)
        return self.vehicle

    def chooses_lanes(self, traffic: bool | None = None) -> bool:
        """Whether an agent chooses its target lane here: ``lane_choice``, or where that is
        None, whether the agent's traffic rules are on (``traffic``; None: the scene's own)."""
        if self.lane_choice is not None:
            return self.lane_choice
        return self.traffic if traffic is None else bool(traffic)

    @property
    def e_ref(self) -> float:
        """e_y of the reference lane centre (m)."""
        lane = self.road.reference_lane if self.target_lane is None else self.target_lane
        return self.road.lane_center(lane)

    def replace(self, **overrides: Any) -> ScenarioConfig:
        """A copy with overrides; nested settings accept dicts of their fields."""
        allowed = {f.name: f for f in dataclasses.fields(self)}
        changes: dict[str, Any] = {}
        for k, v in overrides.items():
            if k not in allowed:
                raise ValueError(f"unknown scenario option {k!r}; allowed: {sorted(allowed)}")
            changes[k] = _coerce(k, getattr(self, k), v)
        return dataclasses.replace(self, **changes)


def config_of(env: Any) -> ScenarioConfig:
    """The :class:`ScenarioConfig` of an smpc_gym env, a wrapped one, an SB3 VecEnv of them, or
    the config itself."""
    if isinstance(env, ScenarioConfig):
        return env
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    cfg = getattr(base, "config", None)
    if cfg is None and hasattr(env, "get_attr"):  # SB3 VecEnv, Gymnasium VectorEnv
        # SB3's has_attr asks the workers first, so a missing attribute never kills one
        if getattr(env, "has_attr", lambda name: True)("config"):
            try:
                cfg = env.get_attr("config")[0]
            except AttributeError:
                cfg = None
    if not isinstance(cfg, ScenarioConfig):
        raise ValueError(f"expected an smpc_gym env, a VecEnv of them or a ScenarioConfig; got "
                         f"{type(env).__name__} (no ScenarioConfig at .unwrapped.config)")
    return cfg


_NESTED = {"road": RoadSpec, "wind": WindSpec, "detection": DetectionNoise,
           "reward": RewardWeights}


def _check_type(name: str, current: Any, value: Any) -> None:
    """An override must have the kind of the field's current value: a number for a number
    (not a bool or a string), a bool for a bool, a list for a tuple."""
    def bad(allowed: str) -> ValueError:
        return ValueError(f"{name} must be {allowed}, got {value!r} ({type(value).__name__})")

    number = (int, float, np.integer, np.floating)
    if isinstance(current, bool):
        if not isinstance(value, (bool, np.bool_)):
            raise bad("true or false")
    elif isinstance(current, number):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, number):
            raise bad("a number")
        if not np.isfinite(value):
            raise bad("finite")
    elif isinstance(current, tuple) and not isinstance(value, (list, tuple)):
        raise bad("a list")


WIND_MAX = 60.0
"""Largest mean wind or gust amplitude a scenario accepts (m/s)."""


def _coerce(name: str, current: Any, value: Any) -> Any:
    if name in _NESTED:
        if isinstance(value, _NESTED[name]):
            return value
        if not isinstance(value, dict):
            raise ValueError(f"{name} must be a dict of {_NESTED[name].__name__} fields, got "
                             f"{value!r} ({type(value).__name__})")
        refuse_unknown(_NESTED[name], value, f"{name} option")
        for k, v in value.items():
            _check_type(f"{name}.{k}", getattr(current, k), v)
        if name == "wind" and "components" in value:
            value = {**value, "components": tuple(value["components"])}
        return dataclasses.replace(current, **value)
    if name == "obstacles":
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"obstacles must be a list of dicts of ObstacleSpec fields, got "
                             f"{value!r} ({type(value).__name__})")
        out = []
        for o in value:
            if isinstance(o, ObstacleSpec):
                out.append(o)
                continue
            if not isinstance(o, dict):
                raise ValueError(f"malformed obstacle {o!r}: expected a dict of ObstacleSpec "
                                 "fields")
            refuse_unknown(ObstacleSpec, o, "obstacle option")
            if "waypoints" in o:
                o = {**o, "waypoints": tuple(tuple(w) for w in o["waypoints"])}
            out.append(ObstacleSpec(**o))
        return tuple(out)
    if name == "vehicle":
        if not isinstance(value, (str, VehicleParams)):
            raise ValueError(f"vehicle must be a preset name or VehicleParams, got {value!r} "
                             f"({type(value).__name__})")
    elif name == "target_lane":
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise ValueError(f"target_lane must be a lane index (int) or None, got {value!r}")
    elif name == "lane_choice":
        pass  # checked by ScenarioConfig.__post_init__
    elif name == "name":
        if not isinstance(value, str):
            raise ValueError(f"name must be a string, got {value!r}")
    else:
        _check_type(name, current, value)
    return value


# --- the built-in scenarios ---------------------------------------------------------------

#: Thesis 4.1: straight two-lane road, a stopped vehicle in the ego's lane.
STATIC_OBSTACLE = ScenarioConfig(
    name="StaticObstacle",
    road=RoadSpec(n_lanes=2, lane_width=3.5),
    obstacles=(ObstacleSpec(s0=90.0, e_y=0.0, s0_jitter=15.0, e_y_jitter=0.3),),
    v_ref=20.0, v0=20.0)

#: Straight road onto an exposed bridge: a sharp crosswind edge, 1-cos gusts and turbulence,
#: forecast with bias and location error; a slower vehicle ahead in the ego's lane.
CROSSWIND = ScenarioConfig(
    name="Crosswind",
    road=RoadSpec(n_lanes=2, lane_width=3.5),
    wind=WindSpec(
        mean=1.0,
        components=(WindComponent("edge", s0=120.0, length=10.0, amplitude=9.0),
                    WindComponent("gust", s0=220.0, length=40.0, amplitude=6.0),
                    WindComponent("edge", s0=380.0, length=10.0, amplitude=-9.0)),
        turbulence_std=1.5, turbulence_time=2.0, forecast_bias_std=0.8,
        forecast_location_std=5.0, forecast_error_growth=0.3, random_sign=True),
    obstacles=(ObstacleSpec(s0=200.0, e_y=0.0, v_s=10.0, s0_jitter=20.0, v_s_jitter=2.0),),
    v_ref=25.0, v0=25.0)

#: Curvature profile (left bend R = 400 m, right bend R = 300 m) with crosswind and a static
#: obstacle in the bend.
CURVED_ROAD = ScenarioConfig(
    name="CurvedRoad",
    road=RoadSpec(n_lanes=2, lane_width=3.5,
                  curvature_s=(0.0, 50.0, 100.0, 200.0, 250.0, 300.0, 400.0, 450.0),
                  curvature=(0.0, 0.0, 1 / 400, 1 / 400, 0.0, -1 / 300, -1 / 300, 0.0)),
    wind=WindSpec(mean=3.0, turbulence_std=1.0, forecast_bias_std=0.5, random_sign=True),
    obstacles=(ObstacleSpec(s0=160.0, e_y=0.0, s0_jitter=20.0, e_y_jitter=0.3),),
    v_ref=20.0, v0=20.0)

SCENARIOS: dict[str, ScenarioConfig] = {
    "StaticObstacle": STATIC_OBSTACLE, "Crosswind": CROSSWIND, "CurvedRoad": CURVED_ROAD}
"""The scripted scenarios by name (the ids ``smpc_gym/<name>-v0`` / ``-v1``); the traffic ids
have their own entry points (``smpc_gym.envs.TRAFFIC_ENVS``)."""

#: Multi-lane highway for highway-env traffic (HighwayTraffic-v0, HighwayReplay-v0): three 4 m
#: lanes (highway-env's network), the ego starting in the middle lane at 25 m/s among slower
#: IDM/MOBIL traffic, and a moderate crosswind with gusts.
HIGHWAY = ScenarioConfig(
    name="Highway", traffic=True,
    road=RoadSpec(n_lanes=3, lane_width=4.0, reference_lane=0),
    wind=WindSpec(
        mean=2.0,
        components=(WindComponent("gust", s0=300.0, length=40.0, amplitude=5.0),
                    WindComponent("zone", s0=600.0, length=150.0, amplitude=4.0)),
        turbulence_std=1.0, turbulence_time=2.0, forecast_bias_std=0.5, random_sign=True),
    target_lane=1, v_ref=25.0, v0=25.0, v0_jitter=0.0, e_y0_jitter=0.0)

EVAL_SEEDS: tuple[int, ...] = tuple(range(10_000, 10_010))
"""Episode seeds of every evaluation: RL training's periodic evaluation, the learning-curve
reference lines and the default benchmark suite use these, so all face the same episodes."""
