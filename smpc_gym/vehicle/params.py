"""Vehicle parameter sets (docs/model.md, section Parameter sets) as frozen dataclasses.

Tyre cornering stiffnesses are PER TYRE (N/rad); the bicycle model carries the factor 2.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..options import refuse_unknown

G = 9.81  # m/s^2
RHO_AIR = 1.225  # kg/m^3

# Index of each field in the flat float64 array handed to the compiled kernels.
P_M, P_IZ, P_A, P_B, P_CF, P_CR, P_RHO, P_AREA, P_CYB, P_BSAT, P_XCP, P_VMIN = range(12)
N_PARAMS = 12


@dataclass(frozen=True)
class VehicleParams:
    """Road-aligned bicycle model parameters (SI units)."""

    name: str = "car"
    """Preset name, reported in observations' metadata and results."""
    m: float = 2050.0
    """Mass (kg)."""
    I_z: float = 3344.0
    """Yaw moment of inertia (kg m^2)."""
    a: float = 1.43
    """Distance CoG to front axle (m)."""
    b: float = 1.47
    """Distance CoG to rear axle (m)."""
    C_f: float = 80e3
    """Front cornering stiffness per tyre (N/rad)."""
    C_r: float = 80e3
    """Rear cornering stiffness per tyre (N/rad)."""
    length: float = 4.8
    """Body length (m), used to inflate obstacles."""
    width: float = 1.9
    """Body width (m), used for road bounds and obstacle inflation."""
    side_area: float = 2.2
    """Aerodynamic side area A (m^2)."""
    c_y_beta: float = 2.8
    """Side-force coefficient slope C_y,beta (1/rad)."""
    beta_sat: float = float(np.deg2rad(22.0))
    """Relative-wind angle beyond which C_y saturates (rad)."""
    x_cp: float = 0.0
    """Centre of pressure ahead of the CoG (m); 0 puts the wind force at the CoG."""
    rho: float = RHO_AIR
    """Air density (kg/m^3)."""
    vx_min: float = 1.0
    """Low-speed guard: slip angles use max(vx, vx_min) (m/s)."""
    delta_max: float = 0.4
    """Steering angle limit |delta_f| (rad)."""
    delta_rate_max: float = 0.6
    """Steering rate limit (rad/s)."""
    a_min: float = -6.0
    """Strongest braking (m/s^2, negative)."""
    a_max: float = 2.0
    """Strongest acceleration (m/s^2)."""
    a_rate_max: float = 5.0
    """Longitudinal jerk limit (m/s^3)."""
    tags: tuple[str, ...] = field(default=())
    """Free-form labels (e.g. "understeer")."""

    def __post_init__(self) -> None:
        for f in ("m", "I_z", "a", "b", "C_f", "C_r", "length", "width", "side_area", "rho",
                  "vx_min", "delta_max", "delta_rate_max", "a_max", "a_rate_max"):
            v = getattr(self, f)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"VehicleParams.{f} must be a finite positive number, got {v!r}")
        if not (np.isfinite(self.a_min) and self.a_min < 0):
            raise ValueError(f"VehicleParams.a_min must be negative (braking), got {self.a_min!r}")
        if self.c_y_beta < 0 or not 0 < self.beta_sat <= np.pi / 2:
            raise ValueError("VehicleParams.c_y_beta must be >= 0 and beta_sat in (0, pi/2]")

    @property
    def wheelbase(self) -> float:
        """L = a + b (m)."""
        return self.a + self.b

    @property
    def understeer_gradient(self) -> float:
        """K = (m/L)(b/(2C_f) - a/(2C_r)) (rad per m/s^2); > 0 understeer, < 0 oversteer."""
        return self.m / self.wheelbase * (self.b / (2 * self.C_f) - self.a / (2 * self.C_r))

    @property
    def neutral_steer_point(self) -> float:
        """d_n = (C_r b - C_f a)/(C_f + C_r): neutral-steer point BEHIND the CoG (m)."""
        return (self.C_r * self.b - self.C_f * self.a) / (self.C_f + self.C_r)

    @property
    def steering_characteristic(self) -> str:
        """"understeer", "neutral" or "oversteer" from the sign of K (|K| < 1e-5 is neutral)."""
        k = self.understeer_gradient
        return "neutral" if abs(k) < 1e-5 else ("understeer" if k > 0 else "oversteer")

    @property
    def critical_speed(self) -> float:
        """Speed above which an oversteering vehicle is unstable, sqrt(L/|K|) (m/s), else inf."""
        k = self.understeer_gradient
        return float(np.sqrt(self.wheelbase / -k)) if k < -1e-12 else float("inf")

    def steady_state_yaw_rate(self, vx: float, delta: float) -> float:
        """Textbook steady cornering yaw rate r = vx delta / (L + K vx^2) (rad/s)."""
        return vx * delta / (self.wheelbase + self.understeer_gradient * vx**2)

    def replace(self, **changes) -> VehicleParams:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def as_array(self) -> np.ndarray:
        """Flat float64 array in the P_* index order for the compiled kernels."""
        p = np.empty(N_PARAMS)
        p[P_M], p[P_IZ], p[P_A], p[P_B] = self.m, self.I_z, self.a, self.b
        p[P_CF], p[P_CR], p[P_RHO], p[P_AREA] = self.C_f, self.C_r, self.rho, self.side_area
        p[P_CYB], p[P_BSAT], p[P_XCP], p[P_VMIN] = (
            self.c_y_beta, self.beta_sat, self.x_cp, self.vx_min)
        return p


def with_neutral_steer_point(params: VehicleParams, d_n: float, tag: str) -> VehicleParams:
    """Redistribute C_f + C_r so that the neutral-steer point lies d_n behind the CoG.

    Solving (C_r b - C_f a) = d_n (C_f + C_r) with C_f + C_r fixed gives C_f = Cs (b - d_n)/L.
    (Load-proportional stiffness alone always gives neutral steer, so the variants change the
    front/rear stiffness ratio, as different tyres or cargo-dependent inflation would.)
    """
    cs = params.C_f + params.C_r
    c_f = cs * (params.b - d_n) / params.wheelbase
    return params.replace(name=f"{params.name}_{tag}", C_f=c_f, C_r=cs - c_f, tags=(tag,))


#: Passenger car of Gray, Gao et al. (ITSC 2013), as used by the thesis (docs/model.md, section
#: Parameter sets).
CAR = VehicleParams(tags=("understeer",))

#: Bus-like heavy rigid vehicle (illustrative; docs/model.md, section Parameter
#: sets): large side area.
BUS = VehicleParams(
    name="bus", m=15000.0, I_z=1.5e5, a=3.5, b=2.5, C_f=125e3, C_r=250e3, length=12.0,
    width=2.55, side_area=35.0, c_y_beta=3.0, delta_max=0.5, delta_rate_max=0.3, a_min=-4.0,
    a_max=1.2, a_rate_max=3.0, tags=("understeer",))


def _variants(base: VehicleParams, frac: float) -> dict[str, VehicleParams]:
    d = frac * base.wheelbase
    return {
        f"{base.name}_understeer": with_neutral_steer_point(base, +d, "understeer"),
        f"{base.name}_neutral": with_neutral_steer_point(base, 0.0, "neutral"),
        f"{base.name}_oversteer": with_neutral_steer_point(base, -d, "oversteer"),
    }


#: Every named preset. Variants put the neutral-steer point 6 % of the wheelbase behind
#: (understeer) or ahead of (oversteer) the CoG; the oversteer variants stay below their
#: critical speed of 43.0 m/s (car) and 35.3 m/s (bus).
VEHICLE_PRESETS: dict[str, VehicleParams] = {
    "car": CAR, "bus": BUS, **_variants(CAR, 0.06), **_variants(BUS, 0.06)}


def vehicle_preset(name: str | VehicleParams, **overrides) -> VehicleParams:
    """Look up a preset by name (or pass params through) and apply field overrides."""
    if isinstance(name, VehicleParams):
        base = name
    else:
        if name not in VEHICLE_PRESETS:
            raise ValueError(
                f"unknown vehicle {name!r}; allowed: {sorted(VEHICLE_PRESETS)}")
        base = VEHICLE_PRESETS[name]
    if overrides:
        refuse_unknown(VehicleParams, overrides, "vehicle field")
        base = base.replace(**overrides)
    return base
