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
        self._pos = np.zeros((0, 2))  # tracks: (s, e_y) in the odometer's frame
        self._vel = np.zeros((0, 2))
        self._var = np.zeros((0, 2))  # variance of what is left of the jitter
        self._n = np.zeros(0, dtype=int)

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
        present = np.flatnonzero(slots[:, PRESENT] > 0.5)
        z = np.column_stack([slots[present, DS] + self._odometer, slots[present, DEY] + ey])
        v = slots[present][:, [VS, VEY]]
        pred = self._pos + self._vel * self.dt
        match = self._associate(pred, z)
        pos = z.copy()
        var = np.tile(self.jitter_var, (len(present), 1))
        n = np.ones(len(present), dtype=int)
        q = self.settings.model_std ** 2
        for i, t in enumerate(match):
            if t < 0:
                continue
            n[i] = self._n[t] + 1
            a = max(1.0 / n[i], self.settings.alpha_min)
            pos[i] = pred[t] + a * (z[i] - pred[t])
            var[i] = (1.0 - a) ** 2 * (self._var[t] + q) + a * a * self.jitter_var
        self._pos, self._vel, self._var, self._n = pos, v, var, n
        slots[present, DS] = pos[:, 0] - self._odometer
        slots[present, DEY] = pos[:, 1] - ey
        std = np.sqrt(self.offset_var + var)
        slots[present, SIG_S], slots[present, SIG_EY] = std[:, 0], std[:, 1]
        return slots

    def _associate(self, pred: np.ndarray, z: np.ndarray) -> list[int]:
        """For each detection the index of its track (-1: a new one): nearest pairs first,
        within the gate, each track used once."""
        match = [-1] * len(z)
        if len(pred) == 0 or len(z) == 0:
            return match
        d = np.hypot(z[:, None, 0] - pred[None, :, 0], z[:, None, 1] - pred[None, :, 1])
        used = set()
        for flat in np.argsort(d, axis=None):
            i, t = divmod(int(flat), len(pred))
            if d[i, t] > self.settings.gate:
                break
            if match[i] < 0 and t not in used:
                match[i] = t
                used.add(t)
        return match
