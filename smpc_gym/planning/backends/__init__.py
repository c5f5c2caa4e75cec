"""QP backends: one module per solver behind one protocol (:class:`QPBackend`), and the
factories the solver registry (:func:`smpc_gym.registry.register_solver`) builds them with.

Built-in solvers (``PlannerSettings.solver``):

* ``"hybrid"``: OSQP within its ADMM budget, then PIQP only on solves where a constraint is
  off by more than ``refine_tolerance`` (:class:`CheckedExact`).
* ``"osqp"``: OSQP refined by more ADMM iterations (:class:`RefinedADMM`).
* ``"piqp"``: PIQP alone (:class:`PIQPBackend`).
* ``"daqp"``: DAQP on the condensed QP, PIQP where a slack is needed (:class:`DAQPBackend`).

A factory has the signature ``factory(qp, settings) -> QPBackend`` (``settings`` the
planner's :class:`~smpc_gym.planning.PlannerSettings`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .base import QPBackend, QPResult, QPStatus, usable
from .compose import CheckedExact, RefinedADMM
from .osqp import OSQPBackend

if TYPE_CHECKING:
    from ..qp import HorizonQP
    from ..settings import PlannerSettings

__all__ = ["CheckedExact", "OSQPBackend", "QPBackend", "QPResult", "QPStatus", "RefinedADMM",
           "osqp_solver", "piqp_solver", "hybrid_solver", "daqp_solver", "usable"]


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
    return CheckedExact(_osqp(qp, s), _piqp(qp, s), s.refine_tolerance, s.slack_tolerance)


def daqp_solver(qp: HorizonQP, s: PlannerSettings):
    """Solver "daqp": DAQP on the condensed QP, PIQP where a slack is needed."""
    from .daqp import DAQPBackend

    return DAQPBackend(qp, _piqp(qp, s))
