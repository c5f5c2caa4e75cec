"""The SMPC core: fixed-pattern QP, covariance propagation, tightening, SH and RH algorithms.
Numpy, numba, scipy and OSQP only (no gymnasium)."""

from .qp import HorizonQP, QPWeights
from .settings import Plan, PlannerInput, PlannerSettings
from .smpc import SMPCPlanner
from .uncertainty import propagate_covariance, risk_quantile

__all__ = ["HorizonQP", "Plan", "PlannerInput", "PlannerSettings", "QPWeights", "SMPCPlanner",
           "propagate_covariance", "risk_quantile"]
