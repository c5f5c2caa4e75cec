"""smpc-gym: Gymnasium testbed for stochastic MPC trajectory planning (road-aligned bicycle
model, stochastic crosswind, detected obstacles) after the thesis "Stochastic Model Predictive
Control for Trajectory Planning" (KTH / Scania, 2020).

``import smpc_gym`` registers the env ids; the agents, :func:`rollout` and :func:`make` (a
scenario by its short name or id, any case) are imported on first use."""

from __future__ import annotations

from typing import Any

from .kernel_cache import refresh_kernel_cache

refresh_kernel_cache()  # before any kernel is compiled or loaded

from .envs import register_envs  # noqa: E402

__version__ = "0.1.0"
"""The package version (also in ``pyproject.toml``; results folders record it)."""

register_envs()

_LAZY = {"SMPCAgent": "agents", "MPCAgent": "agents", "LaneKeepingAgent": "agents",
         "RLAgent": "agents", "load_rl_agent": "agents", "SafetyFilterAgent": "agents",
         "rollout": "envs.rollout",
         "Episode": "envs.rollout", "resolve_scenario": "benchmark.suite",
         "resolve_agent": "benchmark.suite"}


def make(name: str, **overrides: Any):
    """``gymnasium.make`` of a named scenario: its short name or full id, any case
    (``crosswind``, ``Crosswind_bus``, ``smpc_gym/Crosswind-v1``; a name with a version, such
    as ``Crosswind-v0``, makes that version), with the preset's overrides and then
    ``overrides``."""
    import gymnasium as gym

    from .benchmark.suite import scenario_entry

    _, entry = scenario_entry(name)
    return gym.make(entry["id"], **{**entry["kwargs"], **overrides})


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'smpc_gym' has no attribute {name!r}")


__all__ = ["__version__", "make", "register_envs", *_LAZY]
