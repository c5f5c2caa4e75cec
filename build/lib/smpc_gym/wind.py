"""Crosswind over the road (MODEL.md section 7, reconstructing thesis 3.3).

Lateral wind ``w_y(s, t) = mean profile(s) + turbulence(t)``, positive blowing toward +e_y.
The mean profile is a constant plus components along ``s``: 1-cos gusts, sharp edges (bridge
or tunnel exit) and zones. Turbulence is an Ornstein-Uhlenbeck / AR(1) process sampled at the
control step: ``w'_{k+1} = phi w'_k + sigma_u sqrt(1 - phi^2) eps_k``, ``phi = exp(-dt/T_c)``.

A :class:`WindForecast` is what an agent receives: mean and standard deviation of the lateral
wind along its horizon. It is honest about its error (bias, gust location error, turbulence
decay) but differs from the truth realised later.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import cos, exp, pi, sqrt

import numpy as np
from numba import njit

GUST, EDGE, ZONE = 0, 1, 2
_KINDS = {"gust": GUST, "edge": EDGE, "zone": ZONE}


@dataclass(frozen=True)
class WindComponent:
    """One feature of the mean profile along s.

    kind "gust": ``amplitude/2 (1 - cos(2 pi (s - s0)/length))`` for s in [s0, s0 + length].
    kind "edge": a sharp change by ``amplitude`` at s0, over a ramp of ``length`` (m): the
    exit of a tunnel or a cutting onto an exposed bridge.
    kind "zone": ``amplitude`` for s in [s0, s0 + length] with ramps of ``ramp`` at both ends.
    """

    kind: str
    """"gust", "edge" or "zone"."""
    s0: float
    """Start (m along the road)."""
    length: float
    """Gust length, edge ramp length or zone length (m), > 0."""
    amplitude: float
    """Peak change of the lateral wind (m/s, + toward +e_y)."""
    ramp: float = 5.0
    """Zone edge ramp (m); ignored by the other kinds."""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"wind component kind {self.kind!r} unknown; allowed: {list(_KINDS)}")
        for name in ("s0", "length", "amplitude", "ramp"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"wind component {name} must be finite, got {v!r}")
        if self.length <= 0 or self.ramp <= 0:
            raise ValueError(
                f"wind component length and ramp must be > 0, got {self.length}, {self.ramp}")

    def as_row(self) -> list[float]:
        return [float(_KINDS[self.kind]), self.s0, self.length, self.amplitude, self.ramp]


@dataclass(frozen=True)
class WindSpec:
    """Wind of a scenario: mean profile, turbulence and forecast quality."""

    mean: float = 0.0
    """Constant lateral wind (m/s, + toward +e_y)."""
    longitudinal: float = 0.0
    """Constant wind along the road (m/s, + blowing in the direction of travel)."""
    components: tuple[WindComponent, ...] = ()
    """Gusts, edges and zones added to ``mean``."""
    turbulence_std: float = 0.0
    """Stationary std sigma_u of the OU turbulence (m/s)."""
    turbulence_time: float = 2.0
    """Correlation time T_c of the turbulence (s)."""
    forecast_bias_std: float = 0.0
    """Std of the per-episode forecast bias (m/s)."""
    forecast_location_std: float = 0.0
    """Std of the per-episode error in where gusts and edges start (m)."""
    forecast_error_growth: float = 0.0
    """Extra forecast std per second of lead time (m/s per s)."""
    random_sign: bool = False
    """Flip the whole lateral profile with probability 1/2 per episode (wind from either side)."""

    def __post_init__(self) -> None:
        comps = tuple(c if isinstance(c, WindComponent) else _component_from(c)
                      for c in self.components)
        object.__setattr__(self, "components", comps)
        for name in ("mean", "longitudinal"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"wind.{name} must be finite, got {getattr(self, name)!r}")
        for name in ("turbulence_std", "forecast_bias_std", "forecast_location_std",
                     "forecast_error_growth"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"wind.{name} must be finite and >= 0, got {v!r}")
        if not (np.isfinite(self.turbulence_time) and self.turbulence_time > 0):
            raise ValueError(f"wind.turbulence_time must be > 0 s, got {self.turbulence_time!r}")

    def table(self) -> np.ndarray:
        """Components as an (n, 5) float array for :func:`mean_profile`."""
        rows = [c.as_row() for c in self.components]
        return np.array(rows, dtype=float).reshape(len(rows), 5)


def _component_from(obj) -> WindComponent:
    if isinstance(obj, dict):
        try:
            return WindComponent(**obj)
        except TypeError as e:
            raise ValueError(
                f"malformed wind component {obj!r}: {e}; fields are kind, s0, length, amplitude,"
                " ramp") from None
    raise ValueError(f"malformed wind component {obj!r}: expected a dict or WindComponent")


@njit(cache=True)
def _ramp(x):
    return 0.0 if x <= 0.0 else (1.0 if x >= 1.0 else x)


@njit(cache=True)
def mean_profile(s, base, table, shift):
    """Mean lateral wind at road position ``s`` (m/s); ``shift`` moves all features by that many
    metres (used for forecast location error)."""
    w = base
    for i in range(table.shape[0]):
        kind, s0, length, amp, ramp = table[i, 0], table[i, 1] + shift, table[i, 2], table[i, 3], \
            table[i, 4]
        if kind == 0:
            if s0 <= s <= s0 + length:
                w += 0.5 * amp * (1.0 - cos(2.0 * pi * (s - s0) / length))
        elif kind == 1:
            w += amp * _ramp((s - s0) / length)
        else:
            w += amp * min(_ramp((s - s0) / ramp), _ramp((s0 + length - s) / ramp))
    return w


@njit(cache=True)
def forecast_along(out_mean, out_std, s, vx, dt, base, table, sign, bias, shift, turb, phi,
                   sigma_u, bias_std, growth):
    """Fill the forecast of the lateral wind at the next H control steps (H = len(out_mean)):
    the ego is assumed to keep its speed, s_j = s + vx t_j, t_j = (j+1) dt.

    mean_j = sign * profile(s_j; features shifted) + bias + phi^(j+1) * turbulence now,
    std_j = sqrt(bias_std^2 + sigma_u^2 (1 - phi^(2(j+1))) + (growth t_j)^2).
    """
    q = 1.0
    for j in range(out_mean.shape[0]):
        t = (j + 1) * dt
        q *= phi
        out_mean[j] = sign * mean_profile(s + vx * t, base, table, shift) + bias + q * turb
        out_std[j] = sqrt(bias_std * bias_std + sigma_u * sigma_u * (1.0 - q * q)
                          + (growth * t) ** 2)


@dataclass
class WindState:
    """Per-episode draw of a :class:`WindSpec` (mutable: the turbulence evolves)."""

    spec: WindSpec
    dt: float
    sign: float = 1.0
    bias: float = 0.0
    shift: float = 0.0
    turbulence: float = 0.0
    table: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))

    @classmethod
    def reset(cls, spec: WindSpec, dt: float, rng: np.random.Generator) -> WindState:
        """Draw the episode's sign, forecast errors and initial turbulence (stationary)."""
        u = rng.standard_normal(3)
        sign = -1.0 if (spec.random_sign and rng.random() < 0.5) else 1.0
        return cls(spec=spec, dt=dt, sign=sign, bias=spec.forecast_bias_std * u[0],
                   shift=spec.forecast_location_std * u[1],
                   turbulence=spec.turbulence_std * u[2], table=spec.table())

    @property
    def phi(self) -> float:
        """AR(1) coefficient exp(-dt/T_c)."""
        return exp(-self.dt / self.spec.turbulence_time)

    def lateral(self, s: float) -> float:
        """True lateral wind at s now (m/s)."""
        return self.sign * mean_profile(s, self.spec.mean, self.table, 0.0) + self.turbulence

    def advance(self, eps: float) -> None:
        """One AR(1) step of the turbulence with a standard normal draw ``eps``."""
        phi = self.phi
        self.turbulence = phi * self.turbulence + self.spec.turbulence_std * sqrt(
            1 - phi * phi) * eps

    def forecast(self, s: float, vx: float, horizon: int) -> WindForecast:
        """The forecast an agent receives for the next ``horizon`` control steps."""
        m, sd = np.empty(horizon), np.empty(horizon)
        sp = self.spec
        forecast_along(m, sd, s, vx, self.dt, sp.mean, self.table, self.sign, self.bias,
                       self.shift, self.turbulence, self.phi, sp.turbulence_std,
                       sp.forecast_bias_std, sp.forecast_error_growth)
        return WindForecast(mean=m, std=sd, dt=self.dt)


@dataclass(frozen=True)
class WindForecast:
    """Lateral-wind forecast along a horizon: ``mean[j]``, ``std[j]`` at t = (j+1) dt (m/s)."""

    mean: np.ndarray
    std: np.ndarray
    dt: float

    def resample(self, horizon: int, dt: float) -> WindForecast:
        """The same forecast at another step (linear interpolation, held at the ends)."""
        t_src = (np.arange(self.mean.size) + 1) * self.dt
        t = (np.arange(horizon) + 1) * dt
        return WindForecast(np.interp(t, t_src, self.mean), np.interp(t, t_src, self.std), dt)
