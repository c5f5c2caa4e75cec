"""Vehicle: nonlinear bicycle plant, LPV/LTV linearisations, parameter sets, mismatch noise."""

from .dynamics import (
                       NU,
                       NX,
                       aero_side_force,
                       continuous_jacobian,
                       lpv_matrices,
                       ltv_matrices,
                       rk4_step,
                       rk4_step_batch,
                       vehicle_rhs,
                       wind_force_gain,
)
from .params import BUS, CAR, VEHICLE_PRESETS, VehicleParams, vehicle_preset

__all__ = [
    "BUS", "CAR", "NU", "NX", "VEHICLE_PRESETS", "VehicleParams", "aero_side_force",
    "continuous_jacobian", "lpv_matrices", "ltv_matrices", "rk4_step", "rk4_step_batch",
    "vehicle_preset", "vehicle_rhs", "wind_force_gain",
]
