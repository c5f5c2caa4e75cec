"""Training throughput of the SB3 baselines on this machine (env steps per second of
``model.learn`` with the shipped hyperparameters: agents/ppo.yaml, agents/sac.yaml), and the
evaluation of the shipped checkpoints next to SMPC and MPC on the same evaluation seeds.

    python benchmarks/bench_rl.py
"""

from __future__ import annotations

import time

import gymnasium as gym
import torch

import smpc_gym  # noqa: F401
from smpc_gym.agents import LaneKeepingAgent, MPCAgent, SMPCAgent
from smpc_gym.agents.rl import evaluate_on_seeds, load_rl_agent
from smpc_gym.agents.training import TrainingRun
from smpc_gym.envs.config import EVAL_SEEDS

ENVS = ("smpc_gym/StaticObstacle-v0", "smpc_gym/Crosswind-v0", "smpc_gym/HighwayReplay-v0")


def throughput(algo: str, steps: int, env_id: str = "smpc_gym/Crosswind-v0") -> float:
    torch.set_num_threads(1)
    run = TrainingRun(algo, env_id, seed=0, timesteps=steps, progress=False)
    venv = run.make_env()
    from stable_baselines3 import PPO, SAC

    cls = {"ppo": PPO, "sac": SAC}[algo]
    kw = dict(run.algo_kwargs)
    if algo == "sac":
        kw["learning_starts"] = 0  # measure steady-state training, not the warm-up
    model = cls(run.policy, venv, seed=0, device="cpu", verbose=0, **kw)
    t = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - t)


def main() -> None:
    print("| algorithm | env steps/s (Crosswind-v0, shipped hyperparameters, 1 torch thread) |")
    print("|---|---|")
    print(f"| PPO (8 envs, n_steps 256, 10 epochs) | {throughput('ppo', 32768):,.0f} |")
    print(f"| SAC (train_freq 8, gradient_steps 4) | {throughput('sac', 4000):,.0f} |")
    print("\nshipped checkpoints vs planners on the evaluation seeds "
          f"{EVAL_SEEDS[0]}..{EVAL_SEEDS[-1]}:\n")
    print("| scenario | agent | return | episode cost | collision rate | steps |")
    print("|---|---|---|---|---|---|")
    for env_id in ENVS:
        short = env_id.split("/")[1].split("-")[0]
        env = gym.make(env_id)
        agents = {"SMPC p=0.9": SMPCAgent(env), "MPC": MPCAgent(env),
                  "LaneKeeping": LaneKeepingAgent(env),
                  "PPO": load_rl_agent(f"ppo_{short}", env_id),
                  "SAC": load_rl_agent(f"sac_{short}", env_id)}
        for name, agent in agents.items():
            r = evaluate_on_seeds(agent.predict, env_id, EVAL_SEEDS, reset=agent.reset)
            print(f"| {short} | {name} | {r['return']:.1f} | {r['cost']:.1f} | "
                  f"{r['collision_rate']:.2f} | {r['length']:.0f} |", flush=True)
        env.close()


if __name__ == "__main__":
    main()
