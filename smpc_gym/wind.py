"""Crosswind over the road (docs/model.md, section Wind; the thesis names it in section 3.3).

Lateral wind ``w_y(s, t) = mean profile(s) + turbulence(t)``, positive blowing toward +e_y.
The mean profile is a constant plus components along ``s``: 1-cos gusts, sharp edges (bridge
or tunnel exit) and zones. Turbulence is an Ornstein-Uhlenbeck / AR(1) process sampled at the
control step: ``w'_{k+1} = phi w'_k + sigma_u sqrt(1 - phi^2) eps_k``, ``phi = exp(-dt/T_c)``.

A :class:`WindForecast` is what an agent receives: mean and standard deviation of the lateral
wind along its horizon, ``mean[j]`` for the wind the plant applies during control step j from
now (the wind at the start of that step: index 0 is the wind of the coming step). Its errors
are drawn per episode and are persistent, not independent per step (docs/model.md, section
Wind forecast):

* a bias ``b ~ N(0, bias_std^2)``;
* a trend ``g t_j``, ``g ~ N(0, growth^2)`` (m/s per s of lead time);
* the turbulence's unpredictable part: the forecast decays the present turbulence by phi^j,
  the truth is the OU process (AR(1), ``phi = exp(-dt/T_c)``);
* a location error: the features are forecast ``shift ~ N(0, location_std^2)`` m off.

The forecast's std is the RMS of all of them: ``std_j^2 = bias_std^2 + (growth t_j)^2 +
sigma_u^2 (1 - phi^(2j)) + E_z[(profile(s_j + location_std z) - profile(s_j))^2]`` (the last by
5-point Gauss-Hermite quadrature on the forecast profile).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import cos, exp, pi, sin, sqrt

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
def _feature(kind, s0, length, amp, ramp, s):
    # one component's contribution to the mean profile at s (WindComponent's formulas)
    if kind == GUST:
        if s0 <= s <= s0 + length:
            return 0.5 * amp * (1.0 - cos(2.0 * pi * (s - s0) / length))
        return 0.0
    if kind == EDGE:
        return amp * _ramp((s - s0) / length)
    return amp * min(_ramp((s - s0) / ramp), _ramp((s0 + length - s) / ramp))


@njit(cache=True)
def mean_profile(s, base, table, shift):
    """Mean lateral wind at road position ``s`` (m/s); ``shift`` moves all features by that many
    metres (used for forecast location error)."""
    w = base
    for i in range(table.shape[0]):
        w += _feature(table[i, 0], table[i, 1] + shift, table[i, 2], table[i, 3], table[i, 4], s)
    return w


# Probabilists' Gauss-Hermite nodes and weights (5 points): E[f(z)], z ~ N(0, 1).
_GH_Z = (-2.856970013872806, -1.355626179974266, 0.0, 1.355626179974266, 2.856970013872806)
_GH_W = (0.011257411327720691, 0.2220759220056126, 0.5333333333333333, 0.2220759220056126,
         0.011257411327720691)


@njit(cache=True)
def _forecast_grid(out_mean, out_std, s, spacing, t_step, q_step, base, table, sign, bias,
                   shift, turb, sigma_u, bias_std, growth, trend, location_std):
    """Fill (mean, std) of the forecast at the N = len(out_mean) points s_j = s + j spacing
    (m), reached t_j = j t_step ahead (s), where the present turbulence has decayed by
    q_j = q_step^j (module docstring): mean_j = sign profile(s_j; features shifted) + bias +
    trend t_j + q_j turbulence; std_j^2 = bias_std^2 + (growth t_j)^2 + sigma_u^2 (1 - q_j^2) +
    E_z[(profile(s_j + location_std z) - profile(s_j))^2].

    The expectation uses the 5-point rule. Only the components whose span [s0 + shift,
    s0 + shift + length] meets the nodes' range (by a 1e-6 relative margin) differ between
    nodes; the others add the same value at every node and drop out (the middle node, z = 0,
    is s_j itself). A gust's cosine at the nodes comes from its cosine and sine at s_j and the
    nodes' fixed phase offsets (angle addition: two trigonometric calls instead of five)."""
    n_rows = table.shape[0]
    off = np.zeros((n_rows, 5, 2))  # gust rows: (cos, sin) of node k's phase offset
    for r in range(n_rows):
        if table[r, 0] == GUST:
            for k in range(5):
                phase = 2.0 * pi * location_std * _GH_Z[k] / table[r, 2]
                off[r, k, 0], off[r, k, 1] = cos(phase), sin(phase)
    vals = np.empty(5)
    q = 1.0
    for j in range(out_mean.shape[0]):
        sj = s + j * spacing
        t = j * t_step
        pf = base
        d0 = d1 = d3 = d4 = 0.0
        for r in range(n_rows):
            kind, a, length, amp, ramp = (table[r, 0], table[r, 1] + shift, table[r, 2],
                                          table[r, 3], table[r, 4])
            b = a + length
            tol = 1e-6 * max(1.0, abs(a), abs(b))
            if not location_std > 0.0 or (sj + location_std * _GH_Z[4] < a - tol
                                       or sj + location_std * _GH_Z[0] > b + tol):
                pf += _feature(kind, a, length, amp, ramp, sj)  # the same at every node
                continue
            if kind == GUST:
                th = 2.0 * pi * (sj - a) / length
                c, sn = cos(th), sin(th)
                for k in range(5):
                    x = sj + location_std * _GH_Z[k]
                    vals[k] = (0.5 * amp * (1.0 - (c * off[r, k, 0] - sn * off[r, k, 1]))
                               if a <= x <= b else 0.0)
            else:
                for k in range(5):
                    vals[k] = _feature(kind, a, length, amp, ramp, sj + location_std * _GH_Z[k])
            pf += vals[2]
            d0 += vals[0] - vals[2]
            d1 += vals[1] - vals[2]
            d3 += vals[3] - vals[2]
            d4 += vals[4] - vals[2]
        loc = _GH_W[0] * (d0 * d0 + d4 * d4) + _GH_W[1] * (d1 * d1 + d3 * d3)
        out_mean[j] = sign * pf + bias + trend * t + q * turb
        out_std[j] = sqrt(bias_std * bias_std + (growth * t) ** 2
                          + sigma_u * sigma_u * (1.0 - q * q) + sign * sign * loc)
        q *= q_step


@njit(cache=True)
def forecast_along(out_mean, out_std, s, vx, dt, base, table, sign, bias, shift, turb, phi,
                   sigma_u, bias_std, growth, trend, location_std):
    """Fill the forecast of the lateral wind the plant applies during each of the next H
    control steps (H = len(out_mean)): step j starts at t_j = j dt, where the ego is assumed at
    s_j = s + vx t_j (it keeps its speed). Observation layout v0.

    mean_j = sign * profile(s_j; features shifted) + bias + trend t_j + phi^j turbulence now;
    std_j^2 = bias_std^2 + (growth t_j)^2 + sigma_u^2 (1 - phi^(2j)) + location term (module
    docstring). ``trend`` is the episode's drawn trend error (m/s per s), ``growth`` its std.
    """
    _forecast_grid(out_mean, out_std, s, vx * dt, dt, phi, base, table, sign, bias, shift,
                   turb, sigma_u, bias_std, growth, trend, location_std)


@njit(cache=True)
def forecast_ahead(out_mean, out_std, s, vx, ds, dt, base, table, sign, bias, shift, turb, phi,
                   sigma_u, bias_std, growth, trend, location_std):
    """Fill the forecast of the lateral wind the ego meets at s + i ds, i = 0 .. N - 1
    (N = len(out_mean)), indexed by position (observation layout v1). The time-dependent
    parts (trend, turbulence decay, error growth) are taken at the arrival time
    t_i = i ds / max(vx, 1 m/s), the decay phi^(t_i / dt); the profile, bias and location
    error depend on position only.
    """
    v = max(vx, 1.0)
    _forecast_grid(out_mean, out_std, s, ds, ds / v, phi ** (ds / (v * dt)), base, table,
                   sign, bias, shift, turb, sigma_u, bias_std, growth, trend, location_std)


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
    trend: float = 0.0
    """Forecast trend error (m/s per s of lead time), drawn with std forecast_error_growth."""

    @classmethod
    def reset(cls, spec: WindSpec, dt: float, rng: np.random.Generator) -> WindState:
        """Draw the episode's sign, forecast errors and initial turbulence (stationary)."""
        u = rng.standard_normal(3)
        sign = -1.0 if (spec.random_sign and rng.random() < 0.5) else 1.0
        trend = spec.forecast_error_growth * rng.standard_normal()
        return cls(spec=spec, dt=dt, sign=sign, bias=spec.forecast_bias_std * u[0],
                   shift=spec.forecast_location_std * u[1],
                   turbulence=spec.turbulence_std * u[2], table=spec.table(), trend=trend)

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
                       sp.forecast_bias_std, sp.forecast_error_growth, self.trend,
                       sp.forecast_location_std)
        return WindForecast(mean=m, std=sd, dt=self.dt)


@dataclass(frozen=True)
class WindForecast:
    """Lateral-wind forecast along a horizon: ``mean[j]``, ``std[j]`` of the wind applied during
    control step j, which starts at t = j dt (m/s)."""

    mean: np.ndarray
    std: np.ndarray
    dt: float

    def resample(self, horizon: int, dt: float) -> WindForecast:
        """The same forecast at another step (linear interpolation, held at the ends)."""
        t_src = np.arange(self.mean.size) * self.dt
        t = np.arange(horizon) * dt
        return WindForecast(np.interp(t, t_src, self.mean), np.interp(t, t_src, self.std), dt)
