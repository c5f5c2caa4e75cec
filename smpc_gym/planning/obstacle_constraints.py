"""Obstacle half-planes for the QP (thesis eq. 3.15-3.23) and the passing-side rule.

Both forms end as one half-plane ``n . (s, e_y) >= rhs`` per obstacle and horizon step,
written into the QP's fixed pattern (n is a unit normal, so rhs - n.x is a distance in m):

* ``"linear"`` (eq. 3.21-3.23 with the "linear signed distance" the thesis recommends after
  eq. 3.22): the tangent of the ellipse at the point where the ray from its centre to the
  linearisation point meets it. Tightening: ``gamma = Phi^{-1}(p) sqrt(n^T Sigma n)``.
* ``"quadratic"`` (eq. 3.15-3.20 by sequential linearisation): ``G(x) = 1 - ((s-s_o)/a)^2 -
  ((e_y-e_o)/b)^2 <= -gamma_G`` linearised at the iterate, ``gamma_G = Phi^{-1}(p)
  sqrt(g^T Sigma g)`` with ``g = grad G`` (eq. 3.19). G is concave, so its linearisation at an
  outside point lies further out than the tangent: this form is more conservative until the
  iterates reach the boundary, and needs more iterations.

Where the linearisation point is inside the ellipse, at its centre, or in front of / behind
it (the thesis's first guess is the centre line, through the obstacle), the point is moved
onto the PASSING SIDE: its polar angle in the ellipse's normalised coordinates is clamped to
[theta_min, pi - theta_min] on that side (left: +e_y), and a point inside is pushed to the
boundary. The half-plane is then slanted so the plan can go around, never a wall across the
lane.

Traffic (``PlannerSettings.traffic``): a moving vehicle ahead in the ego's target lane is
FOLLOWED rather than passed (side 0): ``s <= s_o(t) - a - gap - gamma`` with the time gap
``gap = time_gap * v_s`` (the vertical half-plane n = (-1, 0)), demanded no faster than it
can be reached: closer than the gap, the free distance may first shrink by what braking at
4 m/s^2 from the present closing speed ``dv`` costs (``free_0 - dv t + 2 t^2`` until the
closing stops, ``free_0`` the present free distance) and is then opened at 1 m/s, so the
constraint stays feasible for a leader the ego closes on or a vehicle that cuts in; a vehicle behind
in the ego's lane (side 2) gets no constraint, as it is the follower's task to keep its
distance.

``Sigma`` here is the sum of the ego's (s, e_y) covariance at step k and the obstacle's
position covariance (detection std, growing with lead time for a moving obstacle).

The ellipse COVERS the bodies (docs/model.md, section Truth geometry): per step, the
axis-aligned box that holds the Minkowski sum of the ego's rectangle (at its predicted heading)
and the obstacle's (at the heading of its velocity) is enclosed by the ellipse through the
box's corners with ``a = stretch * half length``
(:func:`~smpc_gym.obstacles.geometry.enclosing_ellipse_axes`), so a plan that keeps the ego's
CoG outside it cannot touch the obstacle. (The thesis's point-ego ellipse inflated by the ego's
half sizes is inscribed in that sum and misses corner contacts.) The follow half-plane is
vertical, so it needs only the box's half length.
"""

from __future__ import annotations

from math import atan2, cos, pi, sin, sqrt

import numpy as np
from numba import njit

from ..obstacles.geometry import box_half_extents, enclosing_ellipse_axes
from ..obstacles.streams import AT_REST
from .uncertainty import quadratic_form_std

LINEAR, QUADRATIC = 0, 1


@njit(cache=True)
def minkowski_boxes(ob, ego_half, ego_heading, heading_margin, out):
    """Fill ``out`` (K, T, 2) with the half extents (along s, along e_y; m) of the axis-aligned
    box holding the Minkowski sum of the ego's body at heading ``|ego_heading[k]| +
    heading_margin`` (rad) and each observed obstacle's body at the heading of its velocity.
    ``ob`` (K, 10) observation slots (a, b = body half sizes summed, layout.py); ``ego_half``
    (half length, half width) of the planner's vehicle (m)."""
    K, T = out.shape[0], out.shape[1]
    for j in range(K):
        ho_l = max(ob[j, 5] - ego_half[0], 0.05)
        ho_w = max(ob[j, 6] - ego_half[1], 0.05)
        vs, ve = ob[j, 3], ob[j, 4]
        psi_o = atan2(ve, vs) if vs * vs + ve * ve > AT_REST * AT_REST else 0.0
        lo, wo = box_half_extents(ho_l, ho_w, psi_o)
        for k in range(T):
            le, we = box_half_extents(ego_half[0], ego_half[1],
                                      abs(ego_heading[k]) + heading_margin)
            out[j, k, 0], out[j, k, 1] = le + lo, we + wo


@njit(cache=True)
def obstacle_halfplanes(form, pts, centers, boxes, stretch, sides, Sig_ego, Sig_obs, zq,
                        theta_min, active, out_n, out_rhs, out_gamma, gaps, out_axes):
    """Fill normals ``out_n`` (K, T, 2), right-hand sides ``out_rhs`` (K, T) and tightenings
    ``out_gamma`` (K, T, in m) for each obstacle slot j and step k.

    ``pts`` (T, 2) linearisation points (s, e_y); ``centers`` (K, T, 2) predicted obstacle
    centres; ``boxes`` (K, T, 2) Minkowski-sum box half extents (:func:`minkowski_boxes`),
    enclosed by ellipses of ``stretch`` (their semi-axes go to ``out_axes`` (K, T, 2));
    ``sides`` (K,) +1
    pass left / -1 pass right / 0 follow (stay ``gaps`` (K, T) m behind) / 2 ignore;
    ``Sig_ego`` (T, 2, 2); ``Sig_obs`` (K, T, 2, 2); ``zq`` =
    Phi^{-1}(p); inactive slots get a void row (n = 0, rhs = -1e9)."""
    K, T = centers.shape[0], centers.shape[1]
    S = np.empty((2, 2))
    n = np.empty(2)
    for j in range(K):
        for k in range(T):
            if not active[j] or sides[j] == 2:
                out_n[j, k, 0] = 0.0
                out_n[j, k, 1] = 0.0
                out_rhs[j, k] = -1e9
                out_gamma[j, k] = 0.0
                out_axes[j, k, 0], out_axes[j, k, 1] = 0.0, 0.0
                continue
            a, b = enclosing_ellipse_axes(boxes[j, k, 0], boxes[j, k, 1], stretch)
            out_axes[j, k, 0], out_axes[j, k, 1] = a, b
            so, eo = centers[j, k, 0], centers[j, k, 1]
            if sides[j] == 0:  # follow: -s >= -(s_o - half length - gap) + gamma
                gam = zq * sqrt(max(Sig_ego[k, 0, 0] + Sig_obs[j, k, 0, 0], 0.0))
                out_n[j, k, 0], out_n[j, k, 1] = -1.0, 0.0
                out_rhs[j, k] = -(so - boxes[j, k, 0] - gaps[j, k]) + gam
                out_gamma[j, k] = gam
                continue
            u = (pts[k, 0] - so) / a
            v = (pts[k, 1] - eo) / b
            rho = sqrt(u * u + v * v)
            side = sides[j]
            phi = side * atan2(v, u) if rho > 1e-9 else 0.5 * pi
            if phi < theta_min or phi > pi - theta_min:
                phi = theta_min if cos(phi) >= 0 else pi - theta_min
            th = side * phi
            ct, st = cos(th), sin(th)
            for r in range(2):
                for c in range(2):
                    S[r, c] = Sig_ego[k, r, c] + Sig_obs[j, k, r, c]
            if form == LINEAR:
                gx, gy = ct / a, st / b
                gn = sqrt(gx * gx + gy * gy)
                n[0], n[1] = gx / gn, gy / gn
                px, py = so + a * ct, eo + b * st
                gam = zq * quadratic_form_std(n, S)
                out_rhs[j, k] = n[0] * px + n[1] * py + gam
            else:
                rr = max(rho, 1.0)  # a point inside is pushed to the boundary
                px, py = so + a * rr * ct, eo + b * rr * st
                G0 = 1.0 - rr * rr
                gx, gy = -2.0 * rr * ct / a, -2.0 * rr * st / b  # grad G at (px, py)
                gn = sqrt(gx * gx + gy * gy)
                n[0], n[1] = -gx / gn, -gy / gn
                gam = zq * quadratic_form_std(n, S)  # = Phi^-1 sqrt(g^T S g) / |g|
                # G0 + g.(x - p) <= -gamma_G  <=>  n.x >= n.p + (G0 + gamma_G)/|g|
                out_rhs[j, k] = n[0] * px + n[1] * py + G0 / gn + gam
            out_n[j, k, 0], out_n[j, k, 1] = n[0], n[1]
            out_gamma[j, k] = gam


def choose_side(e_o: float, b: float, ey_ego: float, ey_min: float, ey_max: float,
                previous: int | None = None, hysteresis: float = 0.5) -> int:
    """Passing side of an obstacle: +1 left, -1 right.

    Rule: the room on each side is the free lateral width between the inflated ellipse and the
    road bound. Keep the previous side while it still has room (>= 0); else, or for a new
    obstacle, take the side the ego is already on if it has room, else the side with more
    room. A side with ``hysteresis`` m more room than the kept one makes the planner switch
    only when the kept side has none.
    """
    left = ey_max - (e_o + b)
    right = (e_o - b) - ey_min
    room = {1: left, -1: right}
    if previous is not None and room[previous] >= 0.0:
        return previous
    if previous is not None and room[-previous] > room[previous] + hysteresis:
        return -previous
    ego_side = 1 if ey_ego >= e_o else -1
    if abs(ey_ego - e_o) > 0.5 * b and room[ego_side] >= 0.0:
        return ego_side
    return 1 if left >= right else -1


CUT_IN_TIME = 2.0
"""How far ahead (s) a vehicle's lateral motion is extrapolated to see it cut in."""
CUT_IN_DECEL = 4.0
"""Deceleration (m/s^2) the ego may use to fall in behind a vehicle cutting in: one it cannot
match at this rate within the free distance is passed on a side instead."""


def traffic_side(ds: float, e_o: float, v_s: float, a: float, b: float, ey_ego: float,
                 ey_ref: float, v_ey: float = 0.0, v_ego: float = 0.0,
                 cut_in: bool = True) -> int | None:
    """Traffic rule before :func:`choose_side`: 0 = follow a moving vehicle ahead that occupies
    the target lane, when the ego overlaps it laterally or (a lane change into that lane, the
    vehicle in an open lane: ``cut_in``) can fall in behind it at ``CUT_IN_DECEL``, or that will
    occupy it within ``CUT_IN_TIME`` at its
    lateral speed ``v_ey`` (m/s; a merging or cutting-in vehicle is yielded to, not passed)
    when the ego (at ``v_ego``, m/s) can match its speed at ``CUT_IN_DECEL`` within the free
    distance ``ds - a``, and ``cut_in`` holds (the agent clears it for a vehicle merging from
    a lane that ends); 2 = ignore a vehicle behind in the ego's lane; None = no rule applies
    (pass on a side)."""
    overlaps_ego = abs(ey_ego - e_o) < b
    closing = max(v_ego - v_s, 0.0)
    behind_possible = closing * closing <= 2.0 * CUT_IN_DECEL * (ds - a)
    if v_s > 1.0 and ds > 0.0 and abs(ey_ref - e_o) < b and (
            overlaps_ego or (cut_in and behind_possible)):
        return 0  # the target lane's leader: followed in that lane, and during a lane change
    toward = ey_ref - e_o
    if cut_in and v_s > 1.0 and ds > 0.0 and toward * v_ey > 0.0 and behind_possible:
        e_soon = e_o + v_ey * min(CUT_IN_TIME, toward / v_ey)  # never past the target lane
        if abs(ey_ref - e_soon) < b and abs(ey_ego - e_soon) < b:
            return 0
    if ds < -0.5 * a and overlaps_ego:
        return 2
    return None
