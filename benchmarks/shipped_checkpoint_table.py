"""The table of the shipped checkpoints in docs/training.md: each one's deterministic episode
on two fixed evaluation seeds (tests/test_rl.py re-runs them against the table).

    python benchmarks/shipped_checkpoint_table.py
    python benchmarks/shipped_checkpoint_table.py --bench-rows tests/data/shipped_rl_bench_rows.json

The second form writes the rows a one-seed bench of the shipped PPO and SAC gives on the
nominal scenes (tests/test_rl.py runs the same bench against them).
"""

from __future__ import annotations

from pathlib import Path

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


BENCH_KEYS = ("ey_rms", "min_clearance", "reason", "return", "steps")


BENCH_SUITE = (Path(__file__).resolve().parent.parent / "tests" / "data"
               / "shipped_rl_bench_suite.yaml")
"""The one-seed bench of the shipped PPO and SAC on the nominal scenes (tests/test_rl.py runs
the same file)."""


def bench_rows(out_dir) -> dict[str, dict[str, str]]:
    """{"<scenario>/<agent>": {key: value}} of the bench in :data:`BENCH_SUITE`."""
    from smpc_gym.benchmark import load_suite, run_suite

    rows = run_suite(load_suite(BENCH_SUITE), Path(out_dir) / "out", workers=2, progress=False)
    return {f"{r['scenario']}/{r['agent']}": {k: r[k] for k in BENCH_KEYS} for r in rows}


def main() -> None:
    import argparse
    import json
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bench-rows", help="write the bench rows to this JSON file instead")
    args = ap.parse_args()
    if args.bench_rows:
        with tempfile.TemporaryDirectory() as tmp:
            bench = bench_rows(tmp)
        with open(args.bench_rows, "w") as f:
            json.dump(dict(sorted(bench.items())), f, indent=1, sort_keys=True)
            f.write("\n")
        return
    print("| checkpoint | seed | return | episode cost | steps |")
    print("|---|---|---|---|---|")
    for name, seed, ret, cost, steps in rows():
        print(f"| {name} | {seed} | {ret:.2f} | {cost:.0f} | {steps} |", flush=True)


if __name__ == "__main__":
    main()
