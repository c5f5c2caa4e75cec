"""Gymnasium wrappers over the road envs for learning agents.

:class:`InputRateAction` re-parameterises the action as the *rate* of the inputs. The env's
action is the commanded input (delta_f, a_x) normalised to [-1, 1], which the actuator then
rate-limits (eq. 3.9): only commands within one step's rate of the last input (for the car
+-0.075 in normalised steering units, +-0.125 in throttle and +-0.042 in braking units) change
anything, so the
return is flat in the action almost everywhere and an off-policy actor (SAC), which climbs
dQ/da, gets no gradient there and learns bang-bang steering. With the wrapper, the action is
the fraction of the rate limit, so every action is reachable in one step and the plant, the
reachable inputs and the reward are unchanged. The conversion is a pure function of the
observation (the last applied input is in it), so a trained agent applies it outside the
wrapper too (:class:`~smpc_gym.agents.rl.RLAgent`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from .actuators import inputs_to_commands
from .config import config_of
from .layout import EGO

DELTA_OBS, AX_OBS = EGO.start + 5, EGO.start + 6
"""Observation indices of the last applied delta_f (rad) and a_x (m/s^2)."""


@dataclass(frozen=True)
class InputRates:
    """The actuator limits that map a rate action to the env's normalised command."""

    delta_max: float
    """Steering limit (rad)."""
    delta_rate_max: float
    """Steering rate limit (rad/s)."""
    a_min: float
    """Braking limit (m/s^2, negative)."""
    a_max: float
    """Acceleration limit (m/s^2)."""
    a_rate_max: float
    """Longitudinal jerk limit (m/s^3)."""
    dt: float
    """Control step (s)."""

    @classmethod
    def of_env(cls, env: Any) -> InputRates:
        """The limits of a road env, a VecEnv of them or a ScenarioConfig (its vehicle and
        control step)."""
        cfg = config_of(env)
        p = cfg.params
        if p.delta_max > 1.0 or p.a_max > 10.0 or p.a_min < -10.0:
            raise ValueError(f"input rates need the inputs inside the observation's bounds "
                             f"(|delta_f| <= 1 rad, |a_x| <= 10 m/s^2); this vehicle has "
                             f"delta_max {p.delta_max}, a_min {p.a_min}, a_max {p.a_max}")
        return cls(float(p.delta_max), float(p.delta_rate_max), float(p.a_min),
                   float(p.a_max), float(p.a_rate_max), float(cfg.dt))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> InputRates:
        """Inverse of :meth:`as_dict` (checkpoint metadata); names a missing or extra key."""
        want = set(cls.__dataclass_fields__)
        if set(d) != want:
            raise ValueError(f"input rates need the keys {sorted(want)}, got {sorted(d)}")
        return cls(**{k: float(v) for k, v in d.items()})

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def rate_to_command(obs: np.ndarray, rate_action: np.ndarray, rates: InputRates) -> np.ndarray:
    """The env action (normalised command in [-1, 1]) that moves the last applied input (read
    from ``obs``) by ``rate_action`` x the rate limit x dt, clipped to the input limits; single
    or batched (..., 2)."""
    obs = np.asarray(obs, dtype=np.float64)
    a = np.clip(np.asarray(rate_action, dtype=np.float64), -1.0, 1.0)
    delta = obs[..., DELTA_OBS] + a[..., 0] * rates.delta_rate_max * rates.dt
    ax = obs[..., AX_OBS] + a[..., 1] * rates.a_rate_max * rates.dt
    # inputs_to_commands clips the command to [-1, 1], i.e. the input to its limits
    return inputs_to_commands(np.stack([delta, ax], axis=-1), rates)


class InputRateAction(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """``InputRateAction(env)``: the action is the rate of (delta_f, a_x) as a fraction of the
    actuator's rate limits, in [-1, 1]^2 (0 holds the last input, to float32 rounding). For
    rl-zoo: ``env_wrapper: smpc_gym.envs.wrappers.InputRateAction``. The observation's input
    bounds (|delta_f| <= 1 rad, |a_x| <= 10 m/s^2) hold every vehicle preset; a custom vehicle
    beyond them is refused."""

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        self.rates = InputRates.of_env(env)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("InputRateAction: call reset() before step()")
        obs, r, term, trunc, info = self.env.step(rate_to_command(self._obs, action, self.rates))
        self._obs = obs
        return obs, r, term, trunc, info
