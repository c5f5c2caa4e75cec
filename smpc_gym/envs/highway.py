"""The two traffic scenarios: live highway-env co-simulation and recorded replay.

Both are :class:`~smpc_gym.envs.road_env.RoadEnv` with the same observation, action, reward
and ``info`` as every other scenario (so RL agents train here unchanged); only the obstacle
stream differs. The road must be highway-env's straight network: ``n_lanes`` =
``traffic.lanes_count`` lanes of 4 m.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from ..obstacles.highway import HighwayLiveStream, HighwayScene, ReplayStream, TrafficRecording
from .config import HIGHWAY, ScenarioConfig
from .road_env import RoadEnv

DEFAULT_RECORDING = "highway_replay.npz"
"""File name of the recording shipped in ``smpc_gym/data``."""


def default_recording_path() -> Path:
    """Path of the shipped recording."""
    return Path(str(resources.files("smpc_gym") / "data" / DEFAULT_RECORDING))


def _check_road(cfg: ScenarioConfig, n_lanes: int, lane_width: float, what: str) -> None:
    road = cfg.road
    if road.n_lanes != n_lanes or road.lane_width != lane_width:
        raise ValueError(f"{what} has {n_lanes} lanes of {lane_width} m; the scenario's road has "
                         f"{road.n_lanes} of {road.lane_width} m (set road={{'n_lanes': "
                         f"{n_lanes}, 'lane_width': {lane_width}}})")
    if any(k != 0.0 for k in road.curvature):
        raise ValueError(f"{what} needs a straight road (highway-env's straight network); "
                         f"road.curvature = {road.curvature}")


def start_lane(cfg: ScenarioConfig) -> int:
    """Our index of the lane the ego starts in (the target lane, else the reference lane)."""
    return cfg.road.reference_lane if cfg.target_lane is None else cfg.target_lane


def make_highway_traffic_env(traffic: dict[str, Any] | HighwayScene | None = None,
                             render_mode: str | None = None, **overrides: Any) -> RoadEnv:
    """``smpc_gym/HighwayTraffic-v0``: live highway-env traffic that reacts to the ego.

    ``traffic`` holds :class:`~smpc_gym.obstacles.highway.HighwayScene` options (lanes_count,
    vehicles_count, vehicles_density, ...); other keywords override the scenario.
    """
    scene = HighwayScene.from_options(traffic)
    base = HIGHWAY
    if scene.lanes_count != base.road.n_lanes and "road" not in overrides:
        overrides["road"] = {"n_lanes": scene.lanes_count}
        if base.target_lane is not None and base.target_lane >= scene.lanes_count:
            overrides.setdefault("target_lane", scene.lanes_count - 1)
    cfg = base.replace(**overrides) if overrides else base
    _check_road(cfg, scene.lanes_count, scene.lane_width, "traffic")
    if cfg.v0 != scene.ego_speed:
        cfg = cfg.replace(v0=scene.ego_speed, v0_jitter=0.0)
    p = cfg.params
    stream = HighwayLiveStream(scene, start_lane(cfg), cfg.road.reference_lane, cfg.dt,
                               ego_length=p.length, ego_width=p.width)
    return RoadEnv(cfg, render_mode=render_mode, obstacle_stream=stream)


def make_highway_replay_env(recording: str | Path | TrafficRecording | None = None,
                            render_mode: str | None = None,
                            episodes: str | Sequence[int] = "all", **overrides: Any) -> RoadEnv:
    """``smpc_gym/HighwayReplay-v0``: recorded highway-env traffic, played back (non-reactive).

    ``recording`` is a file written by ``smpc-gym record-traffic`` (default: the set shipped in
    ``smpc_gym/data``). ``reset(options={"episode": i})`` picks a recorded episode; otherwise
    the seed picks one (``seed mod N``) among ``episodes``: "all", "train" (the first four
    fifths: what the RL baselines train on), "heldout" (the last fifth) or a list of indices.
    """
    if isinstance(recording, TrafficRecording):
        rec = recording
    else:
        rec = TrafficRecording.load(recording or default_recording_path())
    meta = rec.meta
    overrides.setdefault("road", {"n_lanes": int(meta["n_lanes"]),
                                  "lane_width": float(meta["lane_width"]),
                                  "reference_lane": int(meta["reference_lane"])})
    overrides.setdefault("target_lane", int(meta["ego_lane"]))
    overrides.setdefault("dt", float(meta["dt"]))
    scene = meta.get("scene", {})
    overrides.setdefault("v0", float(scene.get("ego_speed", HIGHWAY.v0)))
    cfg = HIGHWAY.replace(**overrides)
    _check_road(cfg, int(meta["n_lanes"]), float(meta["lane_width"]), "the recording")
    if cfg.road.reference_lane != int(meta["reference_lane"]) or start_lane(cfg) != int(
            meta["ego_lane"]):
        raise ValueError(f"the recording's frame has reference lane {meta['reference_lane']} "
                         f"and the ego starting in lane {meta['ego_lane']}; the scenario has "
                         f"{cfg.road.reference_lane} and {start_lane(cfg)}")
    stream = ReplayStream(rec, cfg.dt, sigma_rate=float(scene.get("sigma_rate",
                                                                 HighwayScene.sigma_rate)),
                          episodes=episodes)
    return RoadEnv(cfg, render_mode=render_mode, obstacle_stream=stream)
