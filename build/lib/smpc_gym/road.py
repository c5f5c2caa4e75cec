"""Roads in the road-aligned frame: centre line with a piecewise-linear curvature profile,
lanes, and the e_y bounds of thesis eq. 3.8 (road edges minus the ego's half width and a margin).

``e_y = 0`` is the centre of the reference lane; lanes are numbered from the right
(lane 0 is the rightmost) and lane ``i`` is centred at ``(i - reference_lane) * lane_width``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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

    # --- geometry -------------------------------------------------------------------------
    @property
    def right_edge(self) -> float:
        """e_y of the right road edge (m)."""
        return -(self.reference_lane + 0.5) * self.lane_width

    @property
    def left_edge(self) -> float:
        """e_y of the left road edge (m)."""
        return (self.n_lanes - self.reference_lane - 0.5) * self.lane_width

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

