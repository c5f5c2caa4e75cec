"""Model-mismatch noise of the planner's model (thesis 3.1.8, eq. 3.24-3.25).

``w_k = f_e(xi_k, u_k) - f_LPV(xi_k, u_k)`` over many (xi, u) sampled uniformly in the operating
range, with ``f_e`` the fine RK4 plant and ``f_LPV`` the discretised LPV model on a straight
road without wind; fit ``w ~ N(mu, Sigma_w)``. Two discretisations, two files per vehicle
preset and step (``smpc_gym/data``): the exact zero-order hold (``mismatch_<vehicle>_dt<dt>``,
the default models' Sigma_w) and the thesis's forward Euler of eq. 3.7
(``..._euler``, for the ``*_euler`` models). ``smpc-gym estimate-noise`` regenerates them; a
test regenerates them and compares with the shipped ones.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .dynamics import lpv_matrices, rk4_step_batch
from .params import VehicleParams, vehicle_preset

DATA_DIR = Path(__file__).resolve().parent.parent / "data"

#: Uniform sampling ranges of the operating region: (low, high) per state and input.
OPERATING_RANGE: dict[str, tuple[float, float]] = {
    "vx": (10.0, 35.0), "vy": (-0.5, 0.5), "r": (-0.15, 0.15), "e_psi": (-0.1, 0.1),
    "e_y": (-3.0, 3.0), "delta_f": (-0.04, 0.04), "a_x": (-3.0, 1.5)}


@dataclass(frozen=True)
class MismatchNoise:
    """Fitted one-step mismatch w ~ N(mu, Sigma_w) of the LPV model at step dt."""

    vehicle: str
    dt: float
    mu: np.ndarray
    sigma_w: np.ndarray
    n_samples: int
    discretisation: str = "exact"
    """"exact" (zero-order hold) or "euler" (thesis eq. 3.7)."""

    def to_json(self) -> str:
        return json.dumps({"format": 1, "vehicle": self.vehicle, "dt": self.dt,
                           "discretisation": self.discretisation,
                           "n_samples": self.n_samples, "mu": self.mu.tolist(),
                           "sigma_w": self.sigma_w.tolist(),
                           "operating_range": OPERATING_RANGE}, indent=1)

    @classmethod
    def from_json(cls, text: str, source: str = "<string>") -> MismatchNoise:
        try:
            d = json.loads(text)
            mu, sw = np.asarray(d["mu"], float), np.asarray(d["sigma_w"], float)
            if mu.shape != (6,) or sw.shape != (6, 6):
                raise ValueError("mu must have 6 entries and sigma_w 6x6")
            check_sigma(mu, sw)
            return cls(d["vehicle"], float(d["dt"]), mu, sw, int(d["n_samples"]),
                       str(d.get("discretisation", "euler")))
        except (KeyError, ValueError, TypeError) as e:
            raise ValueError(f"{source}: not a mismatch-noise file ({e})") from None


def check_sigma(mu: np.ndarray, sigma_w: np.ndarray) -> None:
    """Refuse a non-finite mu / Sigma_w or a Sigma_w that is not symmetric PSD."""
    if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(sigma_w))):
        raise ValueError("mu and sigma_w must be finite (found NaN or inf)")
    scale = max(float(np.abs(sigma_w).max()), 1e-300)
    if not np.allclose(sigma_w, sigma_w.T, rtol=1e-9, atol=1e-12 * scale):
        raise ValueError("sigma_w must be symmetric")
    low = float(np.linalg.eigvalsh(sigma_w).min())
    if low < -1e-9 * scale:
        raise ValueError(f"sigma_w must be positive semidefinite (smallest eigenvalue {low:.3g})")


MIN_SAMPLES = 100
"""Fewest (xi, u) samples :func:`estimate_mismatch` accepts (a 6x6 covariance)."""


def estimate_mismatch(params: VehicleParams, dt: float, n_samples: int = 20000, seed: int = 0,
                      fine_substeps: int = 50, exact: bool = True) -> MismatchNoise:
    """Sample (xi, u) uniformly in :data:`OPERATING_RANGE` and fit mu, Sigma_w (eq. 3.25) of the
    LPV model discretised exactly (``exact``) or by forward Euler (eq. 3.7)."""
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < MIN_SAMPLES:
        raise ValueError(f"n_samples must be an integer >= {MIN_SAMPLES}, got {n_samples!r}")
    if not (np.isfinite(dt) and 0 < dt <= 1.0):
        raise ValueError(f"dt must be in (0, 1] s, got {dt!r}")
    rng = np.random.default_rng(seed)
    lo = np.array([v[0] for v in OPERATING_RANGE.values()])
    hi = np.array([v[1] for v in OPERATING_RANGE.values()])
    z = rng.uniform(lo, hi, size=(n_samples, 7))
    X = np.zeros((n_samples, 6))
    X[:, :5] = z[:, :5]
    U = z[:, 5:]
    p = params.as_array()
    ks, kv = np.zeros(1), np.zeros(1)
    zeros = np.zeros(n_samples)
    fine = rk4_step_batch(X, U, dt, fine_substeps, ks, kv, zeros, zeros, p)
    A, B, _ = lpv_matrices(X[:, 0].copy(), zeros, dt, p, exact)
    lpv = np.einsum("nij,nj->ni", A, X) + np.einsum("nij,nj->ni", B, U)
    w = fine - lpv
    return MismatchNoise(params.name, dt, w.mean(axis=0), np.cov(w, rowvar=False), n_samples,
                         "exact" if exact else "euler")


def noise_file(vehicle: str, dt: float, exact: bool = True) -> Path:
    """Path of the shipped file for a preset, step and discretisation."""
    return DATA_DIR / f"mismatch_{vehicle}_dt{dt:g}{'' if exact else '_euler'}.json"


@lru_cache(maxsize=32)
def default_mismatch(vehicle: str, dt: float, exact: bool = True) -> MismatchNoise:
    """The shipped estimate for a preset at dt, or a fresh estimate if none ships."""
    f = noise_file(vehicle, dt, exact)
    if f.exists():
        return MismatchNoise.from_json(f.read_text(), str(f))
    return estimate_mismatch(vehicle_preset(vehicle), dt, exact=exact)
