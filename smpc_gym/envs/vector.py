"""Batched vector env for Monte Carlo sweeps: N sub-envs advanced by one parallel compiled
loop (the same per-env kernel as :class:`RoadEnv`). Scripted obstacle streams only."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..obstacles.streams import ScriptedStream
from ..wind import WindState
from . import core
from .attribution import collision_at_fault
from .config import ScenarioConfig
from .layout import OBS_DIM, observation_bounds
from .road_env import constants, initial_state


class RoadVectorEnv(VectorEnv):
    """``num_envs`` copies of a scenario; autoreset NEXT_STEP (Gymnasium's default): the step
    after an episode ends returns the reset observation with reward 0.

    ``infos`` has the keys of :class:`RoadEnv`'s ``info`` (step: ``cost``, ``collision``,
    ``collision_at_fault``, ``traffic_collisions`` (0: scripted obstacles never collide),
    ``offroad``, ``clearance``, ``wind``, ``delta``, ``a_x``, ``a_lat``, ``jerk``,
    ``steer_rate``, ``bound_violation``, ``reason``, ``state``; reset: ``clearance``, ``wind``,
    ``state``), each an array over the sub-envs of the single env's type (float64, bool,
    ``reason`` as strings; ``state`` (N, 6)). ``reset(seed=s)`` seeds sub-env i with s + i.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, scenario: ScenarioConfig | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 **overrides: Any):
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use RoadEnv for render_mode")
        base = scenario if scenario is not None else ScenarioConfig()
        self.config = base.replace(**overrides) if overrides else base
        self.num_envs = n = int(num_envs)
        self.max_episode_steps = max_episode_steps
        lo, hi = observation_bounds()
        self._lo, self._hi = lo, hi
        self.single_observation_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        cfg = self.config
        self._streams = [ScriptedStream(cfg.obstacles) for _ in range(n)]
        m = self._streams[0].max_obstacles
        w = self._streams[0].table.shape[1]
        self._p = cfg.params.as_array()
        self._ks, self._kv = cfg.road.knots()
        self._wtab = cfg.wind.table()
        self._rtab = cfg.road.world_table()
        self._etab = cfg.road.edge_table()
        self._centres = np.array([cfg.road.lane_center(i) for i in range(cfg.road.n_lanes)])
        self._ego_size = (float(cfg.params.length), float(cfg.params.width))
        self._st = np.zeros((n, core.N_STATE))
        self._cfg = np.zeros((n, core.N_CFG))
        self._tables = np.zeros((n, m, w, 3))
        self._nwp = np.ones((n, m), dtype=np.int64)
        fr0 = self._streams[0].frame(0.0)
        self._half = np.tile(fr0.half, (n, 1, 1))
        self._active = np.tile(fr0.active, (n, 1))
        self._det = np.zeros((n, m, 2))
        self._keys = np.zeros(n, dtype=np.uint64)
        self._obs = np.zeros((n, OBS_DIM))
        self._out = np.zeros((n, core.N_OUT))
        self._rngs = [np.random.default_rng(i) for i in range(n)]
        self._needs_reset = np.zeros(n, dtype=bool)
        self._steps = np.zeros(n, dtype=np.int64)
        self._clearance0 = np.zeros(n)
        self._was_reset = False

    def _reset_one(self, i: int, seed: int | None) -> None:
        if seed is not None:
            self._rngs[i] = np.random.default_rng(seed)
        rng, cfg = self._rngs[i], self.config
        child = rng.integers(0, 2**63 - 1, size=3)
        wind = WindState.reset(cfg.wind, cfg.dt, np.random.default_rng(child[0]))
        stream = self._streams[i]
        stream.reset(np.random.default_rng(child[1]))
        self._tables[i] = stream.table
        self._nwp[i] = stream.n_wp
        det = cfg.detection
        self._det[i] = np.random.default_rng(child[2]).standard_normal(self._det[i].shape) * (
            det.offset_std_s, det.offset_std_ey)
        self._keys[i] = np.uint64(rng.integers(0, 2**63 - 1))
        self._cfg[i] = constants(cfg, wind)
        self._st[i] = initial_state(cfg, rng)
        self._st[i, core.S_TURB] = wind.turbulence
        self._steps[i] = 0
        self._clearance0[i] = core.vector_observe_one(
            self._st[i], self._cfg[i], self._ks, self._kv, self._wtab, self._tables[i],
            self._nwp[i], self._half[i], self._active[i], self._det[i], self._keys[i],
            self._obs[i], self._lo, self._hi, self._rtab, self._etab)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        seeds = seed if isinstance(seed, (list, tuple)) else (
            [None] * self.num_envs if seed is None else [seed + i for i in range(self.num_envs)])
        for i in range(self.num_envs):
            self._reset_one(i, seeds[i])
        self._needs_reset[:] = False
        self._was_reset = True
        wind = np.array([core.true_lateral_wind(self._st[i], self._cfg[i], self._wtab)
                         for i in range(self.num_envs)])
        infos = {"clearance": self._clearance0.copy(), "wind": wind, "state": self.states,
                 "obstacles": self.obstacle_truth()}
        return self._obs.astype(np.float32), infos

    def step(self, actions):
        if not self._was_reset:
            raise RuntimeError("RoadVectorEnv: call reset() before step()")
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
            raise ValueError(f"RoadVectorEnv: actions of sub-envs {bad.tolist()} are not "
                             "finite")
        resetting = np.flatnonzero(self._needs_reset)
        core.vector_step(self._st, a, self._cfg, self._p, self._ks, self._kv, self._wtab,
                         self._tables, self._nwp, self._half, self._active, self._det,
                         self._keys, self._obs, self._lo, self._hi, self._out, self._rtab,
                         self._etab)
        self._steps += 1
        o = self._out
        rewards = o[:, core.R_REWARD].copy()
        terminated = o[:, core.R_REASON] != 0
        truncated = (np.zeros(self.num_envs, dtype=bool) if self.max_episode_steps is None
                     else self._steps >= self.max_episode_steps) & ~terminated
        for i in resetting:  # NEXT_STEP autoreset: this step only resets
            self._reset_one(i, None)
        rewards[resetting] = 0.0
        terminated[resetting] = False
        truncated[resetting] = False
        self._needs_reset = terminated | truncated
        truth = self.obstacle_truth()
        collided = o[:, core.R_COLLISION] > 0
        at_fault = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(collided):  # rare: attribution in Python
            at_fault[i] = collision_at_fault(self._st[i], self._ego_size, truth[i],
                                             self._centres, self._rtab)
        infos = {
            "cost": o[:, core.R_COST].copy(), "collision": collided,
            "collision_at_fault": at_fault,
            "traffic_collisions": np.zeros(self.num_envs, dtype=np.int64),
            "offroad": o[:, core.R_OFFROAD] > 0, "clearance": o[:, core.R_CLEARANCE].copy(),
            "wind": o[:, core.R_WIND].copy(), "delta": o[:, core.R_DELTA].copy(),
            "a_x": o[:, core.R_AX].copy(), "a_lat": o[:, core.R_ALAT].copy(),
            "jerk": o[:, core.R_JERK].copy(), "steer_rate": o[:, core.R_DRATE].copy(),
            "bound_violation": o[:, core.R_BOUND] > 0,
            "reason": np.asarray(core.REASONS)[o[:, core.R_REASON].astype(np.int64)],
            "state": self.states,
            "obstacles": truth,
        }
        return self._obs.astype(np.float32), rewards, terminated, truncated, infos

    def obstacle_truth(self) -> np.ndarray:
        """(N, M, 5) true s, e_y, heading, length, width of each sub-env's obstacles (all
        scripted obstacles are present all the time), as the single env's info["obstacles"]."""
        m = self._half.shape[1]
        return core.vector_obstacle_truth(self._st, self._tables, self._nwp, self._half,
                                          np.zeros((self.num_envs, m, 5)))

    @property
    def states(self) -> np.ndarray:
        """True plant states of all sub-envs (N, 6)."""
        return self._st[:, :6].copy()
