"""One episode of any agent with the SB3 ``predict`` protocol: the loop that the benchmark,
the RL evaluation, the demo and the studies share.

    ep = rollout(env, agent, seed=3, info_keys=("cost", "clearance"), record_plans=True)
    ep.ret, ep.length, ep.infos["clearance"].min(), ep.states[:, 4], ep.plans[0].sigma
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Episode:
    """What one rollout recorded, one entry per control step unless said otherwise."""

    seed: int
    rewards: np.ndarray
    """(n,) rewards."""
    states: np.ndarray
    """(n + 1, 6) true plant state [vx, vy, r, e_psi, e_y, s], the initial one first."""
    infos: dict[str, np.ndarray]
    """The requested ``info`` keys, each stacked over the steps: (n, ...)."""
    step_times: np.ndarray
    """(n,) wall time of each ``agent.predict`` call (s)."""
    reason: str
    """The env's termination reason ("" when the time limit ended the episode)."""
    final_info: dict[str, Any]
    plans: list = field(default_factory=list)
    """``agent.last_plan`` after each step, if recorded (planner agents)."""
    extras: list = field(default_factory=list)
    """What ``on_step(env, info)`` returned at each step, if given."""

    @property
    def length(self) -> int:
        """Number of control steps."""
        return int(self.rewards.size)

    @property
    def ret(self) -> float:
        """Undiscounted return."""
        return float(self.rewards.sum())


def rollout(env, agent, seed: int, info_keys: Iterable[str] = (), record_plans: bool = False,
            on_step: Callable[[Any, dict], Any] | None = None, reset_agent: bool = True,
            deterministic: bool = True) -> Episode:
    """Run ``agent`` on ``env`` for one episode from ``env.reset(seed=seed)`` until it
    terminates or is truncated. ``agent`` has ``predict(obs, deterministic=...)`` (and, if
    ``reset_agent``, an optional ``reset()`` called after the env's reset)."""
    keys = tuple(info_keys)
    obs, info = env.reset(seed=int(seed))
    if reset_agent and hasattr(agent, "reset"):
        agent.reset()
    states, rewards, times = [np.asarray(info["state"], float)], [], []
    rec: dict[str, list] = {k: [] for k in keys}
    plans, extras = [], []
    while True:
        t0 = time.perf_counter()
        action, _ = agent.predict(obs, deterministic=deterministic)
        times.append(time.perf_counter() - t0)
        if record_plans:
            plans.append(agent.last_plan)
        obs, r, te, tr, info = env.step(action)
        rewards.append(float(r))
        states.append(np.asarray(info["state"], float))
        for k in keys:
            rec[k].append(info[k])
        if on_step is not None:
            extras.append(on_step(env, info))
        if te or tr:
            break
    return Episode(seed=int(seed), rewards=np.asarray(rewards), states=np.asarray(states),
                   infos={k: np.asarray(v) for k, v in rec.items()},
                   step_times=np.asarray(times), reason=str(info.get("reason", "")),
                   final_info=info, plans=plans, extras=extras)
