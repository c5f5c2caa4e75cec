"""PPO-Lagrangian on ``info["cost"]``: SB3's PPO on the Lagrangian reward ``r - lambda c``, the
multiplier updated from the rollouts' episode costs against a per-episode cost budget.

No constrained-RL library installs beside gymnasium 1.x (Safety-Gymnasium and OmniSafe pin
gymnasium 0.28), so this is built from SB3's own parts: a :class:`CostPenalty` VecEnv wrapper
(below the observation normalisation) subtracts ``lambda * info["cost"]`` from each reward, and
a :class:`LagrangeMultiplier` callback updates lambda after every rollout from the episode
costs of the episodes that ended in it,

    e = J_c - d,   I <- max(0, I + k_i e),   lambda = max(0, k_p e + I + k_d max(0, J_c - J_c')),

the PID Lagrangian of Stooke, Achiam and Abbeel (ICML 2020); ``k_p = k_d = 0`` is the plain
dual ascent ``lambda <- max(0, lambda + k_i (J_c - d))``. With lambda fixed over a rollout,
PPO's objective on ``r - lambda c`` is the Lagrangian of "maximise return subject to
E[episode cost] <= d" at that multiplier. Logged to TensorBoard as ``lagrangian/*``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class LagrangianSettings:
    """The cost budget and the multiplier's update (per rollout)."""

    cost_budget: float = 0.0
    """d: allowed expected episode cost (violating steps per episode)."""
    k_i: float = 0.02
    """Integral gain (the dual-ascent step) per unit of episode cost over the budget."""
    k_p: float = 0.0
    """Proportional gain (PID Lagrangian; 0: plain dual ascent)."""
    k_d: float = 0.0
    """Derivative gain on a rising episode cost (PID Lagrangian)."""
    lambda_init: float = 0.0
    """Multiplier at the start of training."""
    lambda_max: float = 10.0
    """Cap on the multiplier (reward units per violating step)."""

    def __post_init__(self):
        for name in ("cost_budget", "k_i", "k_p", "k_d", "lambda_init", "lambda_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"lagrangian {name} must be a finite number >= 0, got {v!r}")
        if self.lambda_init > self.lambda_max:
            raise ValueError(f"lambda_init ({self.lambda_init}) must be <= lambda_max "
                             f"({self.lambda_max})")


class PIDLagrangian:
    """The multiplier's state and update (pure: no SB3 in here, so it is tested alone)."""

    def __init__(self, settings: LagrangianSettings):
        self.s = settings
        self.integral = settings.lambda_init
        self.value = settings.lambda_init
        self.previous_cost: float | None = None
        self.updates = 0

    def update(self, episode_cost: float) -> float:
        """One step from the mean episode cost of a rollout; returns the new lambda."""
        s = self.s
        err = float(episode_cost) - s.cost_budget
        self.integral = min(max(0.0, self.integral + s.k_i * err), s.lambda_max)
        rise = 0.0 if self.previous_cost is None else max(0.0, episode_cost - self.previous_cost)
        self.value = min(max(0.0, s.k_p * err + self.integral + s.k_d * rise), s.lambda_max)
        self.previous_cost = float(episode_cost)
        self.updates += 1
        return self.value

    def state(self) -> dict[str, Any]:
        return {"integral": self.integral, "value": self.value,
                "previous_cost": self.previous_cost, "updates": self.updates,
                "settings": asdict(self.s)}

    def load(self, state: dict[str, Any]) -> None:
        self.integral, self.value = float(state["integral"]), float(state["value"])
        pc = state.get("previous_cost")
        self.previous_cost = None if pc is None else float(pc)
        self.updates = int(state.get("updates", 0))


def _vec_env_wrapper():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class CostPenalty(VecEnvWrapper):
        """Rewards ``r - lambda * info["cost"]``; ``penalty`` is set by the callback. The
        Monitor below keeps recording the env's own return."""

        def __init__(self, venv):
            super().__init__(venv)
            self.penalty = 0.0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            cost = np.array([float(i.get("cost", 0.0)) for i in infos])
            return obs, rewards - self.penalty * cost, dones, infos

    return CostPenalty


def wrap_cost_penalty(venv):
    """``venv`` under a :class:`CostPenalty` wrapper (put it below VecNormalize)."""
    return _vec_env_wrapper()(venv)


def multiplier_callback(multiplier: PIDLagrangian, penalty_env):
    """SB3 callback: after each rollout, lambda from the episodes that ended in it."""
    from stable_baselines3.common.callbacks import BaseCallback

    class LagrangeMultiplier(BaseCallback):
        def _on_training_start(self) -> None:
            penalty_env.penalty = multiplier.value
            self._costs: list[float] = []

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                if "episode" in info:  # Monitor's end-of-episode record
                    self._costs.append(float(info.get("episode_cost", 0.0)))
            return True

        def _on_rollout_end(self) -> None:
            if self._costs:
                jc = float(np.mean(self._costs))
                penalty_env.penalty = multiplier.update(jc)
                self.logger.record("lagrangian/episode_cost", jc)
                self._costs = []
            self.logger.record("lagrangian/lambda", multiplier.value)
            self.logger.record("lagrangian/budget", multiplier.s.cost_budget)

    return LagrangeMultiplier()
