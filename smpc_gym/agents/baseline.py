"""Non-optimising reference: lane keeping by LQR state feedback on the LPV model (eq. 3.6)."""

from __future__ import annotations

import numpy as np

from ..envs.actuators import input_to_command
from ..envs.config import config_of
from ..envs.layout import EGO, road_info
from ..planning.uncertainty import lqr_gain
from ..vehicle.dynamics import lpv_matrices


class LaneKeepingAgent:
    """``u = K (x - x_ref)`` with K the discrete LQR gain at the current speed, plus the
    curvature feed-forward steering ``L kappa``. Ignores obstacles and wind forecasts."""

    def __init__(self, env, q=(1.0, 1.0, 1.0, 20.0, 2.0), r=(200.0, 1.0)):
        cfg = config_of(env)
        self.params, self.dt = cfg.params, cfg.dt
        self._p = self.params.as_array()
        self.Q = np.diag([*q, 1e-3])
        self.R = np.diag(r)
        self._gains: dict[int, np.ndarray] = {}

    def reset(self) -> None:
        """Stateless; present for the agent protocol."""

    def _gain(self, vx: float) -> np.ndarray:
        key = int(round(max(vx, 2.0)))
        if key not in self._gains:
            A, B, _ = lpv_matrices(np.array([float(key)]), np.zeros(1), self.dt, self._p)
            self._gains[key] = lqr_gain(A[0], B[0], self.Q, self.R)
        return self._gains[key]

    def _act(self, obs: np.ndarray) -> np.ndarray:
        ego = obs[EGO]
        _, _, ey_ref, v_ref, kappa = road_info(obs)
        x = np.array([ego[0], ego[1], ego[2], ego[3], ego[4], 0.0])
        xr = np.array([v_ref, 0.0, 0.0, 0.0, ey_ref, 0.0])
        u = self._gain(ego[0]) @ (x - xr)
        u[0] += self.params.wheelbase * kappa[0]
        u[1] = np.clip(u[1], self.params.a_min, self.params.a_max)
        u[0] = np.clip(u[0], -self.params.delta_max, self.params.delta_max)
        return input_to_command(u, self.params)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3 ``PolicyPredictor`` protocol."""
        obs = np.asarray(observation, dtype=float)
        if obs.ndim == 1:
            return self._act(obs), state
        return np.stack([self._act(o) for o in obs]), state
