"""The SMPC trajectory planner of the thesis (3.1.4-3.2): single horizon and receding horizon.

One iteration (given a guess of the trajectory):
  linearise the model along the guess (LPV eq. 3.5-3.7, or the exact Jacobian: LTV) ->
  propagate Sigma (eq. 3.14, with the wind-forecast std) -> tighten road and obstacle
  constraints by gamma (eq. 3.19) -> write the QP values in place -> the configured
  backend's solve (warm-started).

The thesis splits ``u = h + c`` (nominal inputs + SMPC correction, eq. 3.12-3.13, 3.20, 3.23).
Since its cost ``||h + c||_R`` and constraints only involve ``u``, solving the tightened QP for
``u`` directly is the same problem; the nominal ``h`` is the Sigma = 0 solve the single-horizon
algorithm runs first.
"""

from __future__ import annotations

import time
import warnings
from collections import Counter

import numpy as np

from ..vehicle.dynamics import EY, NU, NX, VX, S, lpv_matrices, structural_pattern
from ..vehicle.noise import default_mismatch
from ..vehicle.params import VehicleParams
from .assemble import Diagnostics, Model, stage_values
from .backends import QPBackend, QPResult, solver, usable
from .braking import braking_plan
from .certificate import certificate
from .qp import BIG, HorizonQP
from .scene import PassingSides, initial_guess, scene_of
from .settings import FORMS, Plan, PlannerInput, PlannerSettings
from .uncertainty import lqr_gain, risk_quantile

__all__ = ["Plan", "PlannerInput", "PlannerSettings", "SMPCPlanner"]

class SMPCPlanner:
    """Chance-constrained MPC planner (p = 0.5 and Sigma = 0 give the deterministic MPC)."""

    def __init__(self, params: VehicleParams, dt: float, settings: PlannerSettings,
                 n_obstacles: int = 5):
        if not isinstance(params, VehicleParams):
            raise ValueError(f"params must be a VehicleParams (vehicle_preset(name) gives a "
                             f"preset's), got {type(params).__name__}")
        if not isinstance(settings, PlannerSettings):
            raise ValueError(f"settings must be a PlannerSettings, got "
                             f"{type(settings).__name__}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(dt) and 0.005 <= dt <= 0.5):
            raise ValueError(f"dt must be a control step in [0.005, 0.5] s (the envs' range), "
                             f"got {dt!r}")
        if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, (int, np.integer)) \
                or not 1 <= n_obstacles <= 64:
            raise ValueError(f"n_obstacles must be an integer in [1, 64] (one QP per count is "
                             f"built up front), got {n_obstacles!r}")
        dt, n_obstacles = float(dt), int(n_obstacles)
        self.params, self.dt, self.cfg = params, dt, settings
        self.T, self.K = settings.horizon, n_obstacles
        self._p = params.as_array()
        u_min = np.array([-params.delta_max, params.a_min])
        u_max = np.array([params.delta_max, params.a_max])
        du = np.array([params.delta_rate_max, params.a_rate_max]) * dt
        self._box = (u_min, u_max, du)
        self.exact = not settings.model.endswith("_euler")
        """Exact (zero-order hold) discretisation of the prediction model, else Euler."""
        self._pattern = structural_pattern(self._p, exact=self.exact)
        self._solver = solver(settings.solver)
        self._backends: dict[int, QPBackend] = {}  # one per obstacle count (backend.qp)
        for k in range(self.K, 0, -1):  # all sizes up front: no setup inside a control loop
            self.qp = self._qp_for(k)
        self.backend: QPBackend = self._backends[self.qp.K]
        """The backend of :attr:`qp`, the QP of the last solve."""
        # the safety filter's re-weighted first input: QPs with W on u_0 in P (set_first_input)
        self._dist_backends: dict[int, QPBackend] = {}
        self._dist_on = False  # the next plans solve those
        self._first_input: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
        """(pin, target) of set_first_input, written into each QP a plan solves."""
        self._staged: tuple[float, QPBackend, dict] | None = None
        """(risk quantile, backend, diagnostics) of QP values a failed certificate wrote for
        the step's guess, unpushed: the step's first solve takes them if it is at that
        quantile (else they are dropped)."""
        self._fallback = settings.fallback  # this step's fallback chain (step(fallback=...))
        self.u_min, self.u_max = u_min, u_max
        if settings.sigma_w is not None:  # checked by PlannerSettings: 6x6, symmetric PSD
            sw = np.asarray(settings.sigma_w, float)
            mu = np.zeros(6)
        else:
            noise = default_mismatch(params.name, round(dt, 6), self.exact)
            sw, mu = noise.sigma_w, noise.mu
        self.sigma_w = settings.noise_scale * sw
        self.mu = mu if settings.bias_correction else np.zeros(6)
        self._gains: dict[int, np.ndarray] = {}
        self._no_gain = np.zeros((NU, NX))
        self._theta_min = float(np.deg2rad(settings.theta_min_deg))
        self._ego_half = np.array([0.5 * params.length, 0.5 * params.width])
        self._model = Model(
            ltv=settings.model.startswith("ltv"), exact=self.exact,
            rollout=settings.linearisation == "rollout", wind_aware=settings.wind_aware,
            form=FORMS[settings.form], dt=dt, params=self._p, mu=self.mu,
            sigma_w=self.sigma_w, theta_min=self._theta_min, a_lat_max=settings.a_lat_max,
            time_gap=settings.time_gap, du_max=du, qd=np.asarray(settings.weights.q, float),
            q_terminal=float(settings.weights.q_terminal),
            rd=np.asarray(settings.weights.rd, float), big=BIG, ego_half=self._ego_half,
            stretch=settings.ellipse_stretch, heading_margin=settings.heading_margin)
        self._eps = settings.eps  # the tolerance of the algorithm running
        self._sides = PassingSides(settings, self.K, dt)
        self.solves = 0
        """QP solves run since construction (one per backend solve, whatever its solver
        events), the discarded trials of :meth:`restore_warm_state` included: the work done,
        where :attr:`counts` hold the plans kept."""
        self.counts: Counter[str] = Counter()
        """Plan statuses ("optimal", "soft", "lower_p", "brake"), one per planning call."""
        self.solver_counts: Counter[str] = Counter()
        """Solver events: "refined" (a solve refined to refine_tolerance by ADMM), "exact" (a
        PIQP solve, solver "hybrid": after OSQP or in its place; solver "daqp": after DAQP),
        "skipped_first" (solver "hybrid": PIQP in OSQP's place, OSQP having fallen short on
        most recent solves), "inexact" (a plan used with a violation above refine_tolerance),
        "certified" (a pinned first input's plan taken from its certificate, no QP solved:
        ``step(certify=True)``), "pattern_miss" (a model entry outside the pattern)."""
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the passing sides (new episode)."""
        self._prev: Plan | None = None
        self._prev_z: np.ndarray | None = None
        self._prev_y: tuple[np.ndarray, int, np.ndarray] | None = None  # (y, K, order)
        # cold start: an episode must not depend on the last (iterates, step sizes, scaling
        # and preconditioners set up from the next QP)
        for be in (*self._backends.values(), *self._dist_backends.values()):
            be.reset()
        self._sides.reset()

    def set_first_input(self, pin: np.ndarray | None = None, target: np.ndarray | None = None,
                        weight: np.ndarray | None = None) -> None:
        """From the next plan on: u_0 pinned to ``pin`` (its box rows' bounds), or u_0's input
        weight R replaced by ``weight`` (2,) on ``||u_0 - target||^2`` (physical units: rad,
        m/s^2), or (no argument) the planner's own problem. Used by the predictive safety
        filter. The re-weighted problem is solved on QPs of their own whose P holds ``weight``
        on u_0 from their set-up (:meth:`set_distance_weight`, here at the first call with a
        new weight): no P changes between steps, ``target`` enters through q alone. The
        setting is written into the QP a plan solves when its values are written."""
        if target is not None:
            if weight is None:
                raise ValueError("set_first_input(target=...) needs the distance weight")
            self.set_distance_weight(weight)
        self._first_input = (None if pin is None else np.array(pin, dtype=float),
                             None if target is None else np.array(target, dtype=float))
        self._dist_on = target is not None

    def set_distance_weight(self, weight: np.ndarray) -> None:
        """Set up (once per weight) the QPs of ``set_first_input(target=...)``: one per
        obstacle count, as the planner's own, with u_0's input weight R replaced by ``weight``
        (2,) (per rad^2, per (m/s^2)^2). Call before the control loop: setting up costs a few
        solver set-ups."""
        w = np.asarray(weight, float)
        if w.shape != (NU,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"the distance weight must be two positive numbers, got {weight!r}")
        old = next(iter(self._dist_backends.values()), None)
        if old is not None and np.array_equal(old.qp.first_weight, w):
            return
        self._dist_backends = {k: self._build(k, w) for k in range(self.K, 0, -1)}

    def warm_state(self) -> tuple:
        """What the next receding-horizon step starts from (previous plan, its primal / dual
        solution and the QP it solves, the remembered passing sides) and the status and solver
        counts:
        :meth:`restore_warm_state` undoes a trial step, so that another problem can be solved
        from the same start and :attr:`counts` / :attr:`solver_counts` count only the steps
        that were kept."""
        return (self._prev, self._prev_z, self._prev_y, self.qp, self.backend,
                list(self._sides.remembered), Counter(self.counts), Counter(self.solver_counts))

    def restore_warm_state(self, state: tuple) -> None:
        """Go back to a :meth:`warm_state` (the QP solvers keep their adaptive step size)."""
        (self._prev, self._prev_z, self._prev_y, self.qp, self.backend, sides, counts,
         solver_counts) = state
        self._sides.remembered = list(sides)
        self.counts, self.solver_counts = Counter(counts), Counter(solver_counts)

    # --- pieces ---------------------------------------------------------------------------
    def _qp_for(self, k_obs: int) -> HorizonQP:
        """The QP with ``k_obs`` obstacle slots (one per count, built with the planner):
        inactive observation slots cost no rows, which keeps the OSQP factorisation small."""
        if k_obs not in self._backends:
            self._backends[k_obs] = self._build(k_obs)
        return self._backends[k_obs].qp

    def _build(self, k_obs: int, first_weight: np.ndarray | None = None) -> QPBackend:
        """A QP with ``k_obs`` obstacle slots (u_0 weighted by ``first_weight`` when given) and
        the configured solver's backend on it."""
        s = self.cfg
        qp = HorizonQP(self.T, k_obs, s.weights, *self._box, a_pattern=self._pattern[0],
                       b_pattern=self._pattern[1], first_weight=first_weight)
        return self._solver.build(qp, s)

    def backend_for(self, k_obs: int) -> QPBackend:
        """The backend of the planner's QP with ``k_obs`` obstacle slots (1..n_obstacles)."""
        self._qp_for(k_obs)
        return self._backends[k_obs]

    def backends(self, distance: bool = False) -> dict[int, QPBackend]:
        """The backends by obstacle count: the planner's own, or (``distance``) those of the
        re-weighted first input (:meth:`set_distance_weight`; empty before it)."""
        return dict(self._dist_backends if distance else self._backends)

    def feedback_gain(self, vx: float) -> np.ndarray:
        """The LQR gain K (2, 6) the closed-loop prediction assumes at speed vx (u = h + K e;
        zeros when ``feedback`` is off)."""
        return self._gain(vx) if self.cfg.feedback else self._no_gain.copy()

    def _gain(self, vx: float) -> np.ndarray:
        key = int(round(max(vx, 2.0)))
        if key not in self._gains:
            A, B, _ = lpv_matrices(np.array([float(key)]), np.zeros(1), self.dt, self._p,
                                   self.exact)
            Q = np.diag([1.0, 1.0, 1.0, 10.0, 1.0, 1e-2])
            R = np.diag([100.0, 1.0])
            self._gains[key] = lqr_gain(A[0], B[0], Q, R)
        return self._gains[key]

    def _iterate(self, inp: PlannerInput, Xg: np.ndarray, Ug: np.ndarray, zq: float,
                 sides: np.ndarray, warm: np.ndarray | None, warm_y: np.ndarray | None = None,
                 admm_iter: int | None = None):
        """One linearise-solve iteration: the compiled stage pass fills the QP in place."""
        staged, self._staged = self._staged, None
        if staged is not None and staged[0] == zq:  # written by a failed certificate
            backend, extra = staged[1], staged[2]
            backend.push()
        else:
            backend, extra, _ = self._write_stage(inp, Xg, Ug, zq, sides)
        L = backend.qp.layout
        if warm is not None and warm.size != L.n_vars:  # obstacle count changed: keep x, u
            warm = np.concatenate([warm[:L.obstacle_slack],
                                   np.zeros(L.n_vars - L.obstacle_slack)])
        res = backend.solve(warm, warm_y, admm_iter, self._eps)
        self.solves += 1
        for event in res.events:
            self.solver_counts[event] += 1
        return res, extra

    def _write_stage(self, inp: PlannerInput, Xg: np.ndarray, Ug: np.ndarray, zq: float,
                     sides: np.ndarray, push: bool = True
                     ) -> tuple[QPBackend, dict, np.ndarray]:
        """Linearise along the guess, propagate Sigma, tighten, and write the step's QP values
        (the compiled stage pass); the backend is told (``push``). Returns the backend, the
        plan's diagnostics and the linearisation trajectory (T+1, 6: with ``linearisation``
        "rollout", the model rolled out from x0 under the guessed inputs)."""
        T, K, cfg = self.T, self.K, self.cfg
        order = self._order(inp)
        backend = (self._dist_backends[order.size] if self._dist_on
                   else self.backend_for(order.size))
        qp = backend.qp
        self.qp, self.backend = qp, backend
        qp.set_first_input(*self._first_input)
        Kfb = self._gain(inp.x0[VX]) if cfg.feedback else self._no_gain
        out = Diagnostics(Sigma=np.empty((T + 1, NX, NX)), gamma_road=np.empty(T),
                          normals=np.empty((K, T, 2)), rhs=np.empty((K, T)),
                          gamma_obstacles=np.empty((K, T)), centers=np.empty((K, T, 2)),
                          axes=np.empty((K, T, 2)), road_bounds=np.empty((2, T)))
        Xl = np.array(Xg, dtype=float)  # the linearisation trajectory (the rollout is written in)
        miss = stage_values(self._model, scene_of(inp, self.cfg.forecast_correlation), Xl,
                            np.ascontiguousarray(Ug, dtype=float), Kfb, zq,
                            sides.astype(np.float64), order, qp.index, qp.values, out)
        if miss > 1e-12:  # a structural zero of the model was not one: say so, keep driving
            if not self.solver_counts["pattern_miss"]:
                warnings.warn(f"model entry {miss:g} outside the QP's stored sparsity pattern; "
                              "the plan uses the truncated model", RuntimeWarning, stacklevel=2)
            self.solver_counts["pattern_miss"] += 1
        qp.apply_first_input()
        if push:
            backend.push()
        return backend, dict(sigma=out.Sigma, gamma_road=out.gamma_road,
                         road_bounds=out.road_bounds, gamma_obstacles=out.gamma_obstacles,
                         normals=out.normals, rhs=out.rhs, obstacle_centers=out.centers,
                         obstacle_axes=out.axes, active=inp.obstacles[:, 0] > 0.5), Xl

    def _usable(self, res: QPResult) -> bool:
        """Converged, or stopped at an iteration budget with every constraint met to within
        ``slack_tolerance`` (m); and finite."""
        return usable(res, self.cfg.slack_tolerance)

    def _finish(self, res, extra, p, iters, t0, sides) -> Plan:
        if self._usable(res):
            if res.prim_res > self.cfg.refine_tolerance:
                self.solver_counts["inexact"] += 1  # used, a constraint off by > 1 cm
            X, U, er, eo = self.qp.split(res.x)
            slack = float(max(er.max(initial=0.0), eo.max(initial=0.0)))
            status = "optimal" if slack <= self.cfg.slack_tolerance else "soft"
        else:
            X = np.zeros((self.T + 1, NX))
            U = np.zeros((self.T, NU))
            slack, status = float("inf"), "failed"
        return Plan(states=X.copy(), inputs=U.copy(), status=status,
                    solver_status=res.description, p_used=p, iterations=iters,
                    solve_time=time.perf_counter() - t0, max_slack=slack, sides=sides,
                    qp_iterations=res.iter, exact_iterations=res.exact_iter,
                    violation=float(res.prim_res), **extra)

    def _certified(self, inp: PlannerInput, Xg: np.ndarray, Ug: np.ndarray,
                   sides: np.ndarray, warm_y: np.ndarray | None, t0: float) -> Plan | None:
        """The pinned first input's certificate (:mod:`.certificate`) at p as this step's plan
        (status "optimal", solver status "certified", no QP solve), or None when neither
        candidate (the guess's inputs after u_0 open loop, then under the LQR feedback on the
        deviation from the linearisation trajectory) meets every row without slack
        (:func:`~.certificate.certificate`). The dual warm start stays the last
        solve's multipliers, shifted along with the plan."""
        p = self.cfg.p
        backend, extra, Xl = self._write_stage(inp, Xg, Ug, risk_quantile(p), sides,
                                               push=False)
        qp = backend.qp
        found = certificate(qp, Xl, Ug, (self._no_gain, self._gain(inp.x0[VX])))
        if found is None:  # the step's first solve at p uses the values written here
            self._staged = (risk_quantile(p), backend, extra)
            return None
        z, slack, violation = found
        X, U, _, _ = qp.split(z)
        plan = Plan(states=X.copy(), inputs=U.copy(), status="optimal",
                    solver_status="certified", p_used=p, iterations=0,
                    solve_time=time.perf_counter() - t0, max_slack=slack, sides=sides,
                    violation=float(violation), **extra)
        self.counts["optimal"] += 1
        self.solver_counts["certified"] += 1
        y = warm_y if warm_y is not None and warm_y.size == qp.layout.n_rows else None
        self._remember(plan, z, y, inp)
        return plan

    def _run(self, inp: PlannerInput, Xg, Ug, p: float, sides, warm, max_iter: int,
             tol: float | None, t0: float, warm_y: np.ndarray | None = None,
             admm_iter: int | None = None
             ) -> tuple[Plan, np.ndarray | None, np.ndarray | None]:
        """Up to ``max_iter`` linearise-solve iterations from the guess (stop early when the
        plan moves less than ``tol``). ``warm_y`` seeds the first solve's multipliers; later
        iterations continue from OSQP's own. ``admm_iter``: OSQP iteration budget per solve.
        Returns the plan and the last solve's primal and dual solution (None if it failed)."""
        zq = risk_quantile(p)
        res, extra = None, None
        z = warm
        it = 0
        while it < max_iter:
            it += 1
            res, extra = self._iterate(inp, Xg, Ug, zq, sides, z, warm_y if it == 1 else None,
                                       admm_iter)
            if not self._usable(res):
                break
            if it == max_iter:
                break
            X, U, _, _ = self.qp.split(res.x)
            moved = max(np.abs(X[:, S] - Xg[:, S]).max(), np.abs(X[:, EY] - Xg[:, EY]).max())
            Xg, Ug, z = X, U, res.x
            if tol is not None and moved < tol:
                break
        plan = self._finish(res, extra, p, it, t0, sides)
        if plan.status == "failed":
            return plan, None, None
        return plan, res.x, res.y

    def _with_fallback(self, inp, Xg, Ug, sides, warm, max_iter, tol, t0,
                       warm_y: np.ndarray | None = None, admm_iter: int | None = None,
                       soft_at_p: bool = False) -> Plan:
        cfg = self.cfg
        lower = "lower_p" in self._fallback and cfg.p > 0.5
        best = None
        if soft_at_p and lower:  # the levels below p first; p itself only if none is clean
            best = self._lower_p(inp, Xg, Ug, sides, warm, max_iter, tol, t0, admm_iter,
                                 warm_y)
        if best is not None and best[0].max_slack <= cfg.slack_tolerance:
            best[0].status = "lower_p"
            plan, z, y = best
        else:
            plan, z, y = self._run(inp, Xg, Ug, cfg.p, sides, warm, max_iter, tol, t0,
                                   warm_y, admm_iter)
            if plan.status == "soft" and lower and not soft_at_p:
                best = self._lower_p(inp, Xg, Ug, sides, z if z is not None else warm,
                                     max_iter, tol, t0, admm_iter)
            if plan.status == "soft" and best is not None and (
                    best[0].max_slack < plan.max_slack):
                best[0].status = "lower_p"
                plan, z, y = best
        if plan.status == "failed" and "brake" in self._fallback:
            plan = braking_plan(inp, plan, self._gain(inp.x0[VX]), self.params, self.dt, t0)
            z = None
        plan.solve_time = time.perf_counter() - t0  # every solve of the call, chain included
        self.counts[plan.status] += 1
        self._remember(plan, z, y, inp)
        return plan

    def _lower_p(self, inp, Xg, Ug, sides, warm, max_iter, tol, t0, admm_iter,
                 warm_y: np.ndarray | None = None):
        """The fallback levels below p, highest first, from the primal warm start ``warm``
        (the plan at p's solution: only the tightening changes; or the step's shifted plan
        when p was not solved, the first level then also from ``warm_y``): the first level
        that needs no slack, else the one that needs least (the caller keeps it only if it
        needs less than the plan at p: a deliberate fallback toward the deterministic MPC;
        accepting soft p = 0.9 plans, or comparing slack minus tightening, drove erratic plans
        off the road in live traffic). ``None`` when every level failed."""
        best = None
        for level in sorted({q for q in self.cfg.fallback_ps if q < self.cfg.p}, reverse=True):
            alt, z2, y2 = self._run(inp, Xg, Ug, level, sides, warm, max_iter, tol, t0,
                                    warm_y if best is None else None, admm_iter)
            if alt.status == "failed":
                continue
            if best is None or alt.max_slack < best[0].max_slack:
                best = (alt, z2, y2)
            if alt.max_slack <= self.cfg.slack_tolerance:
                break
        return best

    def _remember(self, plan: Plan, z: np.ndarray | None, y: np.ndarray | None,
                  inp: PlannerInput) -> None:
        """Keep the accepted plan and its primal / dual solution for the next warm start."""
        self._prev, self._prev_z = plan, z
        self._prev_y = None if (z is None or y is None) else (y, self.qp.K, self._order(inp))

    def _order(self, inp: PlannerInput) -> np.ndarray:
        """Observation slots holding an obstacle, in QP slot order ([-1]: none, a void row)."""
        order = np.flatnonzero(inp.obstacles[:, 0] > 0.5)
        return order if order.size else np.array([-1])

    # --- the two algorithms ---------------------------------------------------------------
    def plan_single_horizon(self, inp: PlannerInput) -> Plan:
        """Single horizon (thesis 3.2, Algorithm 1): from the centre line at constant speed,
        iterate the nominal problem (Sigma = 0) until the trajectory stops changing, then
        propagate Sigma along it, tighten, and iterate the tightened problem to convergence."""
        t0 = time.perf_counter()
        self.reset()
        self._eps = self.cfg.sh_eps
        try:
            return self._single_horizon(inp, t0)
        finally:
            self._eps = self.cfg.eps

    def _single_horizon(self, inp: PlannerInput, t0: float) -> Plan:
        sides = self._sides.assign(inp, 0.0)
        Xg, Ug = initial_guess(inp, self.T, self.dt)
        cfg = self.cfg
        nominal, z, y = self._run(inp, Xg, Ug, 0.5, sides, None, cfg.sh_max_iterations,
                                  cfg.sh_tolerance, t0)
        self.nominal = nominal
        if nominal.status == "failed" and "brake" in self._fallback:
            nominal = braking_plan(inp, nominal, self._gain(inp.x0[VX]), self.params, self.dt,
                                   t0)
            z = None
        if cfg.p == 0.5 or nominal.status in ("failed", "brake"):
            self.counts[nominal.status] += 1
            self._remember(nominal, z, y, inp)
            return nominal
        plan = self._with_fallback(inp, nominal.states, nominal.inputs, sides, z,
                                   cfg.sh_max_iterations, cfg.sh_tolerance, t0)
        plan.iterations += nominal.iterations
        return plan

    def step(self, inp: PlannerInput, fallback: tuple[str, ...] | None = None,
             soft_at_p: bool = False, certify: bool = False) -> Plan:
        """Receding horizon (thesis 3.2): shift the previous plan as the guess, run
        ``iterations`` linearise-solve iterations, return the plan (apply its first input).
        The first call of an episode runs the single-horizon algorithm instead. ``fallback``:
        this step's fallback chain in place of the settings' (``()``: none, for a trial
        whose plan is used only if it is "optimal"). ``soft_at_p``: the caller has seen this
        step's problem at p need slack (a trial with another first-input cost): the lower-p
        levels are solved first, and the problem at p only if none of them is free of slack.
        A clean lower level is then used without solving p: status "lower_p" also where p
        would have been "optimal" (the trial was soft for its own cost only) or would have
        failed (where the full chain brakes). ``certify`` (u_0 pinned by
        :meth:`set_first_input`): first check the pinned input's certificate
        (:mod:`.certificate`: the pinned u_0, then the shifted previous plan's inputs, open
        loop and, failing that, under the LQR feedback); if one meets every tightened row
        without slack it is the plan (status "optimal", solver status "certified", the solver
        event "certified") and no QP is solved."""
        if certify and self._first_input[0] is None:
            raise ValueError("step(certify=True) checks a pinned first input: call "
                             "set_first_input(pin=...) first")
        if fallback is not None:
            if not set(fallback) <= {"lower_p", "brake"}:
                raise ValueError(f"fallback must hold 'lower_p' and / or 'brake', got "
                                 f"{fallback!r}")
            kept, self._fallback = self._fallback, tuple(fallback)
            try:
                return self.step(inp, soft_at_p=soft_at_p, certify=certify)
            finally:
                self._fallback = kept
        if self._prev_z is None:  # a new episode, or the last plan braked / failed
            return self.plan_single_horizon(inp)
        t0 = time.perf_counter()
        qp = self.qp  # the QP the previous solution belongs to
        ds = float(self._prev.states[1, S])
        warm = qp.shifted(self._prev_z)
        iu = qp.layout.inputs
        warm[S:iu:NX] -= ds  # s is measured from the ego at planning time
        X_warm, U_warm, _, _ = qp.split(warm)
        Xg = X_warm.copy()  # the guess: the shifted plan
        Xg[0] = inp.x0
        Ug = U_warm.copy()
        warm_y = None
        if self._prev_y is not None:  # the dual warm start (backends without one ignore it)
            y, k_prev, order_prev = self._prev_y
            order = self._order(inp)
            warm_y = self._qp_for(order.size).shifted_dual(
                y, k_prev, np.array_equal(order, order_prev))
        sides = self._sides.assign(inp, ds)
        if certify and not self._dist_on:
            plan = self._certified(inp, Xg, Ug, sides, warm_y, t0)
            if plan is not None:
                return plan
        try:
            return self._with_fallback(inp, Xg, Ug, sides, warm, self.cfg.iterations, None,
                                       t0, warm_y, self.cfg.receding_max_iter, soft_at_p)
        finally:
            self._staged = None
