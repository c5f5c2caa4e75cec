"""How a checkpoint drives: the share of steps steering at the actuator's rate limit, the RMS
steering rate and the mean speed, on evaluation seeds (docs/rl/README.md, SAC's action).

    python benchmarks/rl_action_stats.py sac_Crosswind ppo_Crosswind [--seeds 10]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import smpc_gym  # noqa: F401
from smpc_gym.agents import rollout
from smpc_gym.agents.rl import checkpoint_meta, load_rl_agent


def action_stats(name: str, seeds: range) -> dict[str, float]:
    """Per-step statistics of checkpoint ``name`` on its own env over ``seeds``."""
    _, meta = checkpoint_meta(name)
    env = gym.make(meta["env_id"], **(meta.get("env_kwargs") or {}))
    agent = load_rl_agent(name, meta["env_id"], env=env)
    limit = env.unwrapped.config.params.delta_rate_max
    rates, speeds, returns = [], [], []
    for seed in seeds:
        ep = rollout(env, agent, seed, info_keys=("steer_rate",))
        rates.append(np.abs(ep.infos["steer_rate"]))
        speeds.append(ep.states[1:, 0])
        returns.append(ep.ret)
    rate = np.concatenate(rates)
    return {"at_rate_limit": float(np.mean(rate >= 0.99 * limit)),
            "rms_steer_rate": float(np.sqrt(np.mean(rate ** 2))),
            "mean_speed": float(np.mean(np.concatenate(speeds))),
            "return": float(np.mean(returns))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="shipped checkpoint names or paths")
    ap.add_argument("--seeds", type=int, default=10, help="evaluation seeds from 10000")
    args = ap.parse_args()
    print("| checkpoint | steps at the steering-rate limit | RMS steering rate (rad/s) | "
          "mean speed (m/s) | mean return |")
    print("|---|---|---|---|---|")
    for name in args.checkpoints:
        s = action_stats(name, range(10000, 10000 + args.seeds))
        print(f"| {name} | {s['at_rate_limit']:.1%} | {s['rms_steer_rate']:.3f} | "
              f"{s['mean_speed']:.1f} | {s['return']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
