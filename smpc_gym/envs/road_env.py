"""The Gymnasium environment: road-aligned nonlinear bicycle in crosswind among detected
obstacles."""

from __future__ import annotations

from math import isfinite
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..obstacles.streams import ObstacleStream, ScriptedStream
from ..wind import WindState
from . import core
from .attribution import collision_at_fault
from .config import ScenarioConfig
from .layout import CURRENT_LAYOUT, ObservationLayout, layout_named


def constants(cfg: ScenarioConfig, wind: WindState) -> np.ndarray:
    """The per-env constants of the compiled step: a (1,) array of dtype core.CONSTANTS (the
    env hands its record, ``[0]``, to the kernels)."""
    p, road, det, rw = cfg.params, cfg.road, cfg.detection, cfg.reward
    c = np.zeros(1, core.CONSTANTS)
    lo, hi = road.bounds(0.5 * p.width)
    c["dt"], c["n_substeps"] = cfg.dt, cfg.n_substeps
    c["delta_max"], c["delta_rate_max"] = p.delta_max, p.delta_rate_max
    c["a_min"], c["a_max"], c["a_rate_max"] = p.a_min, p.a_max, p.a_rate_max
    c["v_ref"], c["e_ref"] = cfg.v_ref, cfg.e_ref
    c["half_length"], c["half_width"] = 0.5 * p.length, 0.5 * p.width
    c["ey_min"], c["ey_max"] = lo, hi
    c["right_edge"], c["left_edge"] = road.right_edge, road.left_edge
    c["wind_mean"], c["wind_longitudinal"] = cfg.wind.mean, cfg.wind.longitudinal
    c["wind_sign"], c["wind_bias"], c["wind_shift"] = wind.sign, wind.bias, wind.shift
    c["turbulence_phi"], c["turbulence_std"] = wind.phi, cfg.wind.turbulence_std
    c["forecast_bias_std"], c["forecast_error_growth"] = cfg.wind.forecast_bias_std, \
        cfg.wind.forecast_error_growth
    c["w_ey"], c["w_lat"], c["w_jerk"] = rw.w_ey, rw.w_lat, rw.w_jerk
    c["w_steer"], c["crash_penalty"] = rw.w_steer, rw.crash_penalty
    c["lane_width"] = road.lane_width
    c["jitter_std_s"], c["jitter_std_ey"] = det.jitter_std_s, det.jitter_std_ey
    c["detection_std_s"], c["detection_std_ey"] = det.std
    c["wind_trend"], c["forecast_location_std"] = wind.trend, cfg.wind.forecast_location_std
    return c


def initial_state(cfg: ScenarioConfig, rng: np.random.Generator) -> np.ndarray:
    """Start on the reference lane centre, at v0 (jittered), aligned with the road."""
    st = np.zeros(core.N_STATE)
    u = rng.uniform(-1.0, 1.0, 2)
    st[core.S_VX] = cfg.v0 + cfg.v0_jitter * u[0]
    st[core.S_EY] = cfg.e_ref + cfg.e_y0_jitter * u[1]
    return st


class RoadEnv(gym.Env):
    """
    ## Description
    A vehicle (nonlinear road-aligned bicycle model, thesis eq. 3.1-3.3, with aerodynamic side
    force and yaw moment) drives along a road with a known curvature profile, in a stochastic
    crosswind, among obstacles it detects with Gaussian position error. The task of the
    thesis "Stochastic Model Predictive Control for Trajectory Planning" (KTH/Scania 2020):
    follow the reference lane at the reference speed, avoid obstacles, stay on the road, drive
    comfortably.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: normalised [steering, acceleration]. Steering maps to
    ``delta_f = a0 * delta_max``; acceleration to ``a1 * a_max`` for a1 >= 0 and
    ``a1 * |a_min|`` below. Out-of-range values are clipped; NaN/inf raise ``ValueError``.
    The actuators then apply the vehicle's steering-rate and jerk limits (eq. 3.9); the
    applied physical input is in ``info["delta"]``, ``info["a_x"]``.

    ## Observation Space
    ``Box(float32, (379,))`` in layout v1 (``-v1`` ids), ``(161,)`` in v0 (``-v0`` ids), see
    :mod:`smpc_gym.envs.layout`: ego state and last input, the 5 nearest detected obstacles
    (relative position, velocity, inflated semi-axes, detection std), the lateral-wind
    forecast, the reference and the road ahead. v1 gives the wind forecast, the e_y bounds and
    the curvature on one grid of 64 points 2.5 m apart (the whole planning horizon); v0 gives
    the forecast over 40 control steps, the bounds at the ego and the curvature 20 x 5 m ahead.
    Nothing else of the simulator is exposed.

    ## Transition Dynamics
    RK4 with ``n_substeps`` sub-steps per control step ``dt`` (default 5 x 0.01 s), input and
    wind held over the step. Wind: mean profile along s + OU turbulence (``smpc_gym.wind``).

    ## Reward
    ``min(progress, 1) - w_ey ((e_y - e_ref)/lane)^2 - w_lat (a_y/3)^2 - w_jerk (jerk/10)^2
    - w_steer (delta_rate/0.5)^2``, minus ``crash_penalty`` on a terminal event
    (:class:`~smpc_gym.envs.config.RewardWeights`). ``info["cost"]`` is 1 when the step violates
    a constraint (collision, off road, or the CoG outside the e_y bounds of eq. 3.8).

    ## Starting State
    Reference lane centre (+- e_y0_jitter), speed v0 (+- v0_jitter), aligned, at rest laterally.
    Obstacle starts, wind sign, forecast errors and detection offsets are drawn from the seed.
    A stream may set the start (``episode_start``: NGSIM-v0's ego takes a recorded vehicle's
    place, lane, speed and reference speed); a replay's seed picks its episode (seed mod N).

    ## Episode End
    Termination on collision (true clearance < 0), off road, spin-out (|e_psi| > pi/2),
    stall (vx < 0.5 m/s) or a non-finite state; ``info["reason"]`` names it. A collision is
    attributed in ``info["collision_at_fault"]`` (:mod:`smpc_gym.envs.attribution`);
    collisions among the obstacles themselves (``info["traffic_collisions"]``) end nothing.
    Truncation by the registered ``max_episode_steps``, or where the stream's source ends
    (``horizon``: a recording's end, ``info["recording_end"]``).

    ## Arguments
    ``gymnasium.make(id, render_mode=None, **overrides)`` with the fields of
    :class:`~smpc_gym.envs.config.ScenarioConfig` (``vehicle``, ``road``, ``wind``,
    ``obstacles``, ``detection``, ``dt``, ``n_substeps``, ``v_ref``, ``v0``, ...).

    ## Version History
    * v1: observation layout v1 (the road ahead: wind forecast by position, e_y bounds and
      curvature along the horizon); dynamics, rewards and episodes as in v0.
    * v0: initial release (observation layout v0).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(self, scenario: ScenarioConfig | None = None, render_mode: str | None = None,
                 obstacle_stream: ObstacleStream | None = None, **overrides: Any):
        base = scenario if scenario is not None else ScenarioConfig()
        self.config = base.replace(**overrides) if overrides else base
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not supported; allowed: "
                             f"{self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.stream = obstacle_stream or ScriptedStream(self.config.obstacles)
        self.layout: ObservationLayout = layout_named(CURRENT_LAYOUT)
        """The observation layout (:mod:`smpc_gym.envs.layout`): "v0" unless set by the env
        id's version (``-v1``: "v1") through :meth:`use_layout`."""
        self.use_layout(CURRENT_LAYOUT)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        cfg = self.config
        self._p = cfg.params.as_array()
        self._ks, self._kv = cfg.road.knots()
        self._wtab = cfg.wind.table()
        self._rtab = cfg.road.world_table()
        self._etab = cfg.road.edge_table()
        self._out = np.zeros(core.N_OUT)
        self._act = np.zeros(2)
        self._st = initial_state(cfg, np.random.default_rng(0))
        self._key = 0
        self._det_off = np.zeros((self.stream.max_obstacles, 2))
        self._cfg = np.zeros(1, core.CONSTANTS)
        self._wind: WindState | None = None
        self._plan: np.ndarray | None = None
        self._renderer = None
        self._frame = None
        self._terminated = False
        self.episode_count = 0
        """Resets so far (agents built on this env use it to notice a new episode)."""
        road = cfg.road
        self._centres = np.array([road.lane_center(i) for i in range(road.n_lanes)])
        self._ego_size = (float(cfg.params.length), float(cfg.params.width))

    def use_layout(self, name: str) -> RoadEnv:
        """Observe in layout ``name`` ("v0" or "v1") from the next reset on; returns the env.
        The registered ids call it: ``-v0`` ids observe in v0, ``-v1`` ids in v1."""
        self.layout = layout_named(name)
        lo, hi = self.layout.bounds()
        self._lo, self._hi = lo, hi
        self.observation_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32),
                                            dtype=np.float32)
        self._obs = np.zeros(self.layout.dim)
        return self

    # --- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: Gymnasium's ``reset``, returning ``(observation, info)``. The seed
        fixes everything random in the episode (wind, forecast errors, detection errors, the
        obstacle stream; on a replay id, episode ``seed mod N``); ``options`` may name an
        ``episode`` (replay ids). Unknown option keys are refused by name."""
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict, got {options!r}")
        unknown = sorted(set(options or {}) - {"episode"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: ['episode']")
        episode = (options or {}).get("episode")
        if episode is not None:
            if not hasattr(self.stream, "select"):
                raise ValueError("options['episode'] needs a recorded obstacle stream "
                                 "(smpc_gym/HighwayReplay-v0)")
            if isinstance(episode, (bool, np.bool_)) or not isinstance(episode, (int, np.integer)):
                raise ValueError(f"options['episode'] must be an integer episode index, got "
                                 f"{episode!r} ({type(episode).__name__})")
            self.stream.select(int(episode))
        elif seed is not None and hasattr(self.stream, "episode_for_seed"):
            self.stream.select(self.stream.episode_for_seed(int(seed)))
        rng = self.np_random
        cfg = self.config
        child = rng.integers(0, 2**63 - 1, size=3)
        self._wind = WindState.reset(cfg.wind, cfg.dt, np.random.default_rng(child[0]))
        self.stream.reset(np.random.default_rng(child[1]))
        det = cfg.detection
        self._det_off = np.random.default_rng(child[2]).standard_normal(
            (self.stream.max_obstacles, 2)) * (det.offset_std_s, det.offset_std_ey)
        self._key = int(rng.integers(0, 2**63 - 1))
        self._cfg = constants(cfg, self._wind)
        self._st = initial_state(cfg, rng)
        start = self.stream.episode_start()
        if start is not None:  # the ego replaces a recorded vehicle: its place, speed, lane
            self._st[core.S_S], self._st[core.S_EY], self._st[core.S_VX] = start[:3]
            self._cfg["v_ref"] = start[3]
            self._cfg["e_ref"] = cfg.road.lane_center(cfg.road.lane_of(start[1]))
        self._st[core.S_TURB] = self._wind.turbulence
        self.stream.advance(0.0, self._st[:6])
        self._plan = None
        self._terminated = False
        self.episode_count += 1
        fr = self.stream.frame(0.0)
        self._frame = fr
        clearance = core.observe(self._st, self._cfg, self._ks, self._kv, self._wtab, fr.pos,
                                 fr.vel, fr.heading, fr.half, fr.active, fr.sigma_rate,
                                 self._det_off, self._key, self._obs, self._lo, self._hi,
                                 self._rtab, self._etab, self.layout.code)
        info = {"clearance": float(clearance), "wind": float(core.true_lateral_wind(
            self._st, self._cfg, self._wtab)), "state": self._st[:6].copy(),
            "obstacles": fr.truth()}
        if self.render_mode == "human":
            self.render()
        return self._obs.astype(np.float32), info

    def step(self, action):
        """Advance one control step ``dt`` (s): Gymnasium's ``step``, returning ``(observation,
        reward, terminated, truncated, info)``. ``action`` is the normalised [steering,
        acceleration] command in [-1, 1]^2 (clipped; NaN or inf raises ``ValueError``);
        ``info`` holds the keys of docs/contract.md, section Info keys."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"{self.spec.id if self.spec else 'RoadEnv'}: action must have "
                             f"shape (2,), got {np.shape(action)}")
        if not (isfinite(a[0]) and isfinite(a[1])):
            raise ValueError(f"{self.spec.id if self.spec else 'RoadEnv'}: action must be "
                             f"finite, got {action!r}")
        if self._wind is None:
            raise RuntimeError("call reset() before step()")
        if self._terminated:
            raise RuntimeError(f"{self.spec.id if self.spec else 'RoadEnv'}: the episode has "
                               "terminated; call reset() before step()")
        t_next = self._st[core.S_T] + self.config.dt
        fr = self.stream.frame(t_next)
        self._frame = fr
        reason = core.env_step(self._st, a, self._cfg, self._p, self._ks, self._kv, self._wtab,
                               fr.pos, fr.vel, fr.heading, fr.half, fr.active, fr.sigma_rate,
                               self._det_off, self._key, self._obs, self._lo, self._hi,
                               self._out, self._rtab, self._etab, self.layout.code)
        self.stream.advance(t_next, self._st[:6])
        o = self._out.tolist()  # Python floats, converted in one call
        truth = fr.truth()
        collided = bool(o[core.R_COLLISION])
        info = {
            "cost": o[core.R_COST],
            "collision": collided,
            "collision_at_fault": collided and collision_at_fault(
                self._st, self._ego_size, truth, self._centres, self._rtab,
                fr.vel[fr.active]),
            "traffic_collisions": int(self.stream.traffic_collisions),
            "offroad": bool(o[core.R_OFFROAD]),
            "clearance": o[core.R_CLEARANCE],
            "wind": o[core.R_WIND],
            "delta": o[core.R_DELTA],
            "a_x": o[core.R_AX],
            "a_lat": o[core.R_ALAT],
            "jerk": o[core.R_JERK],
            "steer_rate": o[core.R_DRATE],
            "bound_violation": bool(o[core.R_BOUND]),
            "reason": core.REASONS[reason],
            "state": self._st[:6].copy(),
            "obstacles": truth,
        }
        if self.render_mode == "human":
            self.render()
        self._terminated = reason != 0
        horizon = self.stream.horizon
        # a Python bool (gymnasium's and SB3's checkers refuse numpy's np.bool_, which a
        # comparison of the float64 time gives)
        truncated = bool(reason == 0 and horizon is not None and t_next >= horizon - 1e-9)
        if truncated:
            info["recording_end"] = True
        return (self._obs.astype(np.float32), o[core.R_REWARD], reason != 0, truncated, info)

    def render(self):
        """The top-down view of the road around the ego (an RGB array for ``"rgb_array"``, a
        window for ``"human"``): road, obstacles, the ego and, when an agent passed it, its
        plan with the sigma band."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; set render_mode="
                            "'rgb_array' or 'human' in gymnasium.make")
            return None
        from .render import TopDownRenderer

        if self._renderer is None:
            self._renderer = TopDownRenderer(self.config, human=self.render_mode == "human",
                                             ego_color=getattr(self, "ego_color", "tab:blue"))
        return self._renderer.draw(self._st, self._frame, self._cfg, self._wtab, self._plan)

    def close(self):
        """Release the renderer and the obstacle stream (a live highway-env simulation)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.stream.close()

    # --- extras ----------------------------------------------------------------------------
    def show_plan(self, plan: np.ndarray | None) -> None:
        """Give the renderer an agent's planned trajectory: (T, >= 2) rows (s, e_y[, std of
        e_y]); a third column is drawn as a band."""
        self._plan = None if plan is None else np.asarray(plan, dtype=float).copy()

    @property
    def e_ref(self) -> float:
        """e_y of this episode's reference lane centre (m): the scenario's, or that of the lane
        the ego starts in where the stream sets the start (a replaced recorded vehicle)."""
        return float(self._cfg["e_ref"][0]) if self._wind is not None else self.config.e_ref

    @property
    def obstacle_frame(self):
        """The true obstacle frame of the present step (an ObstacleFrame): for the benchmark's
        figures and videos, not for agents."""
        return self._frame

    @property
    def wind_state(self) -> WindState | None:
        """This episode's wind draw (sign, forecast errors, turbulence now): for analysis and
        the calibration study's generative model, not for agents). Its ``turbulence`` is the
        present step's, the value the plant applies next and the forecast decays from."""
        if self._wind is not None and self._st is not None:
            self._wind.turbulence = float(self._st[core.S_TURB])  # the core advances it
        return self._wind

    @property
    def state(self) -> np.ndarray:
        """Current true plant state [vx, vy, r, e_psi, e_y, s] (for analysis, not for agents)."""
        return self._st[:6].copy()
