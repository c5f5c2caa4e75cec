"""One step's planner input as the planner uses it: the compiled pass's :class:`Scene`, the
road bounds ahead, the first guess of an episode, and the passing side of each obstacle
(remembered from step to step so that a plan does not switch sides on a nearly centred one)."""

from __future__ import annotations

import numpy as np

from ..obstacles.geometry import enclosing_ellipse_axes
from ..vehicle.dynamics import EY, NU, NX, VX, S
from .assemble import Scene
from .obstacle_constraints import choose_side, traffic_side
from .settings import PlannerInput, PlannerSettings


def road_bounds(inp: PlannerInput) -> tuple[np.ndarray, np.ndarray]:
    """The e_y bounds (m) along the road ahead (constant ``ey_min`` / ``ey_max`` without a
    preview), as float arrays of one grid."""
    if inp.ey_min_ahead is None or inp.ey_max_ahead is None:
        return np.array([float(inp.ey_min)]), np.array([float(inp.ey_max)])
    lo = np.asarray(inp.ey_min_ahead, dtype=float)
    hi = np.asarray(inp.ey_max_ahead, dtype=float)
    if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
        raise ValueError(f"ey_min_ahead and ey_max_ahead must be 1-D arrays of one length,"
                         f" got shapes {lo.shape} and {hi.shape}")
    return lo, hi


def scene_of(inp: PlannerInput, forecast_correlation: bool) -> Scene:
    """The step's input as the compiled pass reads it (arrays and floats of fixed types);
    the forecast error enters only with ``forecast_correlation``."""
    road_lo, road_hi = road_bounds(inp)
    if forecast_correlation and inp.forecast_error is not None:
        error = np.asarray(inp.forecast_error, dtype=float)
    else:
        error = np.zeros(0)
    return Scene(x0=np.asarray(inp.x0, float), u_prev=np.asarray(inp.u_prev, float),
                 obstacles=np.asarray(inp.obstacles, float),
                 wind_mean=np.asarray(inp.wind_mean, float),
                 wind_std=np.asarray(inp.wind_std, float), wind_ds=float(inp.wind_ds),
                 curvature=np.asarray(inp.curvature, float),
                 curvature_ds=float(inp.curvature_ds), road_lo=road_lo, road_hi=road_hi,
                 road_ds=float(inp.road_ds), ey_ref=float(inp.ey_ref),
                 v_ref=float(inp.v_ref), forecast_error=error)


def initial_guess(inp: PlannerInput, T: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The single-horizon algorithm's first guess (thesis 3.2): ``x0`` at step 0, then the
    reference line at the present speed (at least 1 m/s) over ``T`` steps of ``dt`` (s), zero
    inputs. States (T+1, 6), inputs (T, 2)."""
    X = np.zeros((T + 1, NX))
    v = max(inp.x0[VX], 1.0)
    X[:, VX] = v
    X[:, EY] = inp.ey_ref
    X[:, S] = v * dt * np.arange(T + 1)
    X[0] = inp.x0
    return X, np.zeros((T, NU))


class PassingSides:
    """The side each observed obstacle is passed on (+1 left, -1 right; 0 followed and 2 left
    alone under the traffic rules, :func:`~.obstacle_constraints.traffic_side`), kept from one
    step to the next: an obstacle found again where the last step predicted it keeps its side
    (:func:`~.obstacle_constraints.choose_side`)."""

    def __init__(self, settings: PlannerSettings, n_obstacles: int, dt: float):
        self.cfg, self.K, self.dt = settings, int(n_obstacles), float(dt)
        self.remembered: list[tuple[float, float, int]] = []
        """(s [m], e_y [m], side) of each obstacle passed at the last step, moved on by one
        step."""

    def reset(self) -> None:
        """Forget the sides (new episode)."""
        self.remembered = []

    def assign(self, inp: PlannerInput, s_shift: float) -> np.ndarray:
        """The sides (K,) for this step's obstacles; ``s_shift`` (m): how far the ego moved
        since the last step (s is measured from the ego)."""
        sides = np.ones(self.K)
        new: list[tuple[float, float, int]] = []
        for j in range(self.K):
            o = inp.obstacles[j]
            if o[0] < 0.5:
                continue
            s_o, e_o = o[1], inp.x0[EY] + o[2]
            if self.cfg.traffic:
                cut_in = True if inp.cut_in is None else bool(inp.cut_in[j])
                rule = traffic_side(s_o, e_o, o[3], o[5], o[6], inp.x0[EY], inp.ey_ref,
                                    o[4], inp.x0[VX], cut_in)
                if rule is not None:
                    sides[j] = rule
                    continue
            prev = None
            for ps, pe, side in self.remembered:
                if abs(ps - s_shift - s_o) < 6.0 and abs(pe - e_o) < 1.5:
                    prev = side
                    break
            b = enclosing_ellipse_axes(o[5], o[6], self.cfg.ellipse_stretch)[1]
            side = choose_side(e_o, b, inp.x0[EY], inp.ey_min, inp.ey_max, prev)
            sides[j] = side
            new.append((s_o + o[3] * self.dt, e_o + o[4] * self.dt, side))
        self.remembered = new
        return sides
