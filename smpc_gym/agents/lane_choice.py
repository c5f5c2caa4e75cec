"""Target-lane choice for the planner in traffic (a small behaviour layer, not in the thesis).

The thesis plans around obstacles on a fixed reference; in multi-lane traffic the SMPC also
needs to decide WHICH lane to track. Rule (MOBIL-like, on the observation only):

* each lane's expected speed is ``v_ref``, or the leader's speed when a leader is within
  ``lookahead`` m ahead in that lane;
* a lane other than the ego's current one is admissible when its front gap exceeds
  ``front_gap`` + 0.5 s of closing speed and its rear gap is SAFE for the new follower by
  MOBIL's safe-deceleration criterion: with the ego as its new leader, the follower's IDM
  acceleration ``a_f = -idm_accel (s*/s)^2`` (its free-road term taken as 0, i.e. the
  follower at its desired speed, the cautious case) must stay above ``-safe_decel``, where
  ``s`` is the bumper gap (``-ds - a`` from the observation) and ``s* = jam_gap + v_f
  time_gap + v_f (v_f - v_ego) / (2 sqrt(idm_accel idm_decel))``; and ``s >= rear_gap``;
* the ego moves to an adjacent admissible lane whose expected speed beats the current one by
  ``gain`` m/s, returns to the home lane (the scenario's target lane) when that costs less
  than ``gain`` / 4, and holds each decision for at least ``hold`` s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..envs.layout import O_A, O_DEY, O_DS, O_PRESENT, O_VS


@dataclass(frozen=True)
class LaneChoiceSettings:
    """Parameters of :class:`LaneChooser` (m, s, m/s)."""

    lookahead: float = 70.0
    """A leader farther ahead than this does not slow a lane (m)."""
    front_gap: float = 12.0
    """Minimum free distance ahead in a lane to enter it (m, beyond the inflated body)."""
    rear_gap: float = 8.0
    """Minimum free distance behind in a lane to enter it (m, beyond the inflated body)."""
    gain: float = 2.0
    """Expected-speed gain that justifies a lane change (m/s)."""
    hold: float = 3.0
    """Minimum time between two decisions (s)."""
    safe_decel: float = 4.0
    """MOBIL's b_safe: the most braking a lane change may impose on the new follower (m/s^2;
    Kesting et al. 2007; highway-env's own vehicles use 2)."""
    idm_accel: float = 3.0
    """The follower's assumed IDM maximum acceleration (m/s^2; highway-env's IDM)."""
    idm_decel: float = 5.0
    """The follower's assumed IDM comfortable deceleration (m/s^2; highway-env's IDM)."""
    time_gap: float = 1.5
    """The follower's assumed IDM time gap (s; highway-env's IDM)."""
    jam_gap: float = 5.0
    """The follower's assumed IDM jam distance, bumper to bumper (m; highway-env's IDM)."""

    def follower_accel(self, gap: float, v_f: float, v_ego: float) -> float:
        """IDM acceleration (m/s^2) of a follower at speed ``v_f`` (m/s) behind the ego at
        ``v_ego`` with bumper gap ``gap`` (m), its free-road term taken as 0."""
        s_star = self.jam_gap + max(v_f, 0.0) * self.time_gap + v_f * (v_f - v_ego) / (
            2.0 * np.sqrt(self.idm_accel * self.idm_decel))
        return -self.idm_accel * (max(s_star, 0.0) / max(gap, 0.1)) ** 2

    def rear_safe(self, gap: float, v_f: float, v_ego: float) -> bool:
        """MOBIL's safe-deceleration criterion for the new follower (and ``gap >= rear_gap``)."""
        return gap >= self.rear_gap and self.follower_accel(gap, v_f, v_ego) >= -self.safe_decel


class LaneChooser:
    """Stateful target-lane choice over lane centres ``centres`` (e_y, m), home lane index."""

    def __init__(self, centres: np.ndarray, home: int, lane_width: float, dt: float,
                 settings: LaneChoiceSettings | None = None):
        self.centres = np.asarray(centres, float)
        self.home, self.lane_width, self.dt = int(home), float(lane_width), float(dt)
        self.cfg = settings or LaneChoiceSettings()
        self.reset()

    def reset(self) -> None:
        self.target = self.home
        self._since = np.inf

    def _lane_of(self, e_y: float) -> int:
        return int(np.argmin(np.abs(self.centres - e_y)))

    def lane_stats(self, obstacles: np.ndarray, ey_ego: float, vx: float, v_ref: float):
        """Per lane: (expected speed, admissible to enter) from the observation slots."""
        c = self.cfg
        n = self.centres.size
        speed = np.full(n, v_ref)
        ok = np.ones(n, bool)
        for o in obstacles:
            if o[O_PRESENT] < 0.5:
                continue
            e_o = ey_ego + o[O_DEY]
            lane = int(np.argmin(np.abs(self.centres - e_o)))
            if abs(self.centres[lane] - e_o) > 0.5 * self.lane_width + 0.5:
                continue
            ds, v_o, a = o[O_DS], o[O_VS], o[O_A]
            if ds >= 0.0:
                if ds < c.lookahead:
                    speed[lane] = min(speed[lane], v_o)
                if ds - a < c.front_gap + 0.5 * max(vx - v_o, 0.0):
                    ok[lane] = False
            elif not c.rear_safe(-ds - a, v_o, vx):
                ok[lane] = False
        return speed, ok

    def __call__(self, obstacles: np.ndarray, ey_ego: float, vx: float, v_ref: float) -> int:
        """Update and return the target lane index."""
        self._since += self.dt
        if self._since < self.cfg.hold:
            return self.target
        speed, ok = self.lane_stats(obstacles, ey_ego, vx, v_ref)
        cur = self.target
        here = self._lane_of(ey_ego)
        ok[here] = True
        best = cur
        for lane in (cur - 1, cur + 1):
            if 0 <= lane < self.centres.size and ok[lane] and \
                    speed[lane] > speed[best] + self.cfg.gain:
                best = lane
        step = int(np.sign(self.home - cur))
        back = cur + step
        if best == cur and step != 0 and ok[back] and speed[back] >= speed[cur] - \
                0.25 * self.cfg.gain:
            best = back
        if best != cur:
            self.target, self._since = best, 0.0
        return self.target
