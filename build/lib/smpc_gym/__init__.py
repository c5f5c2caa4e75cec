"""smpc-gym: Gymnasium testbed for stochastic MPC trajectory planning (road-aligned bicycle
model, stochastic crosswind, detected obstacles) after the thesis "Stochastic Model Predictive
Control for Trajectory Planning" (KTH / Scania, 2020)."""

from .envs import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__", "register_envs"]
