"""Roads in the road-aligned frame: centre line with a piecewise-linear curvature profile,
lanes, and the e_y bounds of thesis eq. 3.8 (road edges minus the ego's half width and a margin).

``e_y = 0`` is the centre of the reference lane; lanes are numbered from the right
(lane 0 is the rightmost) and lane ``i`` is centred at ``(i - reference_lane) * lane_width``.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, floor, sin

import numpy as np
from numba import njit

WORLD_DS = 0.5
"""Spacing of the centre-line pose table (m): chord error kappa ds^2 / 8 < 1e-4 m."""


@dataclass(frozen=True)
class RoadSpec:
    """Geometry of a road."""

    n_lanes: int = 2
    """Number of lanes (>= 1)."""
    lane_width: float = 3.5
    """Lane width (m)."""
    reference_lane: int = 0
    """Lane whose centre is e_y = 0 (0 = rightmost)."""
    curvature_s: tuple[float, ...] = (0.0,)
    """Knots of the curvature profile along s (m), increasing."""
    curvature: tuple[float, ...] = (0.0,)
    """Curvature at the knots (1/m, + turning left); linear in between, held outside."""
    margin: float = 0.2
    """Safety margin between the ego's side and the road edge in the e_y bounds (m)."""
    edges_s: tuple[float, ...] = ()
    """Optional knots along s (m, increasing) of a varying road width: lanes that start or
    end (an on-ramp's merge lane, a lane drop). Empty: the edges of the ``n_lanes`` lanes."""
    edges_right: tuple[float, ...] = ()
    """e_y of the right road edge at ``edges_s`` (m); linear in between, held outside."""
    edges_left: tuple[float, ...] = ()
    """e_y of the left road edge at ``edges_s`` (m)."""

    def __post_init__(self) -> None:
        if int(self.n_lanes) != self.n_lanes or self.n_lanes < 1:
            raise ValueError(f"road.n_lanes must be an integer >= 1, got {self.n_lanes!r}")
        if not (np.isfinite(self.lane_width) and 2.0 <= self.lane_width <= 10.0):
            raise ValueError(f"road.lane_width must be in [2, 10] m, got {self.lane_width!r}")
        if not 0 <= self.reference_lane < self.n_lanes:
            raise ValueError(f"road.reference_lane must be in [0, {self.n_lanes - 1}], got "
                             f"{self.reference_lane!r}")
        ks, kv = np.asarray(self.curvature_s, float), np.asarray(self.curvature, float)
        if ks.ndim != 1 or ks.shape != kv.shape or ks.size == 0:
            raise ValueError("road.curvature_s and road.curvature must be equal-length sequences")
        if not (np.all(np.isfinite(ks)) and np.all(np.isfinite(kv))):
            raise ValueError("road curvature knots must be finite")
        if np.any(np.diff(ks) <= 0):
            raise ValueError(
                f"road.curvature_s must be strictly increasing, got {self.curvature_s}")
        if np.any(np.abs(kv) > 0.05):
            raise ValueError("road.curvature must satisfy |kappa| <= 0.05 1/m (radius >= 20 m)")
        if self.margin < 0:
            raise ValueError(f"road.margin must be >= 0, got {self.margin!r}")
        es, er, el = (np.asarray(v, float) for v in (self.edges_s, self.edges_right,
                                                      self.edges_left))
        if not (es.shape == er.shape == el.shape) or es.ndim != 1:
            raise ValueError("road.edges_s, road.edges_right and road.edges_left must be "
                             "equal-length sequences")
        if es.size:
            if np.any(np.diff(es) <= 0) or not np.all(np.isfinite(np.r_[es, er, el])):
                raise ValueError(f"road.edges_s must be finite and strictly increasing, got "
                                 f"{self.edges_s}")
            if np.any(er < self.right_edge - 1e-9) or np.any(el > self.left_edge + 1e-9) or \
                    np.any(el - er < 2.0):
                raise ValueError(
                    f"road edges must lie within the {self.n_lanes} lanes' edges "
                    f"[{self.right_edge}, {self.left_edge}] m and >= 2 m apart")

    # --- geometry -------------------------------------------------------------------------
    @property
    def right_edge(self) -> float:
        """e_y of the right road edge (m)."""
        return -(self.reference_lane + 0.5) * self.lane_width

    @property
    def left_edge(self) -> float:
        """e_y of the left road edge (m)."""
        return (self.n_lanes - self.reference_lane - 0.5) * self.lane_width

    def edge_table(self) -> np.ndarray:
        """(E, 3) rows (s, right edge, left edge) (m) for the compiled step: the edge profile,
        or one row of the constant edges."""
        if not self.edges_s:
            return np.array([[0.0, self.right_edge, self.left_edge]])
        return np.column_stack([self.edges_s, self.edges_right, self.edges_left]).astype(float)

    def edges_at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(right, left) road edges at s (m)."""
        tab = self.edge_table()
        return np.interp(s, tab[:, 0], tab[:, 1]), np.interp(s, tab[:, 0], tab[:, 2])

    def lane_center(self, lane: int) -> float:
        """e_y of a lane's centre (m)."""
        if not 0 <= lane < self.n_lanes:
            raise ValueError(f"lane must be in [0, {self.n_lanes - 1}], got {lane}")
        return (lane - self.reference_lane) * self.lane_width

    def lane_of(self, e_y: float) -> int:
        """Index of the lane containing e_y (clipped to the road)."""
        i = int(np.floor((e_y - self.right_edge) / self.lane_width))
        return min(max(i, 0), self.n_lanes - 1)

    def bounds(self, half_width: float) -> tuple[float, float]:
        """CoG bounds (e_y,min, e_y,max) of eq. 3.8: edges minus half width and margin (m)."""
        d = half_width + self.margin
        return self.right_edge + d, self.left_edge - d

    def world_table(self, length: float = 6000.0) -> np.ndarray:
        """Centre-line pose (x, y, theta) (m, m, rad) at s = 0, WORLD_DS, ..., ``length``: the
        road-aligned frame placed in a Cartesian world (theta = integral of kappa). A straight
        road gives a (1, 3) table: its road frame is the world (:func:`road_to_world`)."""
        ks, kv = self.knots()
        if not np.any(kv != 0.0):
            return np.zeros((1, 3))
        s = np.arange(0.0, length + WORLD_DS, WORLD_DS)
        fine = np.linspace(0.0, s[-1], 4 * (s.size - 1) + 1)  # Simpson on quarter steps
        kap = np.interp(fine, ks, kv)
        h = fine[1] - fine[0]
        theta = np.concatenate([[0.0], np.cumsum(0.5 * h * (kap[1:] + kap[:-1]))])
        out = np.zeros((s.size, 3))
        for col, f in ((0, np.cos(theta)), (1, np.sin(theta))):
            seg = h / 3.0 * (f[0:-2:2] + 4.0 * f[1:-1:2] + f[2::2])  # per half step pair
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            out[:, col] = cum[::2]
        out[:, 2] = theta[::4]
        return out

    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """Curvature knots as float arrays for the compiled kernels."""
        return np.asarray(self.curvature_s, float), np.asarray(self.curvature, float)

    def curvature_at(self, s: np.ndarray | float) -> np.ndarray:
        """kappa(s) (1/m)."""
        ks, kv = self.knots()
        return np.interp(s, ks, kv)

    def curvature_slope_at(self, s: np.ndarray | float) -> np.ndarray:
        """d kappa / d s (1/m^2), zero outside the knots."""
        ks, kv = self.knots()
        if ks.size < 2:
            return np.zeros_like(np.asarray(s, float))
        slope = np.diff(kv) / np.diff(ks)
        idx = np.clip(np.searchsorted(ks, s, side="right") - 1, 0, slope.size - 1)
        inside = (np.asarray(s) > ks[0]) & (np.asarray(s) < ks[-1])
        return np.where(inside, slope[idx], 0.0)



@njit(cache=True)
def road_to_world(s, e_y, e_psi, table, ds):
    """World pose (x, y, heading) (m, m, rad) of a road-frame pose (s, e_y, e_psi), with the
    centre line of :meth:`RoadSpec.world_table` (linear between samples; straight beyond its
    ends). A (1, 3) table is a straight road: the pose is returned unchanged."""
    n = table.shape[0]
    if n < 2:
        return s, e_y, e_psi
    end = (n - 1) * ds
    if s <= 0.0 or s >= end:
        i = 0 if s <= 0.0 else n - 1
        th = table[i, 2]
        d = s - i * ds
        x, y = table[i, 0] + cos(th) * d, table[i, 1] + sin(th) * d
    else:
        i = min(int(floor(s / ds)), n - 2)
        t = s / ds - i
        x = table[i, 0] + t * (table[i + 1, 0] - table[i, 0])
        y = table[i, 1] + t * (table[i + 1, 1] - table[i, 1])
        th = table[i, 2] + t * (table[i + 1, 2] - table[i, 2])
    return x - sin(th) * e_y, y + cos(th) * e_y, th + e_psi
