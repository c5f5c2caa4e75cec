"""The built-in agent kinds' entry points, which :mod:`smpc_gym.registry` registers by name
(``"smpc_gym.agents.builtins:<function>"``, imported when first used): the registry imports
nothing of the agents, the agents import the registry."""

from __future__ import annotations

from typing import Any

from .. import registry
from ..entry_points import resolve_entry_point


def smpc(env: Any, scenario: str, config: dict[str, Any]) -> Any:
    """Agent kind ``smpc``: an :class:`~smpc_gym.agents.SMPCAgent` with ``config``'s
    planner settings."""
    from .smpc_agent import SMPCAgent

    return SMPCAgent(env, **config)


def check_smpc(config: dict[str, Any]) -> None:
    """Refuse ``config`` unless it makes valid planner settings (ValueError naming the
    field)."""
    from .smpc_agent import settings_from

    settings_from(config)


def lane_keeping(env: Any, scenario: str, config: dict[str, Any]) -> Any:
    """Agent kind ``lane_keeping``: the LQR lane keeper."""
    from .baseline import LaneKeepingAgent

    return LaneKeepingAgent(env)


def rl(spec: dict[str, Any], env: Any, scenario: str) -> Any:
    """Structural kind ``rl``: the checkpoint the suite entry names for ``scenario``."""
    from .rl import load_rl_agent

    return load_rl_agent(spec["checkpoints"][scenario],
                         env_id=env.spec.id if env.spec else None, env=env)


def factory(spec: dict[str, Any], env: Any, scenario: str) -> Any:
    """Structural kind ``factory``: ``package.module:factory`` called on ``env``."""
    return resolve_entry_point(spec["factory"], "agent factory")(env)


def safety_filter(spec: dict[str, Any], env: Any, scenario: str) -> Any:
    """Structural kind ``filter``: the SMPC safety filter around the inner agent."""
    from .safety_filter import SafetyFilterAgent

    return SafetyFilterAgent(registry.build_agent(spec["inner"], env, scenario), env,
                             **spec["config"])
