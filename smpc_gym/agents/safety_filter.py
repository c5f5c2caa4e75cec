"""The SMPC as a predictive safety filter around any policy (PPO, SAC, the lane keeper, ...).

At every step the wrapped policy proposes an action. The filter maps it to the input the plant
will apply, ``u_prop`` (the env's clipping and rate limits, eq. 3.9), and asks the
chance-constrained planner whether the SMPC problem stays feasible with that first input:

1. **pass**: the problem with u_0 held in the box ``u_prop +- PIN_BAND`` (1e-5 rad, m/s^2;
   the input box rows' bounds, eq. 3.9) has a plan meeting every tightened constraint
   (status ``"optimal"``: no slack above ``slack_tolerance``, eq. 3.19-3.23 at the
   planner's p): the proposed action is returned unchanged, bit for bit. Such a plan is
   first looked for without a solve (``certify``, :mod:`smpc_gym.planning.certificate`):
   the shifted previous plan's inputs after ``u_prop``, open loop or under the LQR feedback,
   rolled out through the QP's own rows without slack; only when neither meets them is the
   pinned QP solved. The certificate is sufficient, not necessary: a step the pinned solve
   would pass is still passed (by the certificate or by the solve), and a certified step is
   one whose problem is feasible without slack. The kept plan (the next step's guess) is
   then the certificate's;
2. **filtered**: otherwise the same problem with u_0 free and its input weight R replaced by
   the weighted distance ``||u_0 - u_prop||^2_W`` (the rest of the horizon keeps the
   planner's cost) gives the closest input whose plan is feasible; its u_0 is applied;
3. **fallback**: if that plan still needs slack (no safe input exists near the proposal, or
   the distance term outweighed the exact slack penalty), the planner's own plan (no
   first-input term) is applied: the plain SMPC's action, its fallback chain (lower p, then
   braking) included.

The two trial solves (1, 2) are solved at the planner's p only (``SMPCPlanner.step(...,
fallback=())``): only a plan without slack is used from them, so the lower-p re-solves are
left to the planner's own plan (3). When the closest-input plan (2) needs slack, the problem
at p is taken to need it too (the two differ only in u_0's cost): the planner's own plan
starts its lower-p chain below p and solves the problem at p only if no lower level is
free of slack (``SMPCPlanner.step(..., soft_at_p=True)``): a fallback step whose chain ends
at a clean lower level spares the solve at p. Where the distance term alone made plan 2
soft, the applied plan is the highest lower level free of slack instead of the plan at p.

The QP's P is fixed between steps: the pinned problem moves only the bounds of u_0's box rows,
and the filtered problem is solved on QPs of its own (one per obstacle count, set up with the
planner) whose P holds ``W`` on u_0 in place of R from the set-up, the proposal entering only
through q (``-2 W u_prop`` on u_0's entries; ``u_prop^T W u_prop`` is a constant). A step
therefore refactorises OSQP's KKT matrix only where the linearisation changes A, and updates
PIQP without P.

A proposal that is not finite (NaN or inf in either component) is **replaced**, never passed
to the env: the planner's own plan is applied, as in a fallback, and the step is counted as
``"non_finite"``. A proposal of the wrong shape is refused with a ``ValueError``.

Each attempt starts from the same warm start (:meth:`SMPCPlanner.warm_state`: the shifted
plan, its primal and dual solution, the passing sides); the planner keeps the applied
attempt's plan for the next step, and the discarded attempts leave no count:
:attr:`SMPCAgent.status_counts` hold one plan status per step (the applied plan's), as
:attr:`SafetyFilterAgent.filter_counts` hold one outcome per step.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Any

import numpy as np

from ..envs.actuators import actuate, input_to_command
from ..envs.layout import EGO
from ..planning import SMPCPlanner
from .smpc_agent import SMPCAgent

DEFAULT_FILTER_WEIGHT = (100.0, 100.0)
"""Weight W on the normalised action distance (delta_f / delta_max, a_x / a_range)^2: 100
makes the distance dominate the first input's own weight R (50 rad^-2 on delta_f) while the
exact slack penalty (1e3 per metre) still prevails over it for moves of a few hundredths."""


class SafetyFilterAgent(SMPCAgent):
    """``SafetyFilterAgent(policy, env, filter_weight=(100, 100), **planner_settings)``.

    ``policy``: anything with ``predict(obs, state=None, episode_start=None,
    deterministic=True) -> (action, state)`` (an SB3 model, :class:`~.rl.RLAgent`, the lane
    keeper). ``planner_settings``: the fields of :class:`~smpc_gym.planning.PlannerSettings`
    (default p = 0.9), as for :class:`~.smpc_agent.SMPCAgent`. ``filter_weight``: W on the
    normalised action distance (delta_f, a_x). ``certify``: look for the pass step's plan
    without a QP solve first (True; False solves the pinned QP on every step).

    ``stats``: counts of "pass", "filtered", "fallback" and "non_finite" (a NaN or inf
    proposal, replaced by the planner's own plan) steps; ``distances`` the normalised
    action distance (inf-norm) of each modified step; ``step_times`` (s) per step, filter and
    policy included. ``weight``: W on the physical inputs (per rad^2, per (m/s^2)^2).
    """

    def __init__(self, policy, env=None, filter_weight: tuple[float, float] =
                 DEFAULT_FILTER_WEIGHT, certify: bool = True, **config: Any):
        if not hasattr(policy, "predict"):
            raise ValueError(f"policy must have a predict(obs) method (an SB3 model or agent), "
                             f"got {type(policy).__name__}")
        w = np.asarray(filter_weight, dtype=float)
        if w.shape != (2,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"filter_weight must be two positive numbers (delta_f, a_x), got "
                             f"{filter_weight!r}")
        if config.get("algorithm", "receding") != "receding":
            raise ValueError("the safety filter re-plans at every step: algorithm must be "
                             "'receding'")
        super().__init__(env, **config)
        bind = getattr(policy, "for_env", None)  # a policy on input rates: this env's limits
        if callable(bind) and env is not None:
            bind(env)
        if not isinstance(certify, (bool, np.bool_)):
            raise ValueError(f"certify must be True or False, got {certify!r}")
        self.certify = bool(certify)
        self.policy = policy
        prm = self.params
        scale = np.array([prm.delta_max, max(prm.a_max, -prm.a_min)])
        self.weight = w / scale**2  # on the physical inputs
        self.stats: Counter[str] = Counter()
        self.distances: list[float] = []
        self.step_times: list[float] = []
        self._proposals: np.ndarray | None = None

    def _planner(self, i: int) -> SMPCPlanner:
        while len(self.planners) <= i:  # a new row's planner: its distance QPs set up with it
            super()._planner(len(self.planners)).set_distance_weight(self.weight)
        return self.planners[i]

    def reset(self) -> None:
        """New episode: reset the planner's warm start and the wrapped policy (if it has
        ``reset``)."""
        super().reset()
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    @property
    def filter_counts(self) -> dict[str, int]:
        """Steps per outcome ("pass", "filtered", "fallback", "non_finite") since
        construction."""
        return dict(self.stats)

    @property
    def intervention_rate(self) -> float:
        """Share of steps whose action was modified ("filtered", "fallback" or
        "non_finite")."""
        n = sum(self.stats.values())
        return (self.stats["filtered"] + self.stats["fallback"] + self.stats["non_finite"]
                ) / n if n else 0.0

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3 ``PolicyPredictor`` protocol: the policy's proposal, filtered per row."""
        t0 = time.perf_counter()
        obs = np.asarray(observation, dtype=np.float32)
        prop, _ = self.policy.predict(obs, deterministic=deterministic)
        try:
            prop = np.asarray(prop, dtype=np.float32)
        except (TypeError, ValueError):
            raise ValueError(f"the policy's proposal must be numeric, got "
                             f"{type(prop).__name__}") from None
        rows = 1 if obs.ndim == 1 else obs.shape[0]
        if prop.size != 2 * rows:
            raise ValueError(f"the policy's proposal must hold 2 numbers (delta_f, a_x) per "
                             f"observation row ({rows}), got shape {prop.shape}")
        self._proposals = prop.reshape(-1, 2)
        out = super().predict(observation, state, episode_start, deterministic)
        self.step_times.append(time.perf_counter() - t0)
        return out

    def _act_one(self, i: int, obs: np.ndarray) -> np.ndarray:
        pl = self._planner(i)
        inp = self._planner_input(i, obs)
        proposed = self._proposals[i]
        if not np.all(np.isfinite(proposed)):  # replaced by the planner's own plan
            pl.set_first_input()
            plan = pl.step(inp)
            self.stats["non_finite"] += 1
            self.plans[i] = plan
            return input_to_command(plan.inputs[0], self.params)
        u_prop = actuate(proposed, np.asarray(obs[EGO][5:7], float), self.params, self.dt)
        start = pl.warm_state()
        try:
            pl.set_first_input(pin=u_prop)
            # a trial: only a plan at p without slack counts; a certificate spares the solve
            plan = pl.step(inp, fallback=(), certify=self.certify)
            if plan.status == "optimal":
                self.stats["pass"] += 1
                self.plans[i] = plan
                return proposed.copy()
            pl.restore_warm_state(start)
            pl.set_first_input(target=u_prop, weight=self.weight)
            plan = pl.step(inp, fallback=())
            kind = "filtered"
            if plan.status != "optimal":
                pl.restore_warm_state(start)
                pl.set_first_input()
                plan = pl.step(inp, soft_at_p=plan.status == "soft")
                kind = "fallback"
        finally:
            pl.set_first_input()
        self.stats[kind] += 1
        self.plans[i] = plan
        action = input_to_command(plan.inputs[0], self.params)
        self.distances.append(float(np.max(np.abs(action - np.clip(proposed, -1, 1)))))
        return action
