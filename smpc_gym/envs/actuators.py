"""The env's actuator map in plain Python, for agents that speak physical inputs.

The env's action is the commanded input (delta_f, a_x) normalised to [-1, 1]: steering
``a0 * delta_max``, acceleration ``a1 * a_max`` for a1 >= 0 and ``-a1 * a_min`` (braking)
below, then rate-limited by the actuators (thesis eq. 3.9). :func:`smpc_gym.envs.core.env_step`
applies it inside the compiled step; these are its Python twins for the agents (the SMPC's
plan -> action, the safety filter's action -> input, the rate wrapper), pinned to the env by
``tests/test_safety_filter.py`` and ``tests/test_rate_action.py``. Scalar on purpose: they
sit on the agents' per-step path (a few microseconds, against tens for numpy's vector calls);
:func:`inputs_to_commands` is the vectorised form for batches.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class ActuatorLimits(Protocol):
    """What the map needs: a :class:`~smpc_gym.vehicle.params.VehicleParams` or
    :class:`~smpc_gym.envs.wrappers.InputRates`."""

    delta_max: float  # rad
    delta_rate_max: float  # rad/s
    a_min: float  # m/s^2, negative
    a_max: float  # m/s^2
    a_rate_max: float  # m/s^3


def input_to_command(u: np.ndarray, limits: ActuatorLimits) -> np.ndarray:
    """Physical input (delta_f [rad], a_x [m/s^2]) -> the env's normalised action, clipped to
    [-1, 1] (float32, shape (2,))."""
    a0 = float(u[0]) / limits.delta_max
    a1 = float(u[1]) / limits.a_max if u[1] >= 0 else float(u[1]) / -limits.a_min
    return np.array([min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)], dtype=np.float32)


def inputs_to_commands(u: np.ndarray, limits: ActuatorLimits) -> np.ndarray:
    """:func:`input_to_command` over a batch of inputs (..., 2) (float32, same shape)."""
    u = np.asarray(u, dtype=np.float64)
    ax = u[..., 1]
    c = np.stack([u[..., 0] / limits.delta_max,
                  np.where(ax >= 0.0, ax / limits.a_max, ax / -limits.a_min)], axis=-1)
    return np.clip(c, -1.0, 1.0).astype(np.float32)


def command_to_input(action: np.ndarray, limits: ActuatorLimits) -> np.ndarray:
    """The env's normalised action (clipped to [-1, 1]) -> the commanded input (delta_f [rad],
    a_x [m/s^2]), before the rate limits."""
    a0 = min(max(float(action[0]), -1.0), 1.0)
    a1 = min(max(float(action[1]), -1.0), 1.0)
    return np.array([a0 * limits.delta_max, a1 * limits.a_max if a1 >= 0 else -a1 * limits.a_min])


def actuate(action: np.ndarray, u_prev: np.ndarray, limits: ActuatorLimits,
            dt: float) -> np.ndarray:
    """The input the env applies for ``action`` after the previous input ``u_prev``: the
    command, moved from ``u_prev`` by at most one step's rate (eq. 3.9)."""
    rate = np.array([limits.delta_rate_max, limits.a_rate_max]) * dt
    return u_prev + np.clip(command_to_input(action, limits) - u_prev, -rate, rate)
