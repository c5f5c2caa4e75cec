"""`smpc-gym demo`: SMPC (p = 0.9, the default), MPC and the lane-keeping baseline on
StaticObstacle-v0 and Crosswind-v0; prints a table and writes one figure per scenario (the
trajectories, the SMPC's plan with its 1-sigma band and the inflated obstacle, steering,
lateral offset and wind over time), in the benchmark's agent colours."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from .agents import LaneKeepingAgent, MPCAgent, SMPCAgent
from .benchmark.figures import NEUTRAL, agent_color, legend_outside
from .envs.rollout import rollout

AGENTS = {
    "smpc_p0.9": lambda env: SMPCAgent(env, p=0.9),
    "mpc": lambda env: MPCAgent(env),
    "lane_keeping": lambda env: LaneKeepingAgent(env),
}
"""The demo's agents, named as in the benchmark (and coloured alike)."""


def run_episode(env, agent, seed: int) -> dict:
    """Roll out one episode; returns per-step arrays and summary metrics."""
    keys = ("delta", "a_lat", "jerk", "wind", "clearance", "cost")
    ep = rollout(env, agent, seed, info_keys=keys, record_plans=hasattr(agent, "last_plan"))
    st = ep.states[1:]
    a = np.column_stack([st[:, 5], st[:, 4], *(ep.infos[k].astype(float) for k in keys),
                         ep.rewards])
    return {
        "traj": a, "plans": [p for p in ep.plans if p is not None], "times": ep.step_times,
        "reason": ep.reason, "collision": bool(ep.final_info["collision"]),
        "min_clearance": float(a[:, 6].min()), "lat_rms": float(np.sqrt(np.mean(a[:, 1] ** 2))),
        "max_alat": float(np.abs(a[:, 3]).max()), "max_jerk": float(np.abs(a[:, 4]).max()),
        "return": ep.ret, "cost_rate": float(a[:, 7].mean()),
    }


def _plot(scn: str, results: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    fig, axes = plt.subplots(4, 1, figsize=(10, 10))
    ax = axes[0]
    for name, r in results.items():
        ax.plot(r["traj"][:, 0], r["traj"][:, 1], label=name, color=agent_color(name))
    smpc = next((r for n, r in results.items() if n.startswith("smpc")), None)
    if smpc is not None and smpc["plans"]:
        # the plan at the step closest to the obstacle: gamma-inflated regions and 1-sigma band
        k = int(np.argmin(smpc["traj"][:, 6]))
        plan = smpc["plans"][max(k - 20, 0)]
        s0 = smpc["traj"][max(k - 20, 0) - 1, 0] if k > 20 else 0.0
        X, sig = plan.states, np.sqrt(np.maximum(plan.sigma[:, 4, 4], 0))
        ax.fill_between(s0 + X[:, 5], X[:, 4] - sig, X[:, 4] + sig, color=NEUTRAL["band"],
                        alpha=0.8, label="SMPC plan +-1 sigma", zorder=0)
        ax.plot(s0 + X[:, 5], X[:, 4], "--", color=NEUTRAL["obstacle"], lw=1, label="SMPC plan")
        for j in np.flatnonzero(plan.active):
            c = plan.obstacle_centers[j, -1]
            g = float(plan.gamma_obstacles[j].max())
            for rr in (g, 0.0):
                ax.add_patch(Ellipse((s0 + c[0], c[1]), 2 * (4.8 + rr), 2 * (1.9 + rr),
                                     fc="none", ec=NEUTRAL["bound"] if rr else NEUTRAL[
                                         "obstacle"], ls="--" if rr else "-", lw=1.2))
    ax.set_xlabel("s (m)")
    ax.set_ylabel("e_y (m)")
    legend_outside(ax)
    ax.set_title(f"{scn}: trajectories (grey ellipse: inflated obstacle, black dashed: + gamma)")
    for ax, col, lab in [(axes[1], 2, "steering delta_f (rad)"), (axes[2], 1, "e_y (m)"),
                         (axes[3], 5, "true lateral wind (m/s)")]:
        for name, r in results.items():
            ax.plot(np.arange(len(r["traj"])) * 0.05, r["traj"][:, col], label=name,
                    color=agent_color(name))
        ax.set_ylabel(lab)
        ax.set_xlabel("t (s)")
        legend_outside(ax)
    fig.tight_layout()
    fig.savefig(out / f"demo_{scn}.png", dpi=90, bbox_inches="tight")
    plt.close(fig)


def main(out: str = "out/demo", seeds: tuple[int, ...] = (0, 1, 2)) -> None:
    """Run the demo and write ``demo_<scenario>.png`` and ``demo_table.md`` under ``out``."""
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = ["| scenario | agent | collisions | min clearance (m) | lateral RMS (m) | "
             "max a_y (m/s^2) | max jerk (m/s^3) | solve median (ms) | solve p95 (ms) |",
             "|---|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for scn in ("StaticObstacle", "Crosswind"):
        results = {}
        for name, make_agent in AGENTS.items():
            eps = []
            for seed in seeds:
                env = gym.make(f"smpc_gym/{scn}-v1")
                eps.append(run_episode(env, make_agent(env), seed))
                env.close()
            results[name] = eps[0]
            times = np.concatenate([e["times"] for e in eps]) * 1e3
            lines.append(
                f"| {scn} | {name} | {sum(e['collision'] for e in eps)}/{len(eps)} | "
                f"{min(e['min_clearance'] for e in eps):.2f} | "
                f"{np.mean([e['lat_rms'] for e in eps]):.2f} | "
                f"{max(e['max_alat'] for e in eps):.2f} | {max(e['max_jerk'] for e in eps):.1f}"
                f" | {np.median(times):.2f} | {np.percentile(times, 95):.2f} |")
            print(lines[-1], flush=True)
        _plot(scn, results, out_dir)
    (out_dir / "demo_table.md").write_text("\n".join(lines) + "\n")
    print(f"plots and table written to {out_dir}/")
