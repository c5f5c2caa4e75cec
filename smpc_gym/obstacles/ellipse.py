"""Ellipse obstacles in the road-aligned frame (thesis eq. 3.16; docs/model.md, section
Truth geometry).

Semi-axis ``a`` lies along s, ``b`` along e_y. An obstacle's ellipse is INFLATED by the ego's
half length and half width, so the ego can be treated as a point (its CoG), as the thesis does.
"""

from __future__ import annotations

from math import sqrt

from numba import njit

_BISECT_ITERS = 60


@njit(cache=True)
def _bisect_root(r0, z0, z1, g):
    # Root of F(s) = (r0 z0/(s + r0))^2 + (z1/(s + 1))^2 - 1 on [z1 - 1, sqrt((r0 z0)^2 + z1^2) - 1]
    # (point-to-ellipse distance in normalised form, D. Eberly, "Distance from a point to an
    # ellipse, an ellipsoid, or a hyperellipsoid", 2013).
    n0 = r0 * z0
    s0 = z1 - 1.0
    s1 = 0.0 if g < 0 else sqrt(n0 * n0 + z1 * z1) - 1.0
    s = 0.0
    for _ in range(_BISECT_ITERS):
        s = 0.5 * (s0 + s1)
        if s == s0 or s == s1:
            break
        q0 = n0 / (s + r0)
        q1 = z1 / (s + 1.0)
        gg = q0 * q0 + q1 * q1 - 1.0
        if gg > 0:
            s0 = s
        elif gg < 0:
            s1 = s
        else:
            break
    return s


@njit(cache=True)
def _dist_first_quadrant(e0, e1, y0, y1):
    # Distance from (y0, y1) >= 0 to the ellipse boundary with semi-axes e0 >= e1 > 0.
    if y1 > 0:
        if y0 > 0:
            z0, z1 = y0 / e0, y1 / e1
            g = z0 * z0 + z1 * z1 - 1.0
            if g == 0.0:
                return 0.0
            r0 = (e0 / e1) ** 2
            sb = _bisect_root(r0, z0, z1, g)
            x0 = r0 * y0 / (sb + r0)
            x1 = y1 / (sb + 1.0)
            return sqrt((x0 - y0) ** 2 + (x1 - y1) ** 2)
        return abs(y1 - e1)
    num0 = e0 * y0
    den0 = e0 * e0 - e1 * e1
    if num0 < den0:
        xd0 = num0 / den0
        x0 = e0 * xd0
        x1 = e1 * sqrt(max(1.0 - xd0 * xd0, 0.0))
        return sqrt((x0 - y0) ** 2 + x1 * x1)
    return abs(y0 - e0)


@njit(cache=True)
def signed_distance(s, e_y, s_o, e_o, a, b):
    """Euclidean distance (m) from the point (s, e_y) to the boundary of the ellipse centred at
    (s_o, e_o) with semi-axes a (along s) and b (along e_y); negative inside."""
    y0, y1 = abs(s - s_o), abs(e_y - e_o)
    if a >= b:
        d = _dist_first_quadrant(a, b, y0, y1)
    else:
        d = _dist_first_quadrant(b, a, y1, y0)
    inside = (y0 / a) ** 2 + (y1 / b) ** 2 < 1.0
    return -d if inside else d


@njit(cache=True)
def ellipse_level(s, e_y, s_o, e_o, a, b):
    """G = 1 - ((s - s_o)/a)^2 - ((e_y - e_o)/b)^2 (thesis 3.16/3.22): > 0 inside, <= 0 outside."""
    return 1.0 - ((s - s_o) / a) ** 2 - ((e_y - e_o) / b) ** 2
