"""Target-lane choice for the planner in traffic (a small behaviour layer, not in the thesis).

The thesis plans around obstacles on a fixed reference; in multi-lane traffic the SMPC also
needs to decide WHICH lane to track. Rule (MOBIL-like, on the observation only):

* **open lanes**: a lane is open when its whole width (its centre +- half a lane, less the
  ego's half width and the road margin, the way eq. 3.8's bounds are drawn) lies within the
  observed e_y bounds at every point of the road ahead up to ``end_view`` m. A lane that
  ends within that view, or whose edge is already closing, is closed: it is never chosen;
* each lane's expected speed is ``v_ref``, or the leader's speed when a leader is within
  ``lookahead`` m ahead in that lane;
* a lane other than the ego's current one is admissible when it is open, its front gap
  exceeds ``front_gap`` + 0.5 s of closing speed and its rear gap is SAFE for the new
  follower by MOBIL's safe-deceleration criterion: with the ego as its new leader, the
  follower's IDM acceleration ``a_f = -idm_accel (s*/s)^2`` (its free-road term taken as 0,
  i.e. the follower at its desired speed, the cautious case) must stay above
  ``-safe_decel``, where ``s`` is the bumper gap (``-ds - a`` from the observation) and
  ``s* = jam_gap + v_f time_gap + v_f (v_f - v_ego) / (2 sqrt(idm_accel idm_decel))``; and
  ``s >= rear_gap``;
* **leaving an ending lane**: when the target lane is closed, the chooser moves to the
  adjacent admissible open lane at once (no speed gain needed, no hold time); while none is
  admissible it keeps the lane (the planner's s-varying bounds make it slow down before the
  lane's end);
* otherwise the ego moves to an adjacent admissible lane whose expected speed beats the
  current one by ``gain`` m/s, returns to the home lane (the lane of the episode's reference
  e_y) when that costs less than ``gain`` / 4, and holds each decision for at least
  ``hold`` s;
* **recorded traffic that never brakes** (``follows_traffic=False``: the planner keeps clear
  of every vehicle, behind ones included, and passes slower ones on a side instead of
  following them): there is no move for speed, and the ego returns home whenever the home
  lane is admissible. When the ego has been between lanes for ``displaced_after`` s without
  a lane change (pushed off its lane by a vehicle it keeps clear of), the chooser commits to
  the adjacent lane it was pushed toward if that lane is admissible, and such a change is
  not aborted back into a lane that is not admissible. Such a planner has no following
  constraint, so the chooser gives it a reference speed behind the vehicles ahead in the
  target lane (:meth:`LaneChooser.following_speed`, settings ``follow_*``): it stays behind
  a leader in its lane instead of planning past it on a side, between two lanes;
* **braking**: the braking fallback steers toward :attr:`LaneChooser.refuge`, the open lane
  nearest the ego, never into a closing one;
* **commit or abort**: a lane change is completed or explicitly aborted back to the lane it
  started from, never held between lanes. It is aborted when the target lane stops being
  admissible before the ego has crossed the line between the two lanes, or when the ego has
  spent ``abort_after`` s more than ``LANE_CHANGE_OFFSET`` (1 m) from every lane centre;
  an abort is itself a decision (it holds for ``hold`` s) and goes to the nearest open lane
  when the lane of origin is closed;
* **passing**: the ego closes on a vehicle ahead in an adjacent lane only as fast as it could
  still fall in behind it, were that vehicle to cut in now
  (:meth:`LaneChooser.passing_speed`): after ``pass_delay`` s of reaction at its present
  acceleration, braking at up to ``pass_decel`` (or the vehicle's strongest, if weaker)
  reached at the vehicle's jerk limit, the ego must stop closing with ``pass_gap`` m of the
  bumper gap left (the longitudinal cut-in case of the Responsibility-Sensitive Safety
  model, Shalev-Shwartz et al. 2017), but it may always close at ``pass_margin``, so that
  it overtakes. The agent caps the planner's reference speed there.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, fields

import numpy as np

from ..envs.attribution import LANE_CHANGE_OFFSET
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
    end_view: float = 160.0
    """How far ahead a lane must stay open to be chosen (m; the observation's road-ahead grid
    bounds it)."""
    abort_after: float = 2.0
    """Longest time between lanes (more than 1 m from every lane centre) before a lane change
    is aborted back (s)."""
    displaced_after: float = 1.5
    """Without the traffic rules (``LaneChooser.follows_traffic`` False): longest time between
    lanes without a lane change (pushed off its lane by a vehicle it keeps clear of) before
    the ego commits to the lane it was pushed toward, when that lane is admissible (s)."""
    follow_gap: float = 3.0
    """Without the traffic rules: the bumper gap to a leader in the target lane at which the
    ego's reference speed falls to the leader's, at standstill (m;
    :meth:`LaneChooser.following_speed`)."""
    follow_time_gap: float = 1.0
    """Without the traffic rules: the time gap added to ``follow_gap`` at the leader's speed
    (s)."""
    follow_tau: float = 2.0
    """Without the traffic rules: the time over which the ego would close the gap beyond
    ``follow_gap`` + ``follow_time_gap`` times the leader's speed (s)."""
    pass_delay: float = 0.5
    """Passing: time from a cut-in's start to the ego's braking (s)."""
    pass_decel: float = 4.0
    """Passing: the braking the ego may use to fall in behind a vehicle that cuts in (m/s^2;
    below the vehicle's strongest, which the planner keeps in reserve)."""
    pass_gap: float = 2.0
    """Passing: bumper gap left when the ego has matched the speed of a vehicle that cut in
    (m)."""
    pass_min_speed: float = 5.0
    """Passing: slower vehicles (a queue at a lane's end) are passed at any speed (m/s)."""
    pass_margin: float = 2.0
    """Passing: the ego may always close at this speed (m/s), so that it overtakes: the cap
    is never below the other's speed plus this."""
    defensive_passing: bool = True
    """Cap the ego's speed beside vehicles in the next lanes (module rule, ``pass_*``); False:
    pass at the reference speed."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "defensive_passing":
                if not isinstance(v, bool):
                    raise ValueError(f"lane_choice.defensive_passing must be True or False, "
                                     f"got {v!r}")
                continue
            if isinstance(v, bool | np.bool_) or not (isinstance(v, numbers.Real)
                                                      and np.isfinite(float(v)) and v > 0):
                raise ValueError(f"lane_choice.{f.name} must be a finite number > 0, got "
                                 f"{v!r}")

    def follower_accel(self, gap: float, v_f: float, v_ego: float) -> float:
        """IDM acceleration (m/s^2) of a follower at speed ``v_f`` (m/s) behind the ego at
        ``v_ego`` with bumper gap ``gap`` (m), its free-road term taken as 0."""
        s_star = self.jam_gap + max(v_f, 0.0) * self.time_gap + v_f * (v_f - v_ego) / (
            2.0 * np.sqrt(self.idm_accel * self.idm_decel))
        return -self.idm_accel * (max(s_star, 0.0) / max(gap, 0.1)) ** 2

    def _braking_start(self, dv: float, jerk: float, accel: float) -> tuple[float, float, float]:
        # (a0, t0, v2): the acceleration kept through the reaction time (braking under way not
        # counted), the time to ramp it down to none, and the closing speed when braking starts
        a0 = max(float(accel), 0.0)
        t0 = a0 / jerk
        return a0, t0, max(float(dv), 0.0) + a0 * self.pass_delay + 0.5 * a0 * t0

    def closing_distance(self, dv: float, jerk: float, accel: float = 0.0,
                         decel: float | None = None) -> float:
        """Distance (m) the ego closes on a vehicle ahead that it approaches at ``dv`` m/s,
        from the vehicle's cut-in to matching its speed (the other at constant speed):
        ``pass_delay`` s at the ego's present acceleration ``accel`` (m/s^2; braking already
        under way is not counted), then that acceleration ramped down at ``jerk`` (m/s^3) and
        on into braking up to ``decel`` (m/s^2; default ``pass_decel``)."""
        b = self.pass_decel if decel is None else float(decel)
        td = self.pass_delay
        a0, t0, v2 = self._braking_start(dv, jerk, accel)
        before = (max(float(dv), 0.0) * (td + t0) + a0 * td * (0.5 * td + t0)
                  + a0 ** 3 / (3.0 * jerk * jerk))
        t_r = b / jerk
        if v2 <= 0.5 * b * t_r:  # matched during the ramp: v2 = jerk t^2 / 2
            t = np.sqrt(2.0 * v2 / jerk)
            return before + v2 * t - jerk * t ** 3 / 6.0
        left = v2 - 0.5 * b * t_r
        return before + v2 * t_r - jerk * t_r ** 3 / 6.0 + left * left / (2.0 * b)

    def _closing_slope(self, dv: float, jerk: float, accel: float, decel: float) -> float:
        # d closing_distance / d dv (every phase's speed moves with dv one for one)
        _, t0, v2 = self._braking_start(dv, jerk, accel)
        t_r = decel / jerk
        ramp = np.sqrt(2.0 * v2 / jerk) if v2 <= 0.5 * decel * t_r else (
            t_r + (v2 - 0.5 * decel * t_r) / decel)
        return self.pass_delay + t0 + ramp

    def passing_dv(self, gap: float, jerk: float, accel: float = 0.0,
                   decel: float | None = None) -> float:
        """Largest closing speed (m/s) whose :meth:`closing_distance` leaves ``pass_gap`` of
        the bumper gap ``gap`` (m); 0 when none does. The distance is convex and increasing in
        dv: Newton's method from above the root (``room / pass_delay``) converges to it from
        that side."""
        if not (np.isfinite(jerk) and jerk > 0):
            raise ValueError(f"jerk must be a finite number > 0 (m/s^3), got {jerk!r}")
        b = self.pass_decel if decel is None else float(decel)
        if not (np.isfinite(b) and b > 0):
            raise ValueError(f"decel must be a finite number > 0 (m/s^2), got {decel!r}")
        room = float(gap) - self.pass_gap
        if not room > 0.0 or self.closing_distance(0.0, jerk, accel, b) >= room:
            return 0.0
        dv = room / self.pass_delay  # closing_distance(dv) >= pass_delay dv = room
        for _ in range(60):
            step = (self.closing_distance(dv, jerk, accel, b) - room) / self._closing_slope(
                dv, jerk, accel, b)
            dv -= step
            if step < 1e-9 * max(dv, 1.0):
                break
        return max(dv, 0.0)

    def rear_safe(self, gap: float, v_f: float, v_ego: float) -> bool:
        """MOBIL's safe-deceleration criterion for the new follower (and ``gap >= rear_gap``)."""
        return gap >= self.rear_gap and self.follower_accel(gap, v_f, v_ego) >= -self.safe_decel


OPEN_TOLERANCE = 0.05
"""Slack (m) on a lane's corridor when testing it against the e_y bounds."""


class LaneChooser:
    """Stateful target-lane choice over lane centres ``centres`` (e_y, m), home lane index.

    ``edge_offset``: the distance (m) between a road edge and the CoG bound eq. 3.8 draws
    from it (the ego's half width plus the road's margin), so that a lane's corridor can be
    compared with the observed bounds.
    """

    def __init__(self, centres: np.ndarray, home: int, lane_width: float, dt: float,
                 settings: LaneChoiceSettings | None = None, edge_offset: float = 0.0,
                 follows_traffic: bool = True):
        self.centres = np.asarray(centres, float)
        if self.centres.ndim != 1 or self.centres.size == 0:
            raise ValueError(f"centres must be a non-empty 1-D array, got shape "
                             f"{self.centres.shape}")
        if not np.all(np.diff(self.centres) > 0):
            raise ValueError(f"centres must increase strictly with the lane index (e_y, m), got "
                             f"{self.centres.tolist()}")
        if not isinstance(follows_traffic, bool):
            raise ValueError(f"follows_traffic must be True or False, got {follows_traffic!r}")
        self.lane_width, self.dt = float(lane_width), float(dt)
        self.cfg = settings or LaneChoiceSettings()
        self.follows_traffic = follows_traffic
        """The planner it serves follows the vehicles ahead in its lane and leaves those
        behind to keep their distance (the traffic rules). False: it keeps clear of every
        vehicle, passing slower ones on a side (recorded traffic that never brakes); then
        there is no move for speed, the ego returns home whenever the home lane is
        admissible, and it commits to the lane it is pushed toward (``displaced_after``)."""
        self.corridor = max(0.5 * self.lane_width - float(edge_offset), 0.0)
        """Half width (m) of a lane's CoG corridor: centre +- this must lie within the bounds."""
        self.home = self._lane_index(home)
        self.reset()

    def _lane_index(self, lane) -> int:
        if isinstance(lane, bool) or not isinstance(lane, numbers.Integral) or not (
                0 <= int(lane) < self.centres.size):
            raise ValueError(f"home must be a lane index in [0, {self.centres.size - 1}], "
                             f"got {lane!r}")
        return int(lane)

    def reset(self, home: int | None = None) -> None:
        """Back to the home lane, no decision pending (call at each new episode). ``home``:
        a new home lane index for the episode (a recorded scene's ego starts in the lane of
        the vehicle it replaces); None keeps the present one."""
        if home is not None:
            self.home = self._lane_index(home)
        self.started = False
        """False until the first call of the episode."""
        self.target = self.home
        self.origin = self.home
        """The lane the current (or last) lane change started from."""
        self.aborts = 0
        """Lane changes aborted back in this episode."""
        self.displaced = 0
        """Lane changes committed to after being pushed off the lane, in this episode."""
        self.refuge = self.home
        """The open lane nearest the ego: where a braking fallback steers."""
        self.open = np.ones(self.centres.size, bool)
        """Per lane: open at the last call."""
        self._since = np.inf
        self._between = 0.0

    def lane_of(self, e_y: float) -> int:
        """Index of the lane whose centre is nearest to ``e_y`` (m)."""
        return int(np.argmin(np.abs(self.centres - e_y)))

    def _vehicle_lane(self, e_o: float) -> int | None:
        # the lane of a vehicle at e_y = e_o, None when it is off every lane (more than half a
        # lane and 0.5 m from the nearest centre)
        lane = self.lane_of(e_o)
        return lane if abs(self.centres[lane] - e_o) <= 0.5 * self.lane_width + 0.5 else None

    def open_lanes(self, ey_min: np.ndarray, ey_max: np.ndarray, ds: float) -> np.ndarray:
        """Per lane: open over the road ahead (module rule) given the e_y bounds sampled
        ``ds`` m apart from the ego (m)."""
        lo, hi = np.atleast_1d(np.asarray(ey_min, float)), np.atleast_1d(
            np.asarray(ey_max, float))
        n = max(1, min(lo.size, int(self.cfg.end_view / ds) + 1 if ds > 0 else lo.size))
        lo, hi = lo[:n], hi[:n]
        c = self.centres[:, None]
        return (np.all(lo[None] <= c - self.corridor + OPEN_TOLERANCE, axis=1)
                & np.all(hi[None] >= c + self.corridor - OPEN_TOLERANCE, axis=1))

    def in_open_lane(self, obstacles: np.ndarray, ey_ego: float) -> np.ndarray:
        """Per observation slot: the vehicle is in a lane that was open at the last call
        (False for an empty slot or a lane that ends ahead)."""
        e_o = ey_ego + obstacles[:, O_DEY]
        lane = np.argmin(np.abs(self.centres[None, :] - e_o[:, None]), axis=1)
        return (obstacles[:, O_PRESENT] > 0.5) & self.open[lane]

    def passing_speed(self, obstacles: np.ndarray, ey_ego: float, jerk: float,
                      accel: float = 0.0, max_decel: float = np.inf) -> float:
        """The highest ego speed (m/s) at which every vehicle ahead in an open lane next to the
        ego's (at ``pass_min_speed`` or faster) could cut in and still be fallen in behind, but
        at least its speed plus ``pass_margin`` (module rule, settings ``pass_*``; ``jerk``:
        the ego's longitudinal jerk limit, m/s^3; ``accel``: its present acceleration, m/s^2;
        ``max_decel``: its strongest braking, m/s^2, which bounds ``pass_decel``); ``inf``
        when there is none."""
        c, here = self.cfg, self.lane_of(ey_ego)
        cap = np.inf
        if not c.defensive_passing:
            return cap
        decel = min(c.pass_decel, float(max_decel))
        for o in obstacles:
            if o[O_PRESENT] < 0.5 or not o[O_DS] > 0.0 or not o[O_VS] >= c.pass_min_speed:
                continue
            lane = self._vehicle_lane(ey_ego + o[O_DEY])
            if lane is None or abs(lane - here) != 1 or not self.open[lane]:
                continue  # (a vehicle leaving an ending lane: the planner's merge rule)
            gap = o[O_DS] - o[O_A]
            if gap <= 0.0:  # alongside: a cut-in would be a side contact, not a closing one
                continue
            dv = max(c.passing_dv(gap, jerk, accel, decel), c.pass_margin)
            cap = min(cap, float(o[O_VS]) + dv)
        return cap

    def following_speed(self, obstacles: np.ndarray, ey_ego: float) -> float:
        """The reference speed (m/s) behind the vehicles ahead in the target lane, for a
        planner without the traffic rules (which has no following constraint): per vehicle
        ahead (``ds`` > 0) in the target lane, its speed plus the bumper gap beyond
        ``follow_gap + follow_time_gap v_o``, closed over ``follow_tau``; the lowest over
        them, ``inf`` when there is none. The planner then stays behind a leader in its lane
        instead of planning past it on a side, between two lanes."""
        c = self.cfg
        cap = np.inf
        for o in obstacles:
            if o[O_PRESENT] < 0.5 or not o[O_DS] > 0.0:
                continue
            if self._vehicle_lane(ey_ego + o[O_DEY]) != self.target:
                continue
            v_o = max(float(o[O_VS]), 0.0)
            room = float(o[O_DS] - o[O_A]) - (c.follow_gap + c.follow_time_gap * v_o)
            cap = min(cap, v_o + max(room, 0.0) / c.follow_tau)
        return cap

    def lane_stats(self, obstacles: np.ndarray, ey_ego: float, vx: float, v_ref: float):
        """Per lane: (expected speed, admissible to enter by traffic) from the observation
        slots (openness is applied in :meth:`__call__`)."""
        c = self.cfg
        n = self.centres.size
        speed = np.full(n, v_ref)
        ok = np.ones(n, bool)
        for o in obstacles:
            if o[O_PRESENT] < 0.5:
                continue
            lane = self._vehicle_lane(ey_ego + o[O_DEY])
            if lane is None:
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

    def _decide(self, lane: int) -> None:
        if lane != self.target:
            self.origin, self.target, self._since = self.target, lane, 0.0

    def _abort(self, open_: np.ndarray) -> None:
        back = self.origin if open_[self.origin] else self.refuge  # origin ending: nearest open
        self.origin, self.target, self._since = self.target, back, 0.0
        self._between = 0.0
        self.aborts += 1

    def __call__(self, obstacles: np.ndarray, ey_ego: float, vx: float, v_ref: float,
                 ey_min_ahead: np.ndarray | None = None, ey_max_ahead: np.ndarray | None = None,
                 road_ds: float = 0.0) -> int:
        """Update and return the target lane index. ``ey_min_ahead`` / ``ey_max_ahead``: the
        CoG bounds along the road ahead, ``road_ds`` m apart (None: every lane open)."""
        n = self.centres.size
        self.started = True
        self._since += self.dt
        here = self.lane_of(ey_ego)
        between = abs(float(self.centres[here]) - ey_ego) > LANE_CHANGE_OFFSET
        self._between = self._between + self.dt if between else 0.0
        if ey_min_ahead is None or ey_max_ahead is None:
            open_ = np.ones(n, bool)
        else:
            open_ = self.open_lanes(ey_min_ahead, ey_max_ahead, road_ds)
        self.open = open_
        cand = np.flatnonzero(open_)
        self.refuge = (int(cand[np.argmin(np.abs(self.centres[cand] - ey_ego))]) if cand.size
                       else here)
        speed, ok = self.lane_stats(obstacles, ey_ego, vx, v_ref)
        ok &= open_
        cur = self.target
        if here == cur and not between:
            self.origin = cur  # the lane change (if any) is complete
        changing = cur != self.origin
        if changing and self._between > self.cfg.abort_after:
            # without the traffic rules the ego may have been pushed out of its lane of origin:
            # not back into it while it is not admissible (the vehicle that pushed it is there)
            if self.follows_traffic or ok[self.origin]:
                self._abort(open_)
            return self.target
        if changing and between and not ok[cur] and open_[self.origin]:
            # the target closed up before the ego crossed into it: go back
            toward = np.sign(self.centres[cur] - self.centres[self.origin])
            mid = 0.5 * (self.centres[cur] + self.centres[self.origin])
            if toward * (ey_ego - mid) < 0.0:
                self._abort(open_)
                return self.target
        if not open_[cur]:  # the target lane ends ahead: leave it now, for an open one
            cand = [lane for lane in (cur - 1, cur + 1) if 0 <= lane < n and ok[lane]]
            if cand:
                self._decide(max(cand, key=lambda lane: speed[lane]))
            return self.target
        if not (self.follows_traffic or changing) and self._between > self.cfg.displaced_after:
            # pushed off its lane (keeping clear of a vehicle): commit to the lane it is in
            # the way of, rather than hold the line between the two
            toward = cur + int(np.sign(ey_ego - self.centres[cur]))
            if toward != cur and 0 <= toward < n and ok[toward]:
                self._decide(toward)
                self._between = 0.0
                self.displaced += 1
            return self.target
        if self._since < self.cfg.hold or between:
            return self.target
        ok[here] = open_[here]
        best = cur
        for lane in (cur - 1, cur + 1) if self.follows_traffic else ():
            if 0 <= lane < n and ok[lane] and speed[lane] > speed[best] + self.cfg.gain:
                best = lane
        step = int(np.sign(self.home - cur))
        back = cur + step
        if best == cur and step != 0 and ok[back] and (
                not self.follows_traffic or speed[back] >= speed[cur] - 0.25 * self.cfg.gain):
            best = back
        self._decide(best)
        return self.target
