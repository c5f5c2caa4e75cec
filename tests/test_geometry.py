"""True-body geometry: rectangle overlap and signed distance against highway-env's SAT and a
Minkowski-difference brute force; enclosing ellipses against the Minkowski sum."""

import math

import numpy as np
import pytest
from highway_env import utils
from scipy.spatial import ConvexHull

from smpc_gym.obstacles.geometry import (
    box_half_extents,
    ellipse_area_overhead,
    enclosing_ellipse_axes,
    rectangle_corners,
    rectangles_overlap,
    rectangles_signed_distance,
)

N_CASES = 3000
LENGTH, WIDTH = 4.8, 1.9


def _corners_ref(x, y, h, length, width):
    # Built as highway_env.vehicle.objects.RoadObject.polygon() does (without the closing point).
    pts = np.array([[-length / 2, -width / 2], [-length / 2, width / 2],
                    [length / 2, width / 2], [length / 2, -width / 2]]).T
    c, s = np.cos(h), np.sin(h)
    return (np.array([[c, -s], [s, c]]) @ pts).T + np.array([x, y])


def _polygon(rect):
    pts = _corners_ref(*rect)
    return np.vstack([pts, pts[0:1]])  # closed, first point repeated, as highway-env's


def _highway_intersecting(r1, r2):
    return bool(utils.are_polygons_intersecting(
        _polygon(r1), _polygon(r2), np.zeros(2), np.zeros(2))[0])


def _point_segment(p, a, b):
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def _brute_signed_distance(r1, r2):
    """Via the Minkowski difference D = conv{b_j - a_i}: overlap iff 0 is inside D."""
    a, b = _corners_ref(*r1), _corners_ref(*r2)
    hull = ConvexHull((b[None, :, :] - a[:, None, :]).reshape(-1, 2))
    offsets = hull.equations[:, 2]  # n . x + offset <= 0 inside, |n| = 1, so value at 0 = offset
    if np.all(offsets < 0):
        return -float(np.min(-offsets)), hull  # minus the penetration depth
    pts = hull.points
    origin = np.zeros(2)
    return min(_point_segment(origin, pts[i], pts[j]) for i, j in hull.simplices), hull


def _random_rect(rng, spread=6.0):
    return (rng.uniform(-spread, spread), rng.uniform(-spread, spread), rng.uniform(-np.pi, np.pi),
            rng.uniform(0.5, 8.0), rng.uniform(0.3, 3.0))


def _random_pairs(seed, n=N_CASES):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield _random_rect(rng), _random_rect(rng)


def _near_touching_pairs(seed, n=N_CASES, eps=1e-6):
    """Overlapping pairs pushed apart along their minimum translation to a gap of +-eps."""
    rng = np.random.default_rng(seed)
    made = 0
    while made < n:
        r1, r2 = _random_rect(rng, spread=2.0), _random_rect(rng, spread=2.0)
        signed, hull = _brute_signed_distance(r1, r2)
        if signed >= 0:
            continue
        depth = -signed
        normal = hull.equations[np.argmin(-hull.equations[:, 2]), :2]
        gap = eps if made % 2 else -eps
        shift = -(depth + gap) * normal
        yield r1, (r2[0] + shift[0], r2[1] + shift[1], *r2[2:]), gap
        made += 1


def test_rectangle_corners_ccw_and_match_highway_polygon():
    rng = np.random.default_rng(1)
    out = np.empty((4, 2))
    for _ in range(200):
        x, y, h, length, width = _random_rect(rng)
        c = rectangle_corners(x, y, h, length, width, out)
        assert c is out
        # shoelace area: positive (counter-clockwise) and equal to length * width
        area = 0.5 * sum(c[k, 0] * c[(k + 1) % 4, 1] - c[(k + 1) % 4, 0] * c[k, 1]
                         for k in range(4))
        assert area == pytest.approx(length * width, rel=1e-12)
        assert np.allclose(c.mean(axis=0), [x, y], atol=1e-12)
        assert np.linalg.norm(c[1] - c[0]) == pytest.approx(length, rel=1e-12)
        assert np.linalg.norm(c[2] - c[1]) == pytest.approx(width, rel=1e-12)
        # heading: first edge points along the heading
        assert np.allclose((c[1] - c[0]) / length, [np.cos(h), np.sin(h)], atol=1e-12)
        ref = _corners_ref(x, y, h, length, width)
        assert all(np.min(np.linalg.norm(ref - p, axis=1)) < 1e-12 for p in c)


def test_overlap_matches_highway_env_sat_random():
    n_over = 0
    for r1, r2 in _random_pairs(2):
        expected = _highway_intersecting(r1, r2)
        assert rectangles_overlap(*r1, *r2) == expected, (r1, r2)
        assert (rectangles_signed_distance(*r1, *r2) < 0) == expected, (r1, r2)
        n_over += expected
    assert 0.1 * N_CASES < n_over < 0.9 * N_CASES  # both outcomes well represented


def test_overlap_matches_highway_env_sat_near_touching():
    for r1, r2, gap in _near_touching_pairs(3):
        expected = gap < 0
        assert _highway_intersecting(r1, r2) == expected, (r1, r2, gap)
        assert rectangles_overlap(*r1, *r2) == expected, (r1, r2, gap)
        assert rectangles_signed_distance(*r1, *r2) == pytest.approx(gap, abs=1e-9)


def test_signed_distance_matches_minkowski_difference_brute_force():
    n_over = 0
    for r1, r2 in _random_pairs(4):
        expected, _ = _brute_signed_distance(r1, r2)
        got = rectangles_signed_distance(*r1, *r2)
        assert got == pytest.approx(expected, abs=1e-9), (r1, r2)
        # symmetric in the two rectangles
        assert rectangles_signed_distance(*r2, *r1) == pytest.approx(got, abs=1e-12)
        n_over += expected < 0
    assert 0.1 * N_CASES < n_over < 0.9 * N_CASES


def test_signed_distance_is_positive_beside_and_zero_when_touching():
    # Side by side with a 0.3 m gap, and exactly touching end to end.
    assert rectangles_signed_distance(0, 0, 0, LENGTH, WIDTH, 0, WIDTH + 0.3, 0, LENGTH,
                                      WIDTH) == pytest.approx(0.3, abs=1e-12)
    assert rectangles_signed_distance(0, 0, 0, LENGTH, WIDTH, LENGTH, 0.5, 0, LENGTH,
                                      WIDTH) == pytest.approx(0.0, abs=1e-12)
    assert not rectangles_overlap(0, 0, 0, 4.0, 2.0, 4.0, 0.5, 0, 4.0, 2.0)
    # Touching on the last SAT axis tested (the second box's normal): a box rotated 0.3 rad
    # resting its lowest corner exactly on an axis-aligned box's top side.
    r1 = math.sin(0.3) * 2.0 + math.cos(0.3) * 1.0  # lowest corner of the rotated box: y = -r1
    touch = (0, 0, 0.3, 4.0, 2.0, -1.0, -(r1 + 1.0), 0, 4.0, 2.0)
    assert not rectangles_overlap(*touch)
    assert rectangles_signed_distance(*touch) == pytest.approx(0.0, abs=1e-12)
    assert rectangles_signed_distance(*touch) >= 0.0
    # Same centre: depth = the smaller full size (width) of the two identical boxes.
    assert rectangles_signed_distance(0, 0, 0, LENGTH, WIDTH, 0, 0, 0, LENGTH,
                                      WIDTH) == pytest.approx(-WIDTH, abs=1e-12)


def test_corner_grazes():
    d = 0.01 / math.sqrt(2.0)
    # Corners 1 cm apart diagonally: distance 0.01, no overlap.
    gap = (0, 0, 0, LENGTH, WIDTH, LENGTH + d, WIDTH + d, 0, LENGTH, WIDTH)
    assert rectangles_signed_distance(*gap) == pytest.approx(0.01, abs=1e-12)
    assert not rectangles_overlap(*gap)
    # Corner overlap of 1 cm along x and 3 cm along y: depth = the smaller axis overlap.
    over = (0, 0, 0, LENGTH, WIDTH, LENGTH - 0.01, WIDTH - 0.03, 0, LENGTH, WIDTH)
    assert rectangles_signed_distance(*over) == pytest.approx(-0.01, abs=1e-12)
    assert rectangles_overlap(*over)
    over_y = (0, 0, 0, LENGTH, WIDTH, -(LENGTH - 0.04), WIDTH - 0.01, 0, LENGTH, WIDTH)
    assert rectangles_signed_distance(*over_y) == pytest.approx(-0.01, abs=1e-12)
    # A box rotated 0.2 rad whose lowest corner (local rear right) pokes 2 cm into the other's
    # top side, at the side's midpoint.
    h = 0.2
    xc = LENGTH / 2 * math.cos(h) - WIDTH / 2 * math.sin(h)
    yc = WIDTH / 2 - 0.02 + LENGTH / 2 * math.sin(h) + WIDTH / 2 * math.cos(h)
    corners = rectangle_corners(xc, yc, h, LENGTH, WIDTH, np.empty((4, 2)))
    assert np.allclose(corners[0], [0.0, WIDTH / 2 - 0.02], atol=1e-12)
    poke = (0, 0, 0, LENGTH, WIDTH, xc, yc, h, LENGTH, WIDTH)
    assert rectangles_signed_distance(*poke) == pytest.approx(-0.02, abs=1e-12)
    assert rectangles_overlap(*poke)
    # Lift it by 3 cm: a 1 cm gap.
    lifted = (0, 0, 0, LENGTH, WIDTH, xc, yc + 0.03, h, LENGTH, WIDTH)
    assert rectangles_signed_distance(*lifted) == pytest.approx(0.01, abs=1e-12)
    for r1, r2 in ((gap[:5], gap[5:]), (over[:5], over[5:]), (poke[:5], poke[5:]),
                   (lifted[:5], lifted[5:])):
        assert rectangles_signed_distance(*r1, *r2) == pytest.approx(
            _brute_signed_distance(r1, r2)[0], abs=1e-12)
        assert rectangles_overlap(*r1, *r2) == _highway_intersecting(r1, r2)


def test_box_half_extents_match_corners():
    rng = np.random.default_rng(5)
    for _ in range(200):
        _, _, h, length, width = _random_rect(rng)
        ref = _corners_ref(0.0, 0.0, h, length, width)
        ex, ey = box_half_extents(length / 2, width / 2, h)
        assert ex == pytest.approx(np.max(np.abs(ref[:, 0])), abs=1e-12)
        assert ey == pytest.approx(np.max(np.abs(ref[:, 1])), abs=1e-12)


@pytest.mark.parametrize("stretch", [1.01, 1.1, 1.25, math.sqrt(2.0), 1.7, 2.5, 6.0])
def test_enclosing_ellipse_contains_minkowski_sum(stretch):
    rng = np.random.default_rng(6)
    for _ in range(300):
        _, _, h1, l1, w1 = _random_rect(rng)
        _, _, h2, l2, w2 = _random_rect(rng)
        a_pts, b_pts = _corners_ref(0, 0, h1, l1, w1), _corners_ref(0, 0, h2, l2, w2)
        sums = (a_pts[:, None, :] + b_pts[None, :, :]).reshape(-1, 2)
        boundary = sums[ConvexHull(sums).vertices]
        e1, e2 = box_half_extents(l1 / 2, w1 / 2, h1), box_half_extents(l2 / 2, w2 / 2, h2)
        hx, hy = e1[0] + e2[0], e1[1] + e2[1]
        a, b = enclosing_ellipse_axes(hx, hy, stretch)
        assert np.all((boundary[:, 0] / a) ** 2 + (boundary[:, 1] / b) ** 2 <= 1 + 1e-12)
        # the box corners lie on the ellipse
        assert (hx / a) ** 2 + (hy / b) ** 2 == pytest.approx(1.0, abs=1e-12)


def test_ellipse_area_overhead_minimum_at_sqrt2():
    best = ellipse_area_overhead(2.4, 0.95, math.sqrt(2.0))
    assert best == pytest.approx(math.pi / 2, rel=1e-12)
    for stretch in np.linspace(1.001, 10.0, 2000):
        a, b = enclosing_ellipse_axes(2.4, 0.95, stretch)
        overhead = ellipse_area_overhead(2.4, 0.95, stretch)
        assert overhead == pytest.approx(math.pi * a * b / (4 * 2.4 * 0.95), rel=1e-12)
        assert overhead >= best - 1e-12
    for stretch in (1.0, 0.5):
        with pytest.raises(ValueError):
            enclosing_ellipse_axes(2.4, 0.95, stretch)
