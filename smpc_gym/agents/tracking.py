"""Tracking of detected obstacles: the per-step jitter of the detections averaged over time.

A detection is the true position plus a per-episode offset and a white per-step jitter
(:class:`~smpc_gym.obstacles.streams.DetectionNoise`). Planned on as it comes, the estimate
jumps between two steps by about sqrt(2) times the jitter's std, and while the ego is beside
an obstacle the first horizon steps cannot follow: the tightened problem needs slack and the
planner falls back below p (docs/fallback.md). :class:`DetectionTracker` follows each
detected obstacle from step to step and fuses its detections:

* prediction: the previous estimate moved by the obstacle's observed velocity over one control
  step, in a road frame that moves with the ego's own (measured) progress
  ``s_dot = (v_x cos e_psi - v_y sin e_psi) / (1 - kappa e_y)`` (thesis eq. 3.1);
* update: ``estimate = prediction + alpha_n (detection - prediction)`` with
  ``alpha_n = max(1 / n, alpha_min)`` after n detections (their running mean, then an
  exponential average);
* its error: the offset, which no averaging removes, and what is left of the jitter,
  ``var_n = (1 - alpha_n)^2 (var_{n-1} + q) + alpha_n^2 sigma_jitter^2`` (``q`` the
  prediction's own error per step); the slot's detection std becomes
  ``sqrt(sigma_offset^2 + var_n)``, which the planner's tightening (eq. 3.12) then uses.

A detection is matched to the nearest predicted track within ``gate`` (greedy, nearest pair
first); an unmatched detection starts a new track, an unmatched track is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..envs.layout import OBSTACLE_FIELDS

# fields of an obstacle slot (envs/layout.py)
PRESENT, DS, DEY, VS, VEY, SIG_S, SIG_EY = 0, 1, 2, 3, 4, 7, 8


@dataclass(frozen=True)
class TrackingSettings:
    """Parameters of :class:`DetectionTracker`."""

    alpha_min: float = 0.05
    """Smallest weight of a new detection (after 1 / alpha_min detections the running mean
    becomes an exponential average; 1: no averaging)."""
    gate: float = 2.0
    """A detection farther than this from every predicted track starts a new track (m)."""
    model_std: float = 0.01
    """Error of the one-step prediction of a track (m per step and axis): the obstacle's
    acceleration and the ego's odometry over one step."""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.alpha_min) and 0.0 < self.alpha_min <= 1.0):
            raise ValueError(f"alpha_min must be in (0, 1], got {self.alpha_min!r}")
        if not (np.isfinite(self.gate) and self.gate > 0.0):
            raise ValueError(f"gate must be finite and > 0 m, got {self.gate!r}")
        if not (np.isfinite(self.model_std) and self.model_std >= 0.0):
            raise ValueError(f"model_std must be finite and >= 0 m, got {self.model_std!r}")


class DetectionTracker:
    """Tracks the obstacle slots of one observation stream (one env row).

    ``offset_std`` and ``jitter_std`` are the detection error model (s, e_y) in m, as the
    scenario publishes it; ``dt`` the control step (s). Call it once per control step with
    the decoded slots; it returns slots with the fused positions and their std."""

    def __init__(self, offset_std: tuple[float, float], jitter_std: tuple[float, float],
                 dt: float, settings: TrackingSettings | None = None):
        self.offset_var = np.square(np.asarray(offset_std, dtype=float))
        self.jitter_var = np.square(np.asarray(jitter_std, dtype=float))
        if self.offset_var.shape != (2,) or self.jitter_var.shape != (2,) \
                or not np.all(np.isfinite(self.offset_var + self.jitter_var)):
            raise ValueError(f"offset_std and jitter_std must be two finite stds (s, e_y) in m, "
                             f"got {offset_std!r} and {jitter_std!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
        self.dt = float(dt)
        self.settings = settings or TrackingSettings()
        self.reset()

    def reset(self) -> None:
        """Forget every track (a new episode)."""
        self._odometer = 0.0  # the ego's s (m) since the episode began, integrated
        self._s_dot: float | None = None
        self._tracks = np.zeros((0, 7))  # per track: s, e_y (odometer frame), v_s, v_ey,
        # variance left of the jitter (s, e_y), detections fused

    def __call__(self, slots: np.ndarray, x0: np.ndarray, curvature: float) -> np.ndarray:
        """Fused copy of ``slots`` ((K, 10), layout.py) given the ego's measured state
        ``x0`` ([vx, vy, r, e_psi, e_y, .]) and the road curvature at the ego (1/m)."""
        slots = np.array(slots, dtype=float)
        if slots.ndim != 2 or slots.shape[1] != OBSTACLE_FIELDS:
            raise ValueError(f"slots must have shape (K, {OBSTACLE_FIELDS}), got {slots.shape}")
        vx, vy, epsi, ey = float(x0[0]), float(x0[1]), float(x0[3]), float(x0[4])
        s_dot = (vx * np.cos(epsi) - vy * np.sin(epsi)) / max(1.0 - curvature * ey, 1e-3)
        if self._s_dot is not None:
            self._odometer += 0.5 * (self._s_dot + s_dot) * self.dt
        self._s_dot = s_dot
        st = self.settings
        self._tracks = _fuse(slots, self._tracks, self._odometer, ey, self.dt,
                             self.jitter_var, self.offset_var, st.alpha_min, st.gate,
                             st.model_std ** 2)
        return slots


@njit(cache=True)
def _fuse(slots, tracks, odometer, ey, dt, jitter_var, offset_var, alpha_min, gate, q):
    """One step of the tracker (module docstring), ``slots`` rewritten in place; returns the
    new tracks. Association: nearest (detection, predicted track) pair first, within
    ``gate``, each track used once."""
    m = 0
    idx = np.empty(slots.shape[0], dtype=np.int64)
    for k in range(slots.shape[0]):
        if slots[k, PRESENT] > 0.5:
            idx[m] = k
            m += 1
    nt = tracks.shape[0]
    z = np.empty((m, 2))
    for i in range(m):
        z[i, 0] = slots[idx[i], DS] + odometer
        z[i, 1] = slots[idx[i], DEY] + ey
    pred = np.empty((nt, 2))
    for t in range(nt):
        pred[t, 0] = tracks[t, 0] + tracks[t, 2] * dt
        pred[t, 1] = tracks[t, 1] + tracks[t, 3] * dt
    match = np.full(m, -1)
    used = np.zeros(nt, dtype=np.bool_)
    for _ in range(min(m, nt)):
        best, bi, bt = gate, -1, -1
        for i in range(m):
            if match[i] >= 0:
                continue
            for t in range(nt):
                if used[t]:
                    continue
                d = np.hypot(z[i, 0] - pred[t, 0], z[i, 1] - pred[t, 1])
                if d <= best:
                    best, bi, bt = d, i, t
        if bi < 0:
            break
        match[bi] = bt
        used[bt] = True
    out = np.empty((m, 7))
    for i in range(m):
        k = idx[i]
        t = match[i]
        if t < 0:
            out[i, 0], out[i, 1] = z[i, 0], z[i, 1]
            out[i, 4], out[i, 5], out[i, 6] = jitter_var[0], jitter_var[1], 1.0
        else:
            n = tracks[t, 6] + 1.0
            a = max(1.0 / n, alpha_min)
            for j in range(2):
                out[i, j] = pred[t, j] + a * (z[i, j] - pred[t, j])
                out[i, 4 + j] = (1.0 - a) ** 2 * (tracks[t, 4 + j] + q) + a * a * jitter_var[j]
            out[i, 6] = n
        out[i, 2], out[i, 3] = slots[k, VS], slots[k, VEY]
        slots[k, DS] = out[i, 0] - odometer
        slots[k, DEY] = out[i, 1] - ey
        slots[k, SIG_S] = np.sqrt(offset_var[0] + out[i, 4])
        slots[k, SIG_EY] = np.sqrt(offset_var[1] + out[i, 5])
    return out
