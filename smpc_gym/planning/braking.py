"""The end of the fallback chain: a plan for a step whose QP has no solution at all."""

from __future__ import annotations

import time

import numpy as np

from ..vehicle.dynamics import EY, NU, VX, S
from ..vehicle.params import VehicleParams
from .settings import Plan, PlannerInput


def braking_plan(inp: PlannerInput, failed: Plan, gain: np.ndarray, params: VehicleParams,
                 dt: float, t0: float) -> Plan:
    """``failed`` (the plan whose solve failed) turned into the braking plan, status "brake":
    a_x falls from the last applied input at the jerk limit (``a_rate_max``) to ``a_min``,
    and delta_f is the LQR lane keeper's (``gain``, (2, 6)) toward the reference line, or
    ``inp.ey_brake`` when given, clipped to ``delta_max`` and held (holding the steering angle
    of the moment while braking would drive a circle off the road). The states are the
    braking profile along the present lateral state (a prediction for plotting, not a
    rollout) over the horizon of ``failed.inputs`` (T, 2); ``dt``: the control step (s);
    ``t0``: the step's start (``time.perf_counter``) for ``solve_time``."""
    T = failed.inputs.shape[0]
    U = np.zeros((T, NU))
    dx = np.array(inp.x0, dtype=float)
    dx[VX], dx[S] = 0.0, 0.0
    dx[EY] -= inp.ey_ref if inp.ey_brake is None else inp.ey_brake
    U[:, 0] = float(np.clip((gain @ dx)[0], -params.delta_max, params.delta_max))
    a = inp.u_prev[1] - params.a_rate_max * dt * (np.arange(T) + 1)
    U[:, 1] = np.maximum(a, params.a_min)
    X = np.repeat(np.asarray(inp.x0, dtype=float)[None], T + 1, axis=0)
    v = np.maximum(inp.x0[VX] + np.cumsum(np.r_[0.0, U[:, 1]]) * dt, 0.0)
    X[:, VX] = v
    X[:, S] = np.cumsum(np.r_[0.0, v[:-1]]) * dt
    failed.states, failed.inputs, failed.status = X, U, "brake"
    failed.solve_time = time.perf_counter() - t0
    return failed
