"""SMPC and MPC agents: the planner behind stable-baselines3's ``predict`` protocol.

They read only the observation (decoded with the public layout), plus their own model of the
vehicle (by default the env's preset, which may deliberately be changed with ``vehicle=``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..envs.actuators import input_to_command
from ..envs.config import config_of
from ..envs.layout import (
    DS_AHEAD,
    EGO,
    K_OBSTACLES,
    LAYOUT_V1,
    LAYOUTS,
    OBSTACLE_FIELDS,
    layout_of,
    obstacle_slots,
    road_ahead,
    wind_forecast,
)
from ..options import refuse_unknown
from ..planning import Plan, PlannerInput, PlannerSettings, QPWeights, SMPCPlanner
from ..vehicle.params import VehicleParams, vehicle_preset
from .lane_choice import LaneChoiceSettings, LaneChooser
from .tracking import DetectionTracker, TrackingSettings


def decode_observation(obs: np.ndarray) -> PlannerInput:
    """Planner input from one observation vector of either layout (layout.py). Layout v1
    gives the forecast by position and the e_y bounds along the road ahead; layout v0 the
    forecast by control step and the bounds at the ego."""
    o = np.asarray(obs, dtype=float)
    lay = layout_of(o)
    ego = o[EGO]
    x0 = np.array([ego[0], ego[1], ego[2], ego[3], ego[4], 0.0])
    slots = obstacle_slots(o).reshape(K_OBSTACLES, OBSTACLE_FIELDS).copy()
    wm, ws = wind_forecast(o)
    road = road_ahead(o)
    inp = PlannerInput(x0=x0, u_prev=ego[5:7].copy(), obstacles=slots, wind_mean=wm.copy(),
                       wind_std=ws.copy(), ey_min=float(road.ey_min[0]),
                       ey_max=float(road.ey_max[0]), ey_ref=road.ey_ref, v_ref=road.v_ref,
                       curvature=road.curvature, curvature_ds=road.ds)
    if lay.code == LAYOUT_V1:
        inp.wind_ds = DS_AHEAD
        inp.ey_min_ahead, inp.ey_max_ahead, inp.road_ds = road.ey_min, road.ey_max, road.ds
    return inp


def forecast_error_model(wind, dt: float) -> np.ndarray:
    """(bias std, trend std, turbulence std, phi) of a :class:`~smpc_gym.wind.WindSpec`'s
    forecast at control step ``dt`` (s): what :class:`~smpc_gym.planning.PlannerInput` takes."""
    return np.array([wind.forecast_bias_std, wind.forecast_error_growth, wind.turbulence_std,
                     float(np.exp(-dt / wind.turbulence_time))])


def settings_from(config: dict[str, Any]) -> PlannerSettings:
    """PlannerSettings from a flat dict (YAML presets); unknown keys are refused by name, and
    PlannerSettings refuses out-of-range values naming the field."""
    refuse_unknown(PlannerSettings, config, "planner option")
    c = dict(config)
    if isinstance(c.get("weights"), dict):
        refuse_unknown(QPWeights, c["weights"], "weights option")
        c["weights"] = QPWeights(**{k: tuple(v) if isinstance(v, list) else v
                                    for k, v in c["weights"].items()})
    return PlannerSettings(**c)


class SMPCAgent:
    """Stochastic MPC agent (thesis 3.1.5-3.2), receding horizon.

    ``SMPCAgent(env, p=0.9, horizon=80, form="linear", ...)``: keyword arguments are the fields
    of :class:`~smpc_gym.planning.PlannerSettings`, plus ``vehicle`` (the planner's own model:
    a preset name or VehicleParams; default the env's), ``algorithm`` ("receding" or
    "single": plan once per episode with the single-horizon algorithm and follow that plan)
    and ``tracking``: the detected obstacles are tracked over time, their per-step jitter
    averaged out and their std reduced to what is left (:mod:`smpc_gym.agents.tracking`,
    with the env's published detection error model); True (default), a dict or
    :class:`~smpc_gym.agents.tracking.TrackingSettings`, or False to plan on each detection
    as it comes. Without an env there is no error model and no tracking.

    ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``
    accepts one observation (379,) in layout v1 or (161,) in v0, or a batch (n, 379) / (n, 161),
    finite (else ValueError); each batch
    row has its own planner and warm start, reset where ``episode_start`` is True, and all are
    reset when the env the agent was built on has been reset since (so an episode never
    depends on the last one, even without ``reset()``). ``last_plan`` is the latest
    :class:`~smpc_gym.planning.Plan` (row 0 for batches), ``plans`` one per row.
    """

    default_p = 0.9

    def __init__(self, env=None, vehicle: str | VehicleParams | None = None,
                 algorithm: str = "receding", dt: float | None = None,
                 lane_choice: LaneChoiceSettings | dict | None = None,
                 tracking: TrackingSettings | dict | bool | None = True, **config: Any):
        scenario = config_of(env) if env is not None else None
        params = scenario.params if scenario is not None else None
        env_dt = scenario.dt if scenario is not None else None
        if scenario is not None and "traffic" not in config:
            config["traffic"] = bool(scenario.traffic)
        if vehicle is not None:
            params = vehicle_preset(vehicle)
        if params is None or (dt or env_dt) is None:
            raise ValueError("SMPCAgent needs env=... or both vehicle=... and dt=...")
        if algorithm not in ("receding", "single"):
            raise ValueError(f"algorithm must be 'receding' or 'single', got {algorithm!r}")
        config.setdefault("p", self.default_p)
        self.settings = self._settings(config)
        self.params, self.dt, self.algorithm = params, float(dt or env_dt), algorithm
        self.forecast_error = (forecast_error_model(scenario.wind, self.dt)
                               if scenario is not None else None)
        """The wind forecast's published error model (bias, trend, turbulence std, phi): the
        scenario's seed-independent WindSpec, never the episode's draws."""
        base = getattr(env, "unwrapped", None)
        self._env_base = base if hasattr(base, "episode_count") else None
        self._episode_seen = getattr(self._env_base, "episode_count", None)
        # the renderer draws the plan (only when the env renders: it costs a copy per step)
        self._show_plan = (getattr(base, "show_plan", None)
                           if getattr(base, "render_mode", None) is not None else None)
        self._lanes = None
        if (scenario is not None and scenario.road.n_lanes > 1
                and scenario.chooses_lanes(self.settings.traffic)):
            road = scenario.road
            lc = lane_choice
            if isinstance(lane_choice, dict):
                refuse_unknown(LaneChoiceSettings, lane_choice, "lane_choice option")
                lc = LaneChoiceSettings(**lane_choice)
            home = road.reference_lane if scenario.target_lane is None else scenario.target_lane
            self._lanes = (np.array([road.lane_center(i) for i in range(road.n_lanes)]), home,
                           road.lane_width, lc, 0.5 * scenario.params.width + road.margin)
        if isinstance(tracking, dict):
            refuse_unknown(TrackingSettings, tracking, "tracking option")
            tracking = TrackingSettings(**tracking)
        elif not (isinstance(tracking, TrackingSettings) or tracking in (True, False, None)):
            raise ValueError(f"tracking must be True, False, a dict or TrackingSettings, "
                             f"got {tracking!r}")
        self._tracking = None  # (the scenario's detection error model, TrackingSettings)
        if tracking not in (False, None) and scenario is not None:
            self._tracking = (scenario.detection, None if tracking is True else tracking)
        self.choosers: list[LaneChooser] = []
        self.trackers: list[DetectionTracker] = []
        """One per batch row: the detections fused over time (agents/tracking.py); empty
        with ``tracking=False`` or without an env."""
        self.planners: list[SMPCPlanner] = []
        self.plans: list[Plan | None] = []
        self.inputs: list[PlannerInput | None] = []
        """The latest planner input of each batch row (what the plan was made from)."""
        self._step_in_plan: list[int] = []

    def _settings(self, config: dict[str, Any]) -> PlannerSettings:
        return settings_from(config)

    def _planner(self, i: int) -> SMPCPlanner:
        while len(self.planners) <= i:
            self.planners.append(SMPCPlanner(self.params, self.dt, self.settings, K_OBSTACLES))
            if self._lanes is not None:
                centres, home, width, lc, offset = self._lanes
                self.choosers.append(LaneChooser(centres, home, width, self.dt, lc,
                                                 edge_offset=offset,
                                                 follows_traffic=self.settings.traffic))
            if self._tracking is not None:
                det, ts = self._tracking
                self.trackers.append(DetectionTracker((det.offset_std_s, det.offset_std_ey),
                                                      (det.jitter_std_s, det.jitter_std_ey),
                                                      self.dt, ts))
            self.plans.append(None)
            self.inputs.append(None)
            self._step_in_plan.append(0)
        return self.planners[i]

    @property
    def last_plan(self) -> Plan | None:
        """The latest plan of batch row 0."""
        return self.plans[0] if self.plans else None

    @property
    def status_counts(self) -> dict[str, int]:
        """How often each plan status occurred, over all rows since construction."""
        return self._total("counts")

    @property
    def below_p_share(self) -> dict[str, float]:
        """Share of planning steps (all rows) whose plan was not run at the requested p:
        {"lower_p": share, "brake": share, "total": share}; zeros before the first step."""
        counts = self.status_counts
        steps = sum(counts.values())
        out = {k: (counts.get(k, 0) / steps if steps else 0.0) for k in ("lower_p", "brake")}
        out["total"] = out["lower_p"] + out["brake"]
        return out

    @property
    def solver_counts(self) -> dict[str, int]:
        """Solver events ("refined", "exact", "skipped_first", "inexact", "pattern_miss"; see
        :attr:`SMPCPlanner.solver_counts`), over all rows."""
        return self._total("solver_counts")

    def _total(self, name: str) -> dict[str, int]:
        total: dict[str, int] = {}
        for pl in self.planners:
            for k, v in getattr(pl, name).items():
                total[k] = total.get(k, 0) + v
        return total

    def reset(self) -> None:
        """Forget warm starts and passing sides (call at each new episode)."""
        for pl in self.planners:
            pl.reset()
        for ch in self.choosers:
            ch.reset()
        for tr in self.trackers:
            tr.reset()
        self.plans = [None] * len(self.planners)
        self.inputs = [None] * len(self.planners)
        self._step_in_plan = [0] * len(self.planners)
        self._episode_seen = getattr(self._env_base, "episode_count", None)

    def _reset_row(self, i: int) -> None:
        if i < len(self.planners):
            self.planners[i].reset()
            if self.choosers:
                self.choosers[i].reset()
            if self.trackers:
                self.trackers[i].reset()
            self.plans[i] = None
            self._step_in_plan[i] = 0

    def _planner_input(self, i: int, obs: np.ndarray) -> PlannerInput:
        """Row ``i``'s planner input: the decoded observation with its detections tracked,
        the forecast's error model and (where lanes are chosen) the lane chosen for it."""
        inp = decode_observation(obs)
        inp.forecast_error = self.forecast_error
        if self.trackers:
            inp.obstacles = self.trackers[i](inp.obstacles, inp.x0, float(inp.curvature[0]))
        self.inputs[i] = inp
        if self.choosers:
            if not self.choosers[i].started:  # home: the lane of the episode's reference
                self.choosers[i].reset(home=self.choosers[i].lane_of(inp.ey_ref))
            lane = self.choosers[i](inp.obstacles, inp.x0[4], inp.x0[0], inp.v_ref,
                                    inp.ey_min_ahead, inp.ey_max_ahead, inp.road_ds)
            inp.ey_ref = float(self.choosers[i].centres[lane])
            inp.ey_brake = float(self.choosers[i].centres[self.choosers[i].refuge])
            if not self.settings.traffic:  # no following constraint: a speed behind leaders
                inp.v_ref = min(inp.v_ref, self.choosers[i].following_speed(inp.obstacles,
                                                                            inp.x0[4]))
            else:
                inp.cut_in = self.choosers[i].in_open_lane(inp.obstacles, inp.x0[4])
                inp.v_ref = min(inp.v_ref, self.choosers[i].passing_speed(
                    inp.obstacles, inp.x0[4], self.params.a_rate_max, float(inp.u_prev[1]),
                    -self.params.a_min))
        return inp

    def _act_one(self, i: int, obs: np.ndarray) -> np.ndarray:
        pl = self._planner(i)
        inp = self._planner_input(i, obs)
        if self.algorithm == "single":
            if self.plans[i] is None:
                self.plans[i] = pl.plan_single_horizon(inp)
                self._step_in_plan[i] = 0
            k = min(self._step_in_plan[i], pl.T - 1)
            self._step_in_plan[i] += 1
            return input_to_command(self.plans[i].inputs[k], self.params)
        plan = pl.step(inp)
        self.plans[i] = plan
        if i == 0 and self._show_plan is not None:
            self._show_plan(plan.states[:, [5, 4]])
        return input_to_command(plan.inputs[0], self.params)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3 ``PolicyPredictor`` protocol; returns (actions, state) with state passed through."""
        try:
            obs = np.asarray(observation, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"observation must be numeric, got {type(observation).__name__}"
                             ) from None
        if obs.ndim not in (1, 2) or obs.shape[-1] not in {lay.dim for lay in LAYOUTS.values()}:
            shapes = " or ".join(f"({lay.dim},) / (n, {lay.dim}) (layout {name})"
                                 for name, lay in LAYOUTS.items())
            raise ValueError(f"observation must have shape {shapes}, got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            dim = obs.shape[-1]
            bad = np.flatnonzero(~np.isfinite(obs.reshape(-1, dim)).all(axis=0))
            raise ValueError(f"observation must be finite; NaN or inf at index "
                             f"{bad[:10].tolist()} (layout {layout_of(dim).name}: "
                             "smpc_gym/envs/layout.py)")
        from .validation import check_observation

        check_observation(observation, obs, episode_start)  # numbers, rows, magnitude
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if self._env_base is not None and self._env_base.episode_count != self._episode_seen:
            self.reset()  # the env this agent was built on started a new episode
        if episode_start is not None:
            for i, start in enumerate(np.atleast_1d(episode_start)):
                if start:
                    self._reset_row(i)
        acts = np.stack([self._act_one(i, batch[i]) for i in range(batch.shape[0])])
        return (acts[0] if single else acts), state


class MPCAgent(SMPCAgent):
    """Deterministic MPC: the same planner with p = 0.5 and Sigma = 0 (its plans touch the
    inflated obstacle as detected)."""

    default_p = 0.5

    def __init__(self, env=None, **config: Any):
        for k, fixed in (("p", 0.5), ("noise_scale", 0.0)):
            if k in config and config[k] != fixed:
                raise ValueError(f"MPCAgent is the deterministic MPC ({k} = {fixed}); got "
                                 f"{k}={config[k]!r}: use SMPCAgent({k}=...) instead")
        super().__init__(env, **config)

    def _settings(self, config: dict[str, Any]) -> PlannerSettings:
        config = {**config, "p": 0.5, "noise_scale": 0.0, "wind_aware": config.get(
            "wind_aware", True)}
        return settings_from(config)


def load_agent_presets(path: str) -> dict[str, PlannerSettings]:
    """Read a YAML file of named planner presets (root ``agents/smpc.yaml``); every entry is
    validated, and a bad one is refused naming the entry and the file."""
    import yaml

    with open(path) as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of preset names to settings")
    out = {}
    for name, cfg in data.items():
        try:
            out[name] = settings_from(dict(cfg or {}))
        except (ValueError, TypeError) as e:
            raise ValueError(f"{path}: preset {name!r}: {e}") from None
    return out
