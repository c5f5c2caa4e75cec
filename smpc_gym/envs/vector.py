"""Batched vector env for Monte Carlo sweeps and RL: N sub-envs advanced by one compiled loop
(the same per-env kernel as :class:`RoadEnv`), autoresets and float32 observations included,
on 1 thread or numba's threads as measured (:mod:`.threads`). Scripted obstacle streams only."""

from __future__ import annotations

import time
from typing import Any

import numba
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..obstacles.streams import ScriptedStream
from ..wind import WindState
from . import core, vector_core
from .attribution import collision_at_fault
from .config import ScenarioConfig
from .layout import CURRENT_LAYOUT, layout_named
from .road_env import constants, initial_state
from .threads import ThreadChoice


class RoadVectorEnv(VectorEnv):
    """``num_envs`` copies of a scenario; autoreset NEXT_STEP (Gymnasium's default): the step
    after an episode ends returns the reset observation with reward 0.

    ``infos`` has the keys of :class:`RoadEnv`'s ``info`` (step: ``cost``, ``collision``,
    ``collision_at_fault``, ``traffic_collisions`` (0: scripted obstacles never collide),
    ``offroad``, ``clearance``, ``wind``, ``delta``, ``a_x``, ``a_lat``, ``jerk``,
    ``steer_rate``, ``bound_violation``, ``reason``, ``state``; reset: ``clearance``, ``wind``,
    ``state``), each an array over the sub-envs of the single env's type (float64, bool,
    ``reason`` as strings; ``state`` (N, 6)). ``reset(seed=s)`` seeds sub-env i with s + i;
    sub-env i then runs the episodes a :class:`RoadEnv` reset once with seed s + i runs (each
    next episode is drawn from the sub-env's generator as the single env draws it, and started
    inside the compiled loop). The arrays returned by a step are new ones (no buffer is reused).

    ``num_threads``: None chooses per step between the serial loop and numba's threads by
    measured step time (:class:`~smpc_gym.envs.threads.ThreadChoice`; always serial below 64
    sub-envs); an integer fixes it (1 = serial). Results do not depend on it.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, scenario: ScenarioConfig | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 num_threads: int | None = None, observation_layout: str = CURRENT_LAYOUT,
                 **overrides: Any):
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use RoadEnv for render_mode")
        base = scenario if scenario is not None else ScenarioConfig()
        self.config = base.replace(**overrides) if overrides else base
        self.num_envs = n = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.threads = ThreadChoice(n, num_threads)
        self.layout = layout_named(observation_layout)
        """The observation layout (:mod:`smpc_gym.envs.layout`) of every sub-env."""
        lo, hi = self.layout.bounds()
        self._lo, self._hi = lo, hi
        self.single_observation_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        cfg = self.config
        self._stream = ScriptedStream(cfg.obstacles)  # draws every sub-env's obstacle starts
        m = self._stream.max_obstacles
        w = self._stream.table.shape[1]
        self._p = cfg.params.as_array()
        self._ks, self._kv = cfg.road.knots()
        self._wtab = cfg.wind.table()
        self._rtab = cfg.road.world_table()
        self._etab = cfg.road.edge_table()
        self._centres = np.array([cfg.road.lane_center(i) for i in range(cfg.road.n_lanes)])
        self._ego_size = (float(cfg.params.length), float(cfg.params.width))
        self._rate = np.zeros(m)  # scripted obstacles: no growth of the position std
        self._base_cfg = constants(cfg, WindState(spec=cfg.wind, dt=cfg.dt))
        fr0 = self._stream.frame(0.0)
        self._live = vector_core.Episodes(
            state=np.zeros((n, core.N_STATE)), cfg=np.repeat(self._base_cfg, n),
            tables=np.zeros((n, m, w, 3)), n_wp=np.ones((n, m), dtype=np.int64),
            half=np.tile(fr0.half, (n, 1, 1)), active=np.tile(fr0.active, (n, 1)),
            det_off=np.zeros((n, m, 2)), keys=np.zeros(n, dtype=np.uint64),
            steps=np.zeros(n, dtype=np.int64))
        self._st = self._live.state  # the plant states (``states``)
        # the next episode of each sub-env, drawn ahead
        self._pending = vector_core.Pending(
            state=np.zeros((n, core.N_STATE)), wind=np.zeros((n, vector_core.N_WIND)),
            tables=np.zeros((n, m, w, 3)), n_wp=np.ones((n, m), dtype=np.int64),
            det_off=np.zeros((n, m, 2)), keys=np.zeros(n, dtype=np.uint64))
        # scratch of the compiled loop
        self._frame = vector_core.Frame(pos=np.zeros((n, m, 2)), vel=np.zeros((n, m, 2)),
                                        head=np.zeros((n, m)),
                                        obs64=np.zeros((n, self.layout.dim)))
        self._truth = np.zeros((n, m, 5))
        self._rngs = [np.random.default_rng(i) for i in range(n)]
        self._needs_reset = np.zeros(n, dtype=bool)
        self._was_reset = False

    def _draw(self, i: int) -> None:
        """Draw sub-env i's next episode from its generator, in RoadEnv.reset's order."""
        rng, cfg = self._rngs[i], self.config
        child = rng.integers(0, 2**63 - 1, size=3)
        wind = WindState.reset(cfg.wind, cfg.dt, np.random.default_rng(child[0]))
        self._stream.reset(np.random.default_rng(child[1]))
        nxt = self._pending
        nxt.tables[i] = self._stream.table
        nxt.n_wp[i] = self._stream.n_wp
        det = cfg.detection
        nxt.det_off[i] = np.random.default_rng(child[2]).standard_normal(
            nxt.det_off[i].shape) * (det.offset_std_s, det.offset_std_ey)
        nxt.keys[i] = np.uint64(rng.integers(0, 2**63 - 1))
        nxt.state[i] = initial_state(cfg, rng)
        nxt.state[i, core.S_TURB] = wind.turbulence
        nxt.wind[i] = wind.sign, wind.bias, wind.shift, wind.trend

    def _world(self) -> vector_core.World:
        """The loop's shared read-only inputs (rebuilt only when ``max_episode_steps``
        changes)."""
        max_steps = -1 if self.max_episode_steps is None else int(self.max_episode_steps)
        world = getattr(self, "_world_now", None)
        if world is None or world.max_steps != max_steps:
            world = self._world_now = vector_core.World(
                params=self._p, knots_s=self._ks, knots_kappa=self._kv, wind_table=self._wtab,
                world_table=self._rtab, edge_table=self._etab, obs_low=self._lo,
                obs_high=self._hi, layout=self.layout.code, base_cfg=self._base_cfg,
                max_steps=max_steps, obstacle_rate=self._rate)
        return world

    def _run(self, actions: np.ndarray, start: np.ndarray):
        """One pass of the compiled loop; fresh output arrays."""
        n, m = self.num_envs, self._live.half.shape[1]
        res = vector_core.Outputs(obs=np.empty((n, self.layout.dim), dtype=np.float32),
                                  out=np.empty((n, core.N_OUT)),
                                  flags=np.empty((n, vector_core.N_FLAGS), dtype=bool),
                                  truth=np.empty((n, m, 5)))
        world = self._world()
        k = self.threads.next()
        if k == 1:
            loop = vector_core.vector_step_serial
        else:
            numba.set_num_threads(k)
            loop = vector_core.vector_step_parallel
        t0 = time.perf_counter()
        loop(world, self._live, self._pending, self._frame, res, actions, start)
        self.threads.record(k, time.perf_counter() - t0)
        self._truth = res.truth
        for i in np.flatnonzero(start):
            self._draw(i)
        return res.obs, res.out, res.flags, res.truth

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Reset every sub-env: sub-env ``i`` gets ``seed + i`` (or ``seed[i]`` for a list), so
        it plays the episodes of a single env reset with that seed. Returns the batched
        ``(observations, infos)``."""
        seeds = seed if isinstance(seed, (list, tuple)) else (
            [None] * self.num_envs if seed is None else [seed + i for i in range(self.num_envs)])
        if len(seeds) != self.num_envs:
            raise ValueError(f"reset(seed=...) needs one seed per sub-env ({self.num_envs}), "
                             f"got {len(seeds)}")
        for i in range(self.num_envs):
            if seeds[i] is not None:
                self._rngs[i] = np.random.default_rng(seeds[i])
            if seeds[i] is not None or not self._was_reset:
                self._draw(i)  # else the episode drawn ahead is the next one
        obs, out, _, truth = self._run(np.zeros((self.num_envs, 2)),
                                       np.ones(self.num_envs, dtype=bool))
        self._needs_reset[:] = False
        self._was_reset = True
        infos = {"clearance": out[:, core.R_CLEARANCE], "wind": out[:, core.R_WIND],
                 "state": self.states, "obstacles": truth}
        return obs, infos

    def step(self, actions):
        """Step every sub-env with its row of ``actions`` (N, 2), normalised commands in
        [-1, 1]; finished sub-envs reset themselves (autoreset, the next episode drawn from
        their own generator). Returns batched ``(observations, rewards, terminated,
        truncated, infos)``, ``infos`` with the single env's keys as arrays over the sub-envs."""
        if not self._was_reset:
            raise RuntimeError("RoadVectorEnv: call reset() before step()")
        a = np.ascontiguousarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
            raise ValueError(f"RoadVectorEnv: actions of sub-envs {bad.tolist()} are not "
                             "finite")
        o_obs, o, flags, truth = self._run(a, self._needs_reset)
        terminated = flags[:, vector_core.F_TERMINATED]
        truncated = flags[:, vector_core.F_TRUNCATED]
        self._needs_reset = terminated | truncated
        collided = o[:, core.R_COLLISION] > 0
        at_fault = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(collided):  # rare: attribution in Python
            at_fault[i] = collision_at_fault(self._st[i], self._ego_size, truth[i],
                                             self._centres, self._rtab, self._frame.vel[i])
        infos = {
            "cost": o[:, core.R_COST], "collision": collided,
            "collision_at_fault": at_fault,
            "traffic_collisions": np.zeros(self.num_envs, dtype=np.int64),
            "offroad": o[:, core.R_OFFROAD] > 0, "clearance": o[:, core.R_CLEARANCE],
            "wind": o[:, core.R_WIND], "delta": o[:, core.R_DELTA],
            "a_x": o[:, core.R_AX], "a_lat": o[:, core.R_ALAT],
            "jerk": o[:, core.R_JERK], "steer_rate": o[:, core.R_DRATE],
            "bound_violation": o[:, core.R_BOUND] > 0,
            "reason": _REASONS[o[:, core.R_REASON].astype(np.int64)],
            "state": self.states,
            "obstacles": truth,
        }
        return o_obs, o[:, core.R_REWARD], terminated, truncated, infos

    def obstacle_truth(self) -> np.ndarray:
        """(N, M, 5) true s, e_y, heading, length, width of each sub-env's obstacles (all
        scripted obstacles are present all the time), as the single env's info["obstacles"]."""
        return self._truth.copy()

    @property
    def states(self) -> np.ndarray:
        """True plant states of all sub-envs (N, 6)."""
        return self._st[:, :6].copy()


_REASONS = np.asarray(core.REASONS)
