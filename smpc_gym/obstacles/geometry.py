"""True vehicle bodies: oriented rectangles, their exact signed distance, and enclosing ellipses.

The planner treats an obstacle as an ellipse inflated by the ego's size (``ellipse.py``); the
environment judges collisions on the TRUE bodies, oriented rectangles centred at (x, y) (m) with
heading (rad, counter-clockwise from +x), full length along the heading and full width (m).

Why the planner's ellipse is safe: the Minkowski sum of two rectangles lies inside the
axis-aligned box whose half extents are the sums of the two rectangles' bounding-box half
extents (``box_half_extents``), because the bounding box of a Minkowski sum is the sum of the
bounding boxes. An ellipse enclosing that box (``enclosing_ellipse_axes``) therefore encloses the
Minkowski sum, and since a rectangle is centrally symmetric, the ego body overlaps the obstacle
body only if the ego's centre lies in (obstacle body) + (ego body about its centre). So the ego's
centre outside the ellipse means the bodies cannot overlap. The price is the area overhead
``ellipse_area_overhead``, at least pi/2 (stretch sqrt(2), the Loewner-John ellipse of the box).
"""

from __future__ import annotations

from math import cos, pi, sin, sqrt

from numba import njit


@njit(cache=True)
def rectangle_corners(x, y, heading, length, width, out):
    """Fill out (4, 2) with the corners (m), counter-clockwise from rear right, of the rectangle
    centred at (x, y) (m) with heading (rad), full length along the heading and full width (m).
    Returns out."""
    c, s = cos(heading), sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    # Local (along, across) corners: (-,-), (+,-), (+,+), (-,+) -- counter-clockwise.
    for k in range(4):
        px = hl if k == 1 or k == 2 else -hl
        py = hw if k >= 2 else -hw
        out[k, 0] = x + c * px - s * py
        out[k, 1] = y + s * px + c * py
    return out


@njit(cache=True)
def _axis_overlap(nx, ny, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2):
    # Overlap (m) of the two rectangles' projections on the unit axis (nx, ny); d = centre 2 - 1.
    r1 = hl1 * abs(c1 * nx + s1 * ny) + hw1 * abs(c1 * ny - s1 * nx)
    r2 = hl2 * abs(c2 * nx + s2 * ny) + hw2 * abs(c2 * ny - s2 * nx)
    return r1 + r2 - abs(dx * nx + dy * ny)


@njit(cache=True)
def _min_sat_overlap(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    # Minimum over the 4 edge normals of the projection overlap (m); <= 0 means separated.
    c1, s1, c2, s2 = cos(h1), sin(h1), cos(h2), sin(h2)
    hl1, hw1, hl2, hw2 = 0.5 * l1, 0.5 * w1, 0.5 * l2, 0.5 * w2
    dx, dy = x2 - x1, y2 - y1
    m = _axis_overlap(c1, s1, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2)
    m = min(m, _axis_overlap(-s1, c1, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2))
    m = min(m, _axis_overlap(c2, s2, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2))
    m = min(m, _axis_overlap(-s2, c2, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2))
    return m


@njit(cache=True)
def _vertices_to_box(xa, ya, ca, sa, hla, hwa, xb, yb, cb, sb, hlb, hwb):
    # Min distance (m) from the 4 vertices of rectangle A to the solid rectangle B.
    rx, ry = xa - xb, ya - yb
    best = 1e300
    for k in range(4):
        px = hla if k == 1 or k == 2 else -hla
        py = hwa if k >= 2 else -hwa
        vx = rx + ca * px - sa * py
        vy = ry + sa * px + ca * py
        # Vertex in B's frame, then distance to the axis-aligned box [-hlb, hlb] x [-hwb, hwb].
        ex = max(abs(cb * vx + sb * vy) - hlb, 0.0)
        ey = max(abs(cb * vy - sb * vx) - hwb, 0.0)
        best = min(best, ex * ex + ey * ey)
    return sqrt(best)


@njit(cache=True)
def rectangles_signed_distance(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    """Signed distance (m) between two rectangles (centre (m), heading (rad), full length and
    width (m) each): the Euclidean distance when disjoint (min over vertex-to-edge distances
    both ways), minus the penetration depth (minimum translation distance, by the separating-
    axis theorem over the 4 edge normals) when they overlap, 0 when touching. Allocation-free."""
    m = _min_sat_overlap(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2)
    if m > 0.0:
        return -m
    c1, s1, c2, s2 = cos(h1), sin(h1), cos(h2), sin(h2)
    hl1, hw1, hl2, hw2 = 0.5 * l1, 0.5 * w1, 0.5 * l2, 0.5 * w2
    d12 = _vertices_to_box(x1, y1, c1, s1, hl1, hw1, x2, y2, c2, s2, hl2, hw2)
    d21 = _vertices_to_box(x2, y2, c2, s2, hl2, hw2, x1, y1, c1, s1, hl1, hw1)
    return min(d12, d21)


@njit(cache=True)
def rectangles_overlap(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    """True if the two rectangles (as in ``rectangles_signed_distance``) overlap with positive
    depth (signed distance < 0); touching is not overlapping. Direct separating-axis test."""
    c1, s1, c2, s2 = cos(h1), sin(h1), cos(h2), sin(h2)
    hl1, hw1, hl2, hw2 = 0.5 * l1, 0.5 * w1, 0.5 * l2, 0.5 * w2
    dx, dy = x2 - x1, y2 - y1
    if _axis_overlap(c1, s1, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2) <= 0.0:
        return False
    if _axis_overlap(-s1, c1, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2) <= 0.0:
        return False
    if _axis_overlap(c2, s2, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2) <= 0.0:
        return False
    return _axis_overlap(-s2, c2, dx, dy, c1, s1, hl1, hw1, c2, s2, hl2, hw2) > 0.0


@njit(cache=True)
def box_half_extents(half_l, half_w, heading):
    """Half extents (m) along x and y of the axis-aligned bounding box of a rectangle with half
    length half_l and half width half_w (m) rotated by heading (rad)."""
    c, s = abs(cos(heading)), abs(sin(heading))
    return half_l * c + half_w * s, half_l * s + half_w * c


@njit(cache=True)
def enclosing_ellipse_axes(half_l, half_w, stretch):
    """Semi-axes (a, b) (m) of the axis-aligned ellipse through the corners (+-half_l, +-half_w)
    of a box: a = stretch * half_l, b = half_w / sqrt(1 - 1/stretch^2), stretch > 1. The ellipse
    contains the box; stretch = sqrt(2) gives the minimum-area (Loewner-John) ellipse."""
    if not stretch > 1.0:
        raise ValueError("stretch must be > 1")
    return stretch * half_l, half_w / sqrt(1.0 - 1.0 / (stretch * stretch))


@njit(cache=True)
def ellipse_area_overhead(half_l, half_w, stretch):
    """Area of the enclosing ellipse (``enclosing_ellipse_axes``) over the box's area,
    pi a b / (4 half_l half_w); pi/2 at the minimum, stretch = sqrt(2)."""
    a, b = enclosing_ellipse_axes(half_l, half_w, stretch)
    return pi * a * b / (4.0 * half_l * half_w)
