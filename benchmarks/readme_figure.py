"""The README's and the docs' picture: one SMPC plan with its sigma band in replayed traffic.

    python benchmarks/readme_figure.py [--seed 10001] [--out docs/img/smpc_traffic.png]

Runs SMPCAgent (p = 0.9) on the HighwayReplay preset and draws, at the step where the plan
moves furthest sideways (a lane change), the road, the true vehicle bodies, the planned CoG path
with its +-Phi^-1(p) sigma band in e_y, and, every second of the horizon, where the plan puts
the ego and the planner's ellipses around the other bodies.
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse, Rectangle  # noqa: E402

import smpc_gym  # noqa: E402
from smpc_gym import SMPCAgent  # noqa: E402
from smpc_gym.planning import risk_quantile  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=10001)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--out", default="docs/img/smpc_traffic.png")
    args = ap.parse_args()
    env = smpc_gym.make("HighwayReplay")
    agent = SMPCAgent(env, p=0.9)
    obs, info = env.reset(seed=args.seed)
    best, best_dy = None, -1.0
    for _ in range(args.steps):
        action, _ = agent.predict(obs)
        plan = agent.last_plan
        dy = float(np.ptp(plan.states[:, 4]))
        if dy > best_dy:
            best, best_dy = (plan, info["state"].copy(), info["obstacles"].copy()), dy
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    env_id = env.spec.id.split("/")[-1]
    road = env.unwrapped.config.road
    vehicle = env.unwrapped.config.params
    env.close()
    plan, state, obstacles = best
    s0, z = state[5], risk_quantile(0.9)
    fig, ax = plt.subplots(figsize=(10, 2.8), dpi=110)
    ax.axhspan(road.right_edge, road.left_edge, color="0.9")
    for i in range(1, road.n_lanes):
        ax.axhline(road.right_edge + i * road.lane_width, color="w", ls="--", lw=1.2)
    slices = range(0, plan.obstacle_axes.shape[1] + 1, 20)  # every second at dt = 0.05 s
    shades = plt.cm.Blues(np.linspace(0.35, 0.9, len(slices)))
    for j, c in zip(slices, shades, strict=True):
        jj = min(j, plan.obstacle_axes.shape[1] - 1)
        for k in np.flatnonzero(plan.active):
            (cs, ce), (a, b) = plan.obstacle_centers[k, jj], plan.obstacle_axes[k, jj]
            ax.add_patch(Ellipse((s0 + cs, ce), 2 * a, 2 * b, fill=False, ec=c, lw=0.8,
                                 ls="--"))
        ax.plot(s0 + plan.states[j, 5], plan.states[j, 4], "o", color=c, ms=4)
        ax.annotate(f"{j * 0.05:.0f} s", (s0 + plan.states[j, 5], plan.states[j, 4]),
                    textcoords="offset points", xytext=(0, -11), ha="center", fontsize=7)
    for s, ey, heading, length, width in obstacles:
        ax.add_patch(Rectangle((s - length / 2, ey - width / 2), length, width,
                               angle=np.degrees(heading), rotation_point="center", color="0.3"))
    ax.add_patch(Rectangle((s0 - vehicle.length / 2, state[4] - vehicle.width / 2),
                           vehicle.length, vehicle.width, angle=np.degrees(state[3]),
                           rotation_point="center", color="tab:blue"))
    ps, pe = s0 + plan.states[:, 5], plan.states[:, 4]
    sd = np.sqrt(np.maximum(plan.sigma[:, 4, 4], 0.0))
    ax.fill_between(ps, pe - z * sd, pe + z * sd, color="tab:blue", alpha=0.25, lw=0,
                    label=f"±{z:.2f} σ band of e_y (up to ±{100 * z * sd.max():.0f} cm)")
    ax.plot(ps, pe, color="tab:blue", lw=1.5, label="planned CoG path (4 s)")
    ax.set_xlim(s0 - 15, s0 + 125)
    ax.set_ylim(road.right_edge - 1, road.left_edge + 1)
    ax.set_xlabel("s (m)")
    ax.set_ylabel("e_y (m)")
    ax.set_title(f"SMPC (p = 0.9) plan in replayed highway traffic ({env_id}): bodies now "
                 "(grey), the planner's ellipses around them at 0-4 s (dashed)", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(args.out, bbox_inches="tight")
    print(f"wrote {args.out} (lateral extent of the plan {best_dy:.2f} m)")


if __name__ == "__main__":
    main()
