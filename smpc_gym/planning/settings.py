"""What the planner is told and what it returns: its settings (one docstring per field, as
do-mpc's settings), the input of one control step, and the plan."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NoReturn

import numpy as np

from ..vehicle.dynamics import NU, NX
from ..vehicle.noise import check_sigma
from .backends import solver_names
from .obstacle_constraints import LINEAR, QUADRATIC
from .qp import QPWeights

FORMS = {"linear": LINEAR, "quadratic": QUADRATIC}
MODELS = ("ltv", "lpv", "ltv_euler", "lpv_euler")
LINEARISATIONS = ("rollout", "guess")
FALLBACKS = ("lower_p", "brake")


@dataclass(frozen=True)
class PlannerSettings:
    """Settings of the (S)MPC planner; one docstring per field. A value out of its field's
    range is refused at construction (ValueError naming the field, the value and what is
    allowed), so every planner, however built, runs on checked settings."""

    horizon: int = 80
    """Prediction horizon T (steps of the control step dt)."""
    p: float = 0.9
    """Risk parameter p in [0.5, 1): chance constraints hold with probability >= p."""
    form: str = "linear"
    """Obstacle constraint form: "linear" (eq. 3.21-3.23) or "quadratic" (eq. 3.15-3.20)."""
    model: str = "ltv"
    """Prediction model: "ltv" (exact Jacobian along the guess) or "lpv" (thesis eq. 3.6),
    discretised exactly (zero-order hold, the plant's input hold); "ltv_euler" / "lpv_euler"
    discretise by forward Euler as the thesis's eq. 3.7, kept to reproduce the thesis (how far
    its mean drifts from the plant: docs/model.md, section Discretisation)."""
    linearisation: str = "rollout"
    """Where the LTV models are linearised: "rollout" (along the nonlinear plant model rolled
    out from the measured state under the guessed inputs and the forecast mean, with the
    affine term of each step taken from that rollout, so that the plan's nominal with the
    guessed inputs is the nonlinear prediction) or "guess" (at the guessed states themselves:
    the shifted previous plan, whose error against the plant grows along the horizon)."""
    feedback: bool = True
    """Propagate Sigma under a stabilising LQR feedback (closed-loop prediction); False is the
    thesis's open-loop eq. 3.14."""
    wind_aware: bool = True
    """Use the wind forecast (mean as known disturbance, std in Sigma); False: forecast-blind."""
    forecast_correlation: bool = True
    """Propagate the wind-forecast errors as correlated states (bias, trend, AR(1)
    turbulence, location; docs/model.md, section Covariance propagation) when the
    forecast's error model is known (``PlannerInput.forecast_error``); False: an independent
    term per step (the thesis)."""
    noise_scale: float = 1.0
    """Multiplier on the model-mismatch covariance Sigma_w (0 disables it)."""
    sigma_w: tuple[tuple[float, ...], ...] | None = None
    """Explicit 6x6 Sigma_w; default: the shipped estimate for the planner's vehicle and dt."""
    bias_correction: bool = False
    """Add the fitted mismatch mean mu to the prediction (thesis 3.1.8)."""
    iterations: int = 1
    """Receding horizon: linearise-and-solve iterations per control step (1 = real-time
    iteration)."""
    sh_max_iterations: int = 15
    """Single horizon: maximum iterations per phase (nominal, then tightened)."""
    sh_tolerance: float = 0.05
    """Single horizon: stop when no planned (s, e_y) point moves more than this (m)."""
    a_lat_max: float = 4.0
    """Comfort bound on the planned lateral acceleration |vx r| (m/s^2), soft."""
    ellipse_stretch: float = 2.0
    """Obstacle ellipse through the corners of the box holding the Minkowski sum of the two
    bodies: a = stretch * box half length, b = box half width / sqrt(1 - 1/stretch^2)
    (stretch > 1; sqrt(2) gives the minimum-area ellipse, larger values a longer and narrower
    one: 2 gives b = 2 / sqrt(3) box half widths)."""
    heading_margin: float = 0.01
    """Added to the ego's predicted |heading| when sizing its body in the box (rad)."""
    theta_min_deg: float = 20.0
    """Passing-side clamp of the linearisation angle (deg), see obstacle_constraints."""
    weights: QPWeights = field(default_factory=QPWeights)
    """QP cost weights."""
    solver: str = "hybrid"
    """QP solver: "hybrid" (OSQP within its ADMM budget ``receding_max_iter``, then PIQP only on
    solves where a constraint is off by more than ``refine_tolerance``: every plan within
    ``refine_tolerance``; PIQP alone, OSQP asked on every 8th solve, while an average of OSQP's
    recent successes is below ``hybrid_skip_below``), "osqp" (ADMM at ``eps``, refined by more ADMM
    iterations, ``refine_max_iter``), "piqp" (PIQP's sparse interior point alone on the same QP,
    exact to ``exact_eps``; PIQP has no warm start) or "daqp" (DAQP's dual active set on the
    condensed QP, states eliminated, warm-started from the shifted active set; exact; PIQP on the
    full QP where a slack is needed), or any solver registered with
    :func:`smpc_gym.registry.register_solver`. Every solver gives the same Plan, statuses and
    fallback chain (docs/performance.md: the step time per solver, and why "hybrid" is the
    default)."""
    exact_eps: float = 1e-8
    """PIQP's absolute tolerance (its relative one is a tenth of it)."""
    eps: float = 1e-3
    """OSQP absolute and relative tolerance (receding horizon)."""
    sh_eps: float = 1e-4
    """OSQP tolerance of the single-horizon algorithm (an offline plan, or an episode's first),
    tighter than ``eps`` so a converged plan's clearance does not depend on where ADMM stopped."""
    max_iter: int = 4000
    """OSQP iteration limit (single horizon)."""
    receding_max_iter: int = 40
    """OSQP iteration budget of a receding-horizon solve at ``eps``; the refinement below may
    add iterations (docs/performance.md: the iterations a warm-started solve takes)."""
    refine_tolerance: float = 0.01
    """Largest constraint violation (m; rad, m/s for other rows) a plan may keep: beyond it
    the solver refines (solver "osqp": more ADMM iterations, up to ``refine_max_iter``; solver
    "hybrid": one PIQP solve). OSQP's relative tolerance alone does not bound the violation
    of the tightened obstacle rows, and a violated row costs closed-loop margin
    (docs/performance.md, section Solver accuracy and the closed-loop margin)."""
    hybrid_skip_below: float = 0.2
    """Solver "hybrid": while an exponential average of OSQP's successes (meeting
    ``refine_tolerance``; weight 0.2 on the latest solve, 1 at an episode's start) is below
    this, PIQP answers alone and OSQP is asked on every 8th solve only. 0: OSQP is asked
    first on every solve."""
    refine_max_iter: int = 500
    """Solver "osqp": ADMM iterations a solve may add to meet ``refine_tolerance``. 0: no
    refinement (the real-time preset ``smpc_realtime``): a converged solve is used as OSQP
    returns it at ``eps`` (absolute and relative, so its violation is not bounded by
    ``refine_tolerance``), and a solve stopped by its iteration budget only if every row holds
    to ``slack_tolerance`` ("inexact" in the solver counts). "hybrid" refines by one PIQP
    solve instead."""
    slack_tolerance: float = 0.05
    """Plans whose constraint slack exceeds this (m) are "soft" and trigger the fallback."""
    fallback: tuple[str, ...] = ("lower_p", "brake")
    """Fallback chain: "lower_p" re-solves a soft plan's problem at the levels of
    ``fallback_ps`` below p, highest first, and uses the first plan that needs no slack (else
    the one that needs least, if less than the soft plan's); "brake" (no solution at all)
    brakes at the jerk limit and steers by the LQR lane keeper toward the reference."""
    fallback_ps: tuple[float, ...] = (0.8, 0.6, 0.5)
    """The risk levels "lower_p" tries (those below ``p``), each in [0.5, 1); ``(0.5,)``
    falls straight to the deterministic MPC. ``Plan.p_used`` is the level a plan ran at."""
    traffic: bool = False
    """Traffic rules (highway scenes): follow a moving vehicle ahead in the target lane with
    ``time_gap`` instead of passing it, ignore vehicles behind in the ego's lane; the agent
    then also picks the target lane (overtaking). False: the thesis's pass-on-a-side rule."""
    time_gap: float = 1.0
    """Traffic: following time gap behind a leader (s), on top of the inflated ellipse."""

    def __post_init__(self) -> None:
        """Refuse a value out of its field's range with a ValueError naming the field, the
        value and what is allowed; lists (YAML) become the tuples the fields hold, whole floats
        the ints."""
        if not (_integer(self.horizon) and 2 <= self.horizon <= 400):
            _refuse("horizon", self.horizon, "an integer in [2, 400] (steps)")
        object.__setattr__(self, "horizon", int(self.horizon))
        if not (_real(self.p) and 0.5 <= self.p < 1.0):
            _refuse("risk parameter p", self.p, "in [0.5, 1)")
        for name, choices in (("form", FORMS), ("model", MODELS),
                              ("linearisation", LINEARISATIONS), ("solver", solver_names())):
            v = getattr(self, name)
            if not (isinstance(v, str) and v in choices):
                _refuse(name, v, f"one of {list(choices)}")
        for name in ("feedback", "wind_aware", "forecast_correlation", "bias_correction",
                     "traffic"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                _refuse(name, getattr(self, name), "True or False")
        if not (_real(self.noise_scale) and self.noise_scale >= 0):
            _refuse("noise_scale", self.noise_scale, "a finite number >= 0")
        if self.sigma_w is not None:
            object.__setattr__(self, "sigma_w", _covariance(self.sigma_w))
        for name, least in (("iterations", 1), ("sh_max_iterations", 1), ("max_iter", 10),
                            ("receding_max_iter", 1), ("refine_max_iter", 0)):
            v = getattr(self, name)
            if not (_integer(v) and v >= least):
                _refuse(name, v, f"an integer >= {least}")
            object.__setattr__(self, name, int(v))
        if not (_real(self.sh_tolerance) and self.sh_tolerance > 0):
            _refuse("sh_tolerance", self.sh_tolerance, "a distance > 0 (m)")
        if not (_real(self.a_lat_max) and self.a_lat_max > 0):
            _refuse("a_lat_max", self.a_lat_max, "a positive acceleration (m/s^2)")
        if not (_real(self.ellipse_stretch) and 1.05 <= self.ellipse_stretch <= 10.0):
            _refuse("ellipse_stretch", self.ellipse_stretch, "in [1.05, 10]")
        if not (_real(self.heading_margin) and 0.0 <= self.heading_margin <= 0.5):
            _refuse("heading_margin", self.heading_margin, "in [0, 0.5] rad")
        if not (_real(self.theta_min_deg) and 0 < self.theta_min_deg < 90):
            _refuse("theta_min_deg", self.theta_min_deg, "in (0, 90) degrees")
        _check_weights(self.weights)
        for name in ("exact_eps", "eps", "sh_eps"):
            v = getattr(self, name)
            if not (_real(v) and 1e-9 <= v <= 1e-1):
                _refuse(name, v, "a tolerance in [1e-9, 0.1]")
        if not (_real(self.slack_tolerance) and self.slack_tolerance > 0):
            _refuse("slack_tolerance", self.slack_tolerance, "a distance > 0 (m)")
        if not (_real(self.refine_tolerance)
                and 0.0 < self.refine_tolerance <= self.slack_tolerance):
            _refuse("refine_tolerance", self.refine_tolerance,
                    f"in (0, slack_tolerance = {self.slack_tolerance}] (m)")
        if not (_real(self.hybrid_skip_below) and 0.0 <= self.hybrid_skip_below < 1.0):
            _refuse("hybrid_skip_below", self.hybrid_skip_below, "a success rate in [0, 1)")
        fallback = _sequence(self.fallback)
        if fallback is None or not all(isinstance(f, str) and f in FALLBACKS for f in fallback):
            _refuse("fallback", self.fallback, f"a tuple of {' / '.join(map(repr, FALLBACKS))}")
        object.__setattr__(self, "fallback", fallback)
        levels = _sequence(self.fallback_ps)
        if not levels or not all(_real(q) and 0.5 <= q < 1.0 for q in levels):
            _refuse("fallback_ps", self.fallback_ps,
                    "a non-empty tuple of risk levels in [0.5, 1)")
        object.__setattr__(self, "fallback_ps", levels)
        if not (_real(self.time_gap) and 0.0 <= self.time_gap <= 5.0):
            _refuse("time_gap", self.time_gap, "in [0, 5] s")


def _refuse(name: str, value: object, allowed: str) -> NoReturn:
    raise ValueError(f"{name} must be {allowed}, got {value!r}")


def _real(v: object) -> bool:
    """A finite real number (not a bool, not a string)."""
    return (isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, (bool, np.bool_)) and bool(np.isfinite(v)))


def _integer(v: object) -> bool:
    """A whole number (an int, or a float without a fraction)."""
    return _real(v) and float(v).is_integer()  # type: ignore[arg-type]


def _sequence(v: object) -> tuple | None:
    """A tuple or list as a tuple; None for anything else (a string included)."""
    return tuple(v) if isinstance(v, (tuple, list)) else None


def _covariance(v: object) -> tuple[tuple[float, ...], ...]:
    """``sigma_w`` as a tuple of 6 rows, refused unless finite, symmetric and positive
    semidefinite (the tolerances of ``check_sigma``, which the shipped estimates pass)."""
    allowed = "None or a finite symmetric positive semidefinite 6x6 matrix"
    try:
        sw = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        _refuse("sigma_w", v, allowed)
    if sw.shape != (6, 6):
        raise ValueError(f"sigma_w must be {allowed}, got shape {sw.shape}")
    try:
        check_sigma(np.zeros(6), sw)
    except ValueError:
        if not np.all(np.isfinite(sw)):
            got = "a NaN or inf entry"
        elif not np.allclose(sw, sw.T, rtol=1e-9, atol=1e-12 * float(np.abs(sw).max())):
            got = "an asymmetric matrix"
        else:
            got = f"smallest eigenvalue {float(np.linalg.eigvalsh(sw).min()):.3g}"
        raise ValueError(f"sigma_w must be {allowed}, got {got}") from None
    return tuple(tuple(float(x) for x in row) for row in sw)


def _check_weights(w: object) -> None:
    """``weights``: a QPWeights of finite non-negative entries (the slack penalties > 0), of
    the lengths of the state (6) and input (2) vectors."""
    if not isinstance(w, QPWeights):
        _refuse("weights", w, "a QPWeights")
    for name, n in (("q", NX), ("r", NU), ("rd", NU)):
        v = getattr(w, name)
        if not (isinstance(v, (tuple, list)) and len(v) == n
                and all(_real(x) and x >= 0 for x in v)):
            _refuse(f"weights.{name}", v, f"{n} finite numbers >= 0")
    if not (_real(w.q_terminal) and w.q_terminal >= 0):
        _refuse("weights.q_terminal", w.q_terminal, "a finite number >= 0")
    for name in ("slack_linear", "slack_quadratic"):
        v = getattr(w, name)
        if not (_real(v) and v > 0):
            _refuse(f"weights.{name}", v, "a finite penalty > 0")


@dataclass
class PlannerInput:
    """What the planner knows at one control step, in its frame (s = 0 at the ego)."""

    x0: np.ndarray
    """Measured state [vx, vy, r, e_psi, e_y, 0]."""
    u_prev: np.ndarray
    """Input applied last [delta_f, a_x]."""
    obstacles: np.ndarray
    """(K, 10) slots as in the observation layout, positions relative to the ego."""
    wind_mean: np.ndarray
    """(H,) forecast lateral wind (m/s): with ``wind_ds`` > 0 the wind met at ds = i wind_ds
    ahead (the planner samples it at its predicted positions); with ``wind_ds`` = 0 the wind
    of control step j (t = j dt), held after the last."""
    wind_std: np.ndarray
    """(H,) its std (m/s), on the same grid."""
    ey_min: float
    """e_y lower bound of the CoG at the ego (m, eq. 3.8)."""
    ey_max: float
    """e_y upper bound of the CoG at the ego (m)."""
    ey_ref: float
    """e_y of the reference (m)."""
    v_ref: float
    """Reference speed (m/s)."""
    curvature: np.ndarray
    """Curvature samples ahead (1/m) at ds = 0, curvature_ds, ..."""
    curvature_ds: float = 5.0
    """Spacing of the curvature samples (m)."""
    wind_ds: float = 0.0
    """Spacing of the forecast's position grid (m); 0: the forecast is indexed by step."""
    ey_min_ahead: np.ndarray | None = None
    """e_y lower bounds along the road ahead at ds = i road_ds (m): the planner applies the
    bound at each predicted s_k (eq. 3.8 with s-varying bounds); None: ``ey_min`` everywhere."""
    ey_max_ahead: np.ndarray | None = None
    """e_y upper bounds along the road ahead (m), as ``ey_min_ahead``."""
    road_ds: float = 5.0
    """Spacing of ``ey_min_ahead`` / ``ey_max_ahead`` (m)."""
    cut_in: np.ndarray | None = None
    """(K,) per obstacle slot: whether the traffic rule yields to it when it cuts into the
    target lane (False for a vehicle merging from a lane that ends, which is passed on a
    side); None: every slot."""
    ey_brake: float | None = None
    """e_y (m) the braking fallback steers toward (in traffic: the nearest open lane's
    centre); None: ``ey_ref``."""
    forecast_error: np.ndarray | None = None
    """Error model of the wind forecast, (bias std m/s, trend std m/s per s, turbulence std
    m/s, AR(1) coefficient phi per control step), as the forecast service publishes it (the
    agent reads it from the scenario's WindSpec); None: unknown."""


@dataclass
class Plan:
    """Result of one planning call."""

    states: np.ndarray
    """(T+1, 6) planned nominal trajectory z_k (s relative to the ego at planning time)."""
    inputs: np.ndarray
    """(T, 2) planned inputs."""
    sigma: np.ndarray
    """(T+1, 6, 6) predicted covariance Sigma_k."""
    gamma_road: np.ndarray
    """(T,) tightening of the road bounds at steps 1..T (m)."""
    gamma_obstacles: np.ndarray
    """(K, T) tightening of each obstacle half-plane (m)."""
    normals: np.ndarray
    """(K, T, 2) obstacle half-plane normals on (s, e_y)."""
    rhs: np.ndarray
    """(K, T) half-plane right-hand sides (n.(s, e_y) >= rhs)."""
    obstacle_centers: np.ndarray
    """(K, T, 2) predicted obstacle centres used."""
    obstacle_axes: np.ndarray
    """(K, T, 2) semi-axes (a along s, b along e_y) of the ellipses enclosing the bodies (m)."""
    active: np.ndarray
    """(K,) slots holding an obstacle."""
    status: str
    """"optimal", "soft" (slack used), "lower_p", "brake"."""
    solver_status: str
    p_used: float
    iterations: int
    solve_time: float
    """Wall time of the whole planning call (s)."""
    max_slack: float
    qp_iterations: int = 0
    """OSQP (ADMM) iterations of the last solve."""
    exact_iterations: int = 0
    """PIQP (interior-point) iterations of the last solve (solvers "piqp", "hybrid")."""
    violation: float = 0.0
    """Largest violation of the QP's constraints by the plan (m; rad, m/s on other rows)."""
    sides: np.ndarray = field(default_factory=lambda: np.zeros(0))
    road_bounds: np.ndarray = field(default_factory=lambda: np.zeros((2, 0)))
    """(2, T) untightened e_y bounds (lower, upper) of the states at steps 1..T, at their
    predicted s (m): the tightened bounds are these -/+ ``gamma_road``."""
