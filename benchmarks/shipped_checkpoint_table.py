"""The table of the shipped checkpoints in docs/training.md: each one's deterministic episode
on two fixed evaluation seeds (tests/test_rl.py re-runs them against the table).

    python benchmarks/shipped_checkpoint_table.py
"""

from __future__ import annotations

import gymnasium as gym

import smpc_gym  # noqa: F401
from smpc_gym.agents import rollout
from smpc_gym.agents.rl import CHECKPOINT_DIR, checkpoint_meta, load_rl_agent

SEEDS = (10000, 10001)


def rows():
    """(checkpoint, seed, return, episode cost, steps) of every shipped checkpoint."""
    for meta_path in sorted(CHECKPOINT_DIR.glob("*.json")):
        name = meta_path.stem
        _, meta = checkpoint_meta(name)
        env = gym.make(meta["env_id"], **(meta.get("env_kwargs") or {}))
        agent = load_rl_agent(name, meta["env_id"])
        for seed in SEEDS:
            ep = rollout(env, agent, seed, info_keys=("cost",))
            yield name, seed, ep.ret, float(ep.infos["cost"].sum()), ep.length
        env.close()


def main() -> None:
    print("| checkpoint | seed | return | episode cost | steps |")
    print("|---|---|---|---|---|")
    for name, seed, ret, cost, steps in rows():
        print(f"| {name} | {seed} | {ret:.2f} | {cost:.0f} | {steps} |", flush=True)


if __name__ == "__main__":
    main()
