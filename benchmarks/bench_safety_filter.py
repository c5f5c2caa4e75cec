"""The SMPC safety filter's cost and effect: step time (median / p99, policy included; wall
clock and the process's CPU time, which a shared machine disturbs less) and how often and how
much it changes the wrapped policy's action, next to the SMPC alone, on the same seeds in one
run (episodes of the agents interleaved per seed).

    python benchmarks/bench_safety_filter.py [--seeds 10] [--envs StaticObstacle,Crosswind]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import smpc_gym  # noqa: F401
from smpc_gym.agents import LaneKeepingAgent, SafetyFilterAgent, SMPCAgent, rollout
from smpc_gym.agents.rl import load_rl_agent


class CPUTimed:
    """An agent whose ``predict`` also records its thread CPU time (s) in ``cpu``."""

    def __init__(self, agent):
        self.agent, self.cpu = agent, []

    def reset(self):
        self.agent.reset()

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        t = time.thread_time()
        out = self.agent.predict(obs, state, episode_start, deterministic)
        self.cpu.append(time.thread_time() - t)
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="evaluation seeds from 10000")
    ap.add_argument("--envs", default="StaticObstacle,Crosswind")
    args = ap.parse_args()
    print("| scenario | agent | step median ms | step p99 ms | CPU median ms | CPU p99 ms | "
          "modified steps | "
          "fallback steps | mean change (modified, inf-norm of the normalised action) | "
          "collisions | return |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for short in args.envs.split(","):
        env_id = f"smpc_gym/{short}-v0"
        env = gym.make(env_id)
        agents = {"SMPC p=0.9": SMPCAgent(env),
                  "PPO + filter": SafetyFilterAgent(load_rl_agent(f"ppo_{short}", env_id), env),
                  "lane keeping + filter": SafetyFilterAgent(LaneKeepingAgent(env), env)}
        rollout(env, agents["SMPC p=0.9"], 0)  # compile the kernels outside the timing
        timed = {k: CPUTimed(a) for k, a in agents.items()}
        times = {k: [] for k in agents}
        cpu = {k: [] for k in agents}
        hits = {k: 0 for k in agents}
        rets = {k: [] for k in agents}
        for seed in range(10000, 10000 + args.seeds):
            for name in agents:
                timed[name].cpu = []
                ep = rollout(env, timed[name], seed, info_keys=("collision",))
                times[name].extend(ep.step_times[1:])  # the first step plans a whole horizon
                cpu[name].extend(timed[name].cpu[1:])
                hits[name] += int(ep.infos["collision"].any())
                rets[name].append(ep.ret)
        for name, agent in agents.items():
            t, c = np.asarray(times[name]) * 1e3, np.asarray(cpu[name]) * 1e3
            if isinstance(agent, SafetyFilterAgent):
                n = sum(agent.stats.values())
                mod = f"{agent.intervention_rate:.1%}"
                fb = f"{agent.stats['fallback'] / n:.1%}"
                chg = f"{np.mean(agent.distances):.3f}" if agent.distances else "-"
            else:
                mod = fb = chg = "-"
            print(f"| {short} | {name} | {np.median(t):.2f} | {np.percentile(t, 99):.2f} | "
                  f"{np.median(c):.2f} | {np.percentile(c, 99):.2f} | "
                  f"{mod} | {fb} | {chg} | {hits[name]}/{args.seeds} | "
                  f"{np.mean(rets[name]):.1f} |", flush=True)
        env.close()


if __name__ == "__main__":
    main()
