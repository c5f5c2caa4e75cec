"""``smpc_gym/NGSIM-v0`` and ``smpc_gym/NGSIM_US101-v0``: recorded US-101 traffic (NGSIM via
CommonRoad), played back. NGSIM plays a 10 s scene (episodes of 3-10 s); NGSIM_US101 a 16.6 s
scene whose episodes last 15 s or more and were chosen to need planning (see
:data:`NGSIM_US101_RECORDING`).

The ego replaces one recorded vehicle (removed from that episode's traffic): it starts at that
vehicle's recorded place, in its lane, at its recorded speed, with the vehicle's mean recorded
speed as the reference speed. The other vehicles replay their recorded trajectories
(non-reactive, as log replays are). The road is the recording's: the centre line of the
lanelet path as the reference (its fitted curvature profile), lanes from the adjacent
lanelets. Observation, action, reward, cost and crosswind are those of every scenario. An
episode lasts as long as its recording (``info["recording_end"]`` marks its truncation).
The seed picks the episode: ``seed mod N`` (N episodes, :meth:`ReplayStream.episode_for_seed`).
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from ..obstacles.recording import TrafficRecording
from ..obstacles.replay import ReplayStream
from ..road import RoadSpec
from ..wind import WindComponent, WindSpec
from .config import ScenarioConfig
from .road_env import RoadEnv

NGSIM_RECORDING = "USA_US101-4_1_T-1.npz"
"""The converted scene shipped in ``smpc_gym/data/ngsim`` (``smpc-gym import-commonroad``)."""
NGSIM_MAX_STEPS = 200
"""Longest episode of the shipped scene (10 s at dt = 0.05 s); shorter ones end with the
recording."""
NGSIM_US101_RECORDING = "USA_US101-22_1_T-1.npz"
"""The long scene (``smpc_gym/NGSIM_US101``): 54 vehicles over 16.6 s on 323 m of US-101.
Its episodes (made by ``smpc-gym import-commonroad --start-every 0.5 --min-duration 15
--min-path-time 10 --conflict-headway 0.7``, see ``smpc_gym/data/ngsim/SOURCES.md``) last at
least 15 s, keep the ego on the recorded stretch for at least 10 s, and bring a lane keeper
that ignores traffic within 0.7 s of a recorded vehicle ahead."""
NGSIM_US101_MAX_STEPS = 332
"""Longest episode of the long scene (16.6 s at dt = 0.05 s); every one lasts >= 300 steps."""

#: Congested US-101 (NGSIM, 2005): speeds 5-17 m/s, lanes of ~3.5 m; a moderate crosswind with
#: one gust over the 120 m stretch. Road, start and reference speed come from the recording.
#: Agents choose lanes but keep clear of the vehicles behind too (``lane_choice`` without
#: ``traffic``): the recorded traffic never brakes for the ego.
NGSIM = ScenarioConfig(
    name="NGSIM", lane_choice=True,
    road=RoadSpec(n_lanes=5, lane_width=3.5, reference_lane=4),
    wind=WindSpec(mean=2.0, components=(WindComponent("gust", s0=60.0, length=30.0,
                                                      amplitude=4.0),),
                  turbulence_std=1.0, turbulence_time=2.0, forecast_bias_std=0.5,
                  random_sign=True),
    v_ref=12.0, v0=12.0, v0_jitter=0.0, e_y0_jitter=0.0)


def ngsim_recording_path(name: str = NGSIM_RECORDING) -> Path:
    """Path of a converted scene shipped in ``smpc_gym/data/ngsim``."""
    return Path(str(resources.files("smpc_gym") / "data" / "ngsim" / name))


def scenario_for(rec: TrafficRecording, base: ScenarioConfig = NGSIM,
                 **overrides: Any) -> ScenarioConfig:
    """The scenario of an imported recording: its road (lanes, width, curvature profile) and
    dt; ``overrides`` as for ``gymnasium.make``."""
    meta = rec.meta
    road = {"n_lanes": int(meta["n_lanes"]), "lane_width": float(meta["lane_width"]),
            "reference_lane": int(meta["reference_lane"])}
    if "road" in meta:
        road |= {"curvature_s": tuple(meta["road"]["curvature_s"]),
                 "curvature": tuple(meta["road"]["curvature"])}
    cfg = base.replace(road=road, dt=float(meta["dt"]), target_lane=int(meta["ego_lane"]))
    return cfg.replace(**overrides) if overrides else cfg


def make_ngsim_env(recording: str | Path | TrafficRecording | None = None,
                   render_mode: str | None = None, episodes: str | Sequence[int] = "all",
                   **overrides: Any) -> RoadEnv:
    """``smpc_gym/NGSIM-v0``: a recording of ``smpc-gym import-commonroad`` (default: the
    shipped US-101 scene), the ego in place of a recorded vehicle. ``reset(options={"episode":
    i})`` picks an episode; otherwise the seed does (``seed mod N`` among ``episodes``:
    "all", "train", "heldout" or indices, see :func:`~smpc_gym.obstacles.replay.split_episodes`)."""
    rec = recording if isinstance(recording, TrafficRecording) else TrafficRecording.load(
        recording or ngsim_recording_path())
    if rec.ego_start is None:
        raise ValueError("NGSIM-v0 needs a recording whose episodes give the ego's start "
                         "(made by `smpc-gym import-commonroad`); this one has none")
    if "road" in overrides:
        raise ValueError("NGSIM-v0 takes its road from the recording; 'road' cannot be "
                         "overridden")
    cfg = scenario_for(rec, **overrides)
    stream = ReplayStream(rec, cfg.dt, sigma_rate=float(rec.meta.get("sigma_rate", 0.35)),
                          end_with_recording=True, episodes=episodes)
    return RoadEnv(cfg, render_mode=render_mode, obstacle_stream=stream)


def make_ngsim_us101_env(recording: str | Path | TrafficRecording | None = None,
                         render_mode: str | None = None,
                         episodes: str | Sequence[int] = "all", **overrides: Any) -> RoadEnv:
    """``smpc_gym/NGSIM_US101-v0``: :func:`make_ngsim_env` on the long US-101 scene
    (:data:`NGSIM_US101_RECORDING`) unless ``recording`` names another."""
    return make_ngsim_env(recording or ngsim_recording_path(NGSIM_US101_RECORDING),
                          render_mode=render_mode, episodes=episodes, **overrides)
