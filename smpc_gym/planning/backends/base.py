"""What every QP backend returns and promises: named statuses, one result type, one protocol.

A backend is built on one :class:`~smpc_gym.planning.qp.HorizonQP` (its set-up) and then,
every control step, is told that the QP's values changed (:meth:`QPBackend.push`) and asked
to solve them (:meth:`QPBackend.solve`), warm-started where its algorithm can use a start.
:meth:`QPBackend.reset` makes the next solve independent of the ones before (a new episode).
A backend never raises from :meth:`~QPBackend.solve`: a solver failure is a result with
status :attr:`QPStatus.UNSOLVED` and a NaN solution, which the planner's fallback chain
handles (a control loop must not die of a solver failure).

Multipliers follow one sign convention, ``P z + q + A^T y = 0`` with ``y > 0`` on an active
upper bound, whichever solver produced them, so that a dual warm start may cross backends.
A backend that does not see some rows leaves their multipliers at 0 and says so (DAQP's
condensed QP has no initial-state and dynamics rows).
"""

from __future__ import annotations

import enum
import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ..layout import QPLayout
    from ..qp import HorizonQP


class QPStatus(enum.Enum):
    """How a solve ended (the value is the text plans and reports show)."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved inaccurate"
    """Converged to a looser tolerance than asked."""
    MAX_ITER = "iteration limit"
    """Stopped by its iteration budget; the iterate may still be usable
    (:func:`usable`)."""
    PRIMAL_INFEASIBLE = "primal infeasible"
    DUAL_INFEASIBLE = "dual infeasible"
    UNSOLVED = "unsolved"
    """Numerical trouble, a solver error or non-finite data: no solution."""

    @property
    def converged(self) -> bool:
        """SOLVED or SOLVED_INACCURATE."""
        return self in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE)


@dataclass
class QPResult:
    """The outcome of one solve, in the QP's own units."""

    x: np.ndarray
    """Primal solution (NaN when there is none)."""
    y: np.ndarray
    """Multipliers of the rows ``l <= A z <= u`` (the sign convention above)."""
    status: QPStatus
    iter: int
    """First-order (ADMM) iterations spent."""
    prim_res: float
    """Largest constraint violation of ``x``, ``||A x - proj_[l, u](A x)||_inf``, in the
    constraints' own units (m, m/s, rad); inf when ``x`` is not finite."""
    exact_iter: int = 0
    """Interior-point or active-set iterations spent."""
    detail: str = ""
    """The solver's own words (its status name, an error message), for reports."""
    events: tuple[str, ...] = ()
    """What a composed backend did on the way ("refined": more ADMM iterations to meet the
    refinement tolerance; "exact": an exact solve after a first-order or condensed one)."""

    @classmethod
    def unsolved(cls, layout: QPLayout, detail: str) -> QPResult:
        """No solution: status UNSOLVED, a NaN primal of ``layout.n_vars`` entries, zero
        multipliers of its ``n_rows`` rows; ``detail`` says why."""
        return cls(x=np.full(layout.n_vars, np.nan), y=np.zeros(layout.n_rows),
                   status=QPStatus.UNSOLVED, iter=0, prim_res=np.inf, detail=detail)

    @property
    def description(self) -> str:
        """The status and, when there is one, the solver's detail."""
        return self.status.value if not self.detail else f"{self.status.value} ({self.detail})"


def require(module: str, hint: str) -> ModuleType:
    """Import solver package ``module``, or raise an ImportError saying which solver needs it
    and how to install it (``hint``)."""
    try:
        return importlib.import_module(module)
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(f"{hint} ({e})") from e


def usable(res: QPResult, slack_tolerance: float) -> bool:
    """Whether a solve's ``x`` may be used: converged, or stopped by its budget with every row
    met to within ``slack_tolerance``; and finite."""
    if not res.status.converged:
        if res.status is not QPStatus.MAX_ITER or not res.prim_res <= slack_tolerance:
            return False
    return bool(np.isfinite(res.x).all())


@runtime_checkable
class QPBackend(Protocol):
    """A solver bound to one :class:`~smpc_gym.planning.qp.HorizonQP`.

    Built by a factory ``factory(qp, settings) -> backend`` registered with
    :func:`smpc_gym.registry.register_solver` (``settings``: the planner's
    :class:`~smpc_gym.planning.PlannerSettings`)."""

    qp: HorizonQP

    def push(self) -> None:
        """The QP's values (``Ax``, ``l``, ``u``, ``q``) changed: take them."""

    def solve(self, warm_x: np.ndarray | None = None, warm_y: np.ndarray | None = None,
              budget: int | None = None, eps: float | None = None) -> QPResult:
        """Solve the pushed values. ``warm_x`` / ``warm_y``: primal / dual start (None: the
        backend's own, e.g. its last iterate); ``budget``: an iteration budget for
        first-order solvers (None: their limit); ``eps``: their tolerance (None: the
        settings'). Exact backends may ignore all four. Never raises."""
        ...

    def reset(self) -> None:
        """Forget iterates, step sizes and preconditioners: the next solve does not depend on
        the ones before."""
