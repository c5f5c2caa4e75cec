"""Merge and lane-drop scenarios, live (highway-env's traffic reacts) and replayed.

``smpc_gym/HighwayMerge-v0`` / ``HighwayMergeReplay-v0``: an on-ramp whose vehicles merge into
the ego's lane over highway-env merge-v0's merge lane. ``smpc_gym/HighwayLaneDrop-v0`` /
``HighwayLaneDropReplay-v0``: three lanes to two, the right lane's vehicles merging into the
ego's. Both are :class:`~smpc_gym.envs.road_env.RoadEnv` with HighwayTraffic-v0's contract
(observation, reward, cost, crosswind); the road's edges follow the lanes that start and end
(:meth:`~smpc_gym.obstacles.highway_ramps.RampScene.edges`), so the observation's e_y bounds
show them. Scenes: :mod:`smpc_gym.obstacles.highway_ramps`.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from ..obstacles.highway_live import HighwayLiveStream
from ..obstacles.highway_ramps import RampScene, RampSim
from ..obstacles.recording import TrafficRecording, record_scenes
from ..obstacles.replay import ReplayStream
from .config import HIGHWAY, ScenarioConfig
from .road_env import RoadEnv

RAMP_RECORDINGS = {"merge": "merge_replay.npz", "lane_drop": "lane_drop_replay.npz"}
"""Recordings shipped in ``smpc_gym/data`` (``smpc-gym record-traffic --scene KIND``)."""
RAMP_STEPS = 400
"""Episode steps of the ramp ids (20 s at dt = 0.05 s: the merge lane and the drop are
passed at 6-10 s)."""


def ramp_recording_path(kind: str) -> Path:
    """Path of the shipped recording of a ramp scene kind."""
    return Path(str(resources.files("smpc_gym") / "data" / RAMP_RECORDINGS[kind]))


def ramp_scenario(scene: RampScene, **overrides: Any) -> ScenarioConfig:
    """HighwayTraffic-v0's scenario on the ramp scene's road (3 lanes of 4 m, edges along s);
    the ego in our lane 1 at the scene's speed."""
    es, er, el = scene.edges()
    if "road" in overrides:
        raise ValueError("the ramp scenarios take their road from the scene ('road' cannot "
                         "be overridden; set traffic={...} options instead)")
    # a traffic scene (HIGHWAY's traffic flag): the SMPC agent turns its traffic rules on
    cfg = HIGHWAY.replace(name="Highway", road={
        "n_lanes": 3, "lane_width": scene.lane_width, "reference_lane": 0,
        "edges_s": es, "edges_right": er, "edges_left": el},
        target_lane=1, v0=scene.ego_speed, v0_jitter=0.0)
    return cfg.replace(**overrides) if overrides else cfg


def _live(kind: str, traffic: dict[str, Any] | RampScene | None, render_mode: str | None,
          overrides: dict[str, Any]) -> RoadEnv:
    scene = RampScene.from_options(traffic, kind)
    if scene.kind != kind:
        raise ValueError(f"traffic.kind is {scene.kind!r}; this id is the {kind!r} scene")
    cfg = ramp_scenario(scene, **overrides)
    p = cfg.params
    stream = HighwayLiveStream(scene, 1, 0, cfg.dt, ego_length=p.length, ego_width=p.width,
                               max_obstacles=scene.vehicles_count + scene.ramp_vehicles,
                               sim=RampSim(scene))
    return RoadEnv(cfg, render_mode=render_mode, obstacle_stream=stream)


def _replay(kind: str, recording: str | Path | TrafficRecording | None,
            render_mode: str | None, episodes: str | Sequence[int],
            overrides: dict[str, Any]) -> RoadEnv:
    rec = recording if isinstance(recording, TrafficRecording) else TrafficRecording.load(
        recording or ramp_recording_path(kind))
    scene = RampScene.from_options(rec.meta.get("scene"))
    if scene.kind != kind:
        raise ValueError(f"the recording is of the {scene.kind!r} scene; this id replays "
                         f"{kind!r}")
    cfg = ramp_scenario(scene, **overrides)
    stream = ReplayStream(rec, cfg.dt, sigma_rate=scene.sigma_rate, episodes=episodes)
    return RoadEnv(cfg, render_mode=render_mode, obstacle_stream=stream)


def record_ramp_traffic(scene: RampScene, seeds, duration: float, dt: float = 0.05,
                        progress: bool = False) -> TrafficRecording:
    """Record seeded ramp scenes (stand-in ego, as ``record_traffic``) for the replay ids."""
    import dataclasses

    rec = record_scenes(RampSim(scene), scene.vehicles_count + scene.ramp_vehicles,
                        scene.ego_speed, seeds, duration, dt, progress)
    rec.meta.update({"n_lanes": 3, "lane_width": scene.lane_width, "reference_lane": 0,
                     "ego_lane": 1, "scene": dataclasses.asdict(scene)})
    return rec


def make_merge_env(traffic=None, render_mode=None, **overrides) -> RoadEnv:
    """``smpc_gym/HighwayMerge-v0``: live on-ramp merge (``traffic``: RampScene options)."""
    return _live("merge", traffic, render_mode, overrides)


def make_lane_drop_env(traffic=None, render_mode=None, **overrides) -> RoadEnv:
    """``smpc_gym/HighwayLaneDrop-v0``: live three-to-two lane drop."""
    return _live("lane_drop", traffic, render_mode, overrides)


def make_merge_replay_env(recording=None, render_mode=None,
                          episodes: str | Sequence[int] = "all", **overrides) -> RoadEnv:
    """``smpc_gym/HighwayMergeReplay-v0``: recorded merge scenes (seed mod N picks one among
    ``episodes``, as for ``HighwayReplay-v0``)."""
    return _replay("merge", recording, render_mode, episodes, overrides)


def make_lane_drop_replay_env(recording=None, render_mode=None,
                              episodes: str | Sequence[int] = "all", **overrides) -> RoadEnv:
    """``smpc_gym/HighwayLaneDropReplay-v0``: recorded lane-drop scenes (``episodes`` as for
    ``HighwayReplay-v0``)."""
    return _replay("lane_drop", recording, render_mode, episodes, overrides)
