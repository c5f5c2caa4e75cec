"""Closed-loop body-contact rates of the SMPC and the MPC over many seeds (per episode, Wilson
95%), on the truth (body rectangles): the headline comparison of the README.

    python benchmarks/contact_rates.py [--seeds 200] [--workers 2]

Seeds 20000.. (those of `smpc-gym study calibration`'s closed loop), default agents.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def _episode(args: tuple[str, str, int]) -> tuple[bool, float]:
    import gymnasium as gym

    import smpc_gym  # noqa: F401
    from smpc_gym.agents import MPCAgent, SMPCAgent
    from smpc_gym.envs.rollout import rollout

    scenario, agent, seed = args
    env = gym.make(f"smpc_gym/{scenario}-v0")
    ag = SMPCAgent(env, p=0.9) if agent == "smpc_p0.9" else MPCAgent(env)
    ep = rollout(env, ag, seed, info_keys=("collision", "clearance"))
    env.close()
    return bool(ep.infos["collision"].any()), float(ep.infos["clearance"].min())


def main() -> None:
    from smpc_gym.benchmark.metrics import wilson_ci

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200, help="episodes per (scenario, agent)")
    ap.add_argument("--workers", type=int, default=2, help="processes")
    args = ap.parse_args()
    print("| scenario | agent | contacts | rate [Wilson 95%] | min clearance m | 5th pct m |")
    print("|---|---|---|---|---|---|")
    with ProcessPoolExecutor(args.workers) as ex:
        for scenario in ("StaticObstacle", "Crosswind"):
            for agent in ("smpc_p0.9", "mpc"):
                res = list(ex.map(_episode, [(scenario, agent, 20_000 + i)
                                             for i in range(args.seeds)]))
                hits = sum(h for h, _ in res)
                rate, lo, hi = wilson_ci(hits, len(res))
                cl = np.array([c for _, c in res])
                print(f"| {scenario} | {agent} | {hits}/{len(res)} | {rate:.3f} [{lo:.3f}, "
                      f"{hi:.3f}] | {cl.min():.2f} | {np.percentile(cl, 5):.2f} |")


if __name__ == "__main__":
    main()
