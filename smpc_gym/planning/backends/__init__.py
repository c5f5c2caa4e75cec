"""QP backends: one module per solver behind one protocol (:class:`QPBackend`), and the
registry of solvers (:func:`register_solver`, re-exported by :mod:`smpc_gym.registry`) that
``PlannerSettings.solver`` names and the planner builds its backends with.

Built-in solvers (``PlannerSettings.solver``):

* ``"hybrid"``: OSQP within its ADMM budget, then PIQP only on solves where a constraint is
  off by more than ``refine_tolerance``; PIQP alone for a while where OSQP keeps falling short
  (:class:`CheckedExact`).
* ``"osqp"``: OSQP refined by more ADMM iterations (:class:`RefinedADMM`).
* ``"piqp"``: PIQP alone (:class:`PIQPBackend`).
* ``"daqp"``: DAQP on the condensed QP, PIQP where a slack is needed (:class:`DAQPBackend`).

A factory has the signature ``factory(qp, settings) -> QPBackend`` (``settings`` the
planner's :class:`~smpc_gym.planning.PlannerSettings`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from ...entry_points import REGISTERED_NAME, resolve_entry_point
from .base import QPBackend, QPResult, QPStatus, usable
from .compose import CheckedExact, RefinedADMM
from .osqp import OSQPBackend

if TYPE_CHECKING:
    from ..qp import HorizonQP


class PlannerSettings(Protocol):
    """What the built-in factories read of the planner's settings
    (:class:`smpc_gym.planning.PlannerSettings` has these fields and more)."""

    eps: float
    max_iter: int
    exact_eps: float
    refine_tolerance: float
    refine_max_iter: int
    slack_tolerance: float

__all__ = ["CheckedExact", "OSQPBackend", "QPBackend", "QPResult", "QPStatus", "RefinedADMM",
           "Solver", "daqp_solver", "hybrid_solver", "osqp_solver", "piqp_solver",
           "register_solver", "solver", "solver_names", "unregister_solver", "usable"]


def _osqp(qp: HorizonQP, s: PlannerSettings) -> OSQPBackend:
    return OSQPBackend(qp, eps=s.eps, max_iter=s.max_iter)


def _piqp(qp: HorizonQP, s: PlannerSettings):
    from .piqp import PIQPBackend

    return PIQPBackend(qp, eps=s.exact_eps)


def osqp_solver(qp: HorizonQP, s: PlannerSettings) -> RefinedADMM:
    """Solver "osqp": ADMM refined to ``refine_tolerance``."""
    return RefinedADMM(_osqp(qp, s), s.refine_tolerance, s.refine_max_iter, s.slack_tolerance)


def piqp_solver(qp: HorizonQP, s: PlannerSettings):
    """Solver "piqp": PIQP alone, exact to ``exact_eps``."""
    return _piqp(qp, s)


def hybrid_solver(qp: HorizonQP, s: PlannerSettings) -> CheckedExact:
    """Solver "hybrid": OSQP, checked, PIQP where it falls short of ``refine_tolerance``."""
    return CheckedExact(_osqp(qp, s), _piqp(qp, s), s.refine_tolerance, s.slack_tolerance,
                        s.hybrid_skip_below)


def daqp_solver(qp: HorizonQP, s: PlannerSettings):
    """Solver "daqp": DAQP on the condensed QP, PIQP where a slack is needed."""
    from .daqp import DAQPBackend

    return DAQPBackend(qp, _piqp(qp, s))


# --- the registry of solvers ------------------------------------------------------------
@dataclass(frozen=True)
class Solver:
    """A registered QP solver (:func:`register_solver`)."""

    name: str
    factory: str | Callable[..., Any]
    """``factory(qp, settings) -> QPBackend`` (``qp`` a
    :class:`~smpc_gym.planning.qp.HorizonQP`, ``settings`` the planner's
    :class:`~smpc_gym.planning.PlannerSettings`), or ``"module:attr"`` naming it."""

    def build(self, qp: HorizonQP, settings: PlannerSettings) -> QPBackend:
        """The backend of this solver on ``qp``."""
        return resolve_entry_point(self.factory, f"solver {self.name!r}: factory")(qp, settings)


_SOLVERS: dict[str, Solver] = {}
_BUILTIN: dict[str, Solver] = {}


def register_solver(name: str, factory: str | Callable[..., Any]) -> Solver:
    """Register QP solver ``name``: ``factory(qp, settings) -> backend`` (or
    ``"module:attr"``), the backend following :class:`QPBackend`. Afterwards
    ``PlannerSettings(solver=name)`` is accepted. Returns the entry. Refuses a malformed or
    taken solver name; nothing is imported here."""
    if not isinstance(name, str) or not REGISTERED_NAME.fullmatch(name):
        raise ValueError(f"solver name {name!r} must be lower case letters, digits, '_', '.' "
                         "or '-', starting with a letter")
    if name in _SOLVERS:
        raise ValueError(f"solver name {name!r} is already registered; "
                         f"unregister_solver({name!r}) first")
    if not (callable(factory) or isinstance(factory, str)):
        raise ValueError(f"solver {name!r}: factory must be a callable or a 'module:attr' "
                         f"string, got {type(factory).__name__}")
    entry = Solver(name, factory)
    _SOLVERS[name] = entry
    return entry


def unregister_solver(name: str) -> None:
    """Remove solver ``name``; ValueError naming the registered ones when it is not one."""
    if name not in _SOLVERS:
        raise ValueError(f"no solver registered as {name!r}; solvers: {solver_names()}")
    del _SOLVERS[name]


def solver_names() -> tuple[str, ...]:
    """The registered QP solvers, in registration order (built-ins first)."""
    return tuple(_SOLVERS)


def solver(name: str) -> Solver:
    """The registered solver ``name``; ValueError naming the known ones otherwise."""
    try:
        return _SOLVERS[name]
    except (KeyError, TypeError):
        raise ValueError(f"solver must be one of {list(_SOLVERS)}, got {name!r}") from None


def solver_table() -> dict[str, Solver]:
    """A copy of the table (for :func:`restore_solver_table`)."""
    return dict(_SOLVERS)


def restore_solver_table(table: dict[str, Solver]) -> None:
    """Make the table ``table`` again (a :func:`solver_table` copy)."""
    _SOLVERS.clear()
    _SOLVERS.update(table)


def added_solvers() -> tuple[Solver, ...]:
    """The solvers registered beyond the built-ins (for a worker process to adopt)."""
    return tuple(v for n, v in _SOLVERS.items() if _BUILTIN.get(n) is not v)


def adopt_solvers(entries: tuple[Solver, ...]) -> None:
    """Register ``entries`` (another process's :func:`added_solvers`), replacing names."""
    for v in entries:
        _SOLVERS[v.name] = v


for _name, _factory in (("hybrid", hybrid_solver), ("osqp", osqp_solver),
                        ("piqp", piqp_solver), ("daqp", daqp_solver)):
    register_solver(_name, _factory)
_BUILTIN.update(_SOLVERS)
