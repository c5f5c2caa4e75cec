"""The SMPC on every shipped NGSIM scene: collision and cost rates, and a figure of each
episode it fails (a collision or any constraint violation).

    smpc-gym bench --agents smpc_p0.9 --envs NGSIM --episodes 58 --workers 2 --out out/ngsim
    python benchmarks/ngsim_failures.py out/ngsim     # -> out/ngsim/failures/*.png

Seeds 10000-10057 play the 58 episodes once each (episode = seed mod 58). Each figure is the
road from above in the road frame (s along, e_y across; lane lines from the recording): the
ego's path, every recorded vehicle's path over the episode (grey) and the bodies at the
terminal step (or the first step outside the bounds): the ego's in the agent's colour at its
heading, the others dark grey (road-aligned).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from smpc_gym.benchmark.metrics import wilson_ci
from smpc_gym.envs.ngsim import ngsim_recording_path
from smpc_gym.obstacles.recording import TrafficRecording
from smpc_gym.obstacles.replay import ReplayStream


def _rect(ax, s, e_y, length, width, heading=0.0, **kw):
    from matplotlib.patches import Rectangle

    ax.add_patch(Rectangle((s - 0.5 * length, e_y - 0.5 * width), length, width,
                           angle=float(np.degrees(heading)), rotation_point="center", **kw))


def main(folder: Path, agent: str = "smpc_p0.9") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec = TrafficRecording.load(ngsim_recording_path())
    pv, meta = rec.meta["provenance"], rec.meta
    rows = [r for r in csv.DictReader((folder / "episodes.csv").open())
            if r["scenario"] == "NGSIM" and r["agent"] == agent and r["status"] == "ok"]
    if not rows:
        raise SystemExit(f"no finished NGSIM episodes of {agent} in {folder}")
    n = len(rows)
    coll = sum(float(r["collision"]) > 0 for r in rows)
    fault = sum(float(r["collision_at_fault"]) > 0 for r in rows)
    cost = sum(float(r["any_violation"]) > 0 for r in rows)
    manifest = json.loads((folder / "manifest.json").read_text())
    kwargs = manifest["suite"]["scenarios"].get("NGSIM", {}).get("kwargs") or {}
    stream = ReplayStream(rec, float(meta["dt"]), episodes=kwargs.get("episodes", "all"))
    episodes = {stream.episode_for_seed(int(r["seed"])) for r in rows}
    print(f"{agent} on NGSIM-v0: {n} episodes ({len(episodes)} distinct scenes)")
    for what, k in (("collision", coll), ("at-fault collision", fault),
                    ("any violation (cost)", cost)):
        _, lo, hi = wilson_ci(k, n)
        print(f"  {what}: {k}/{n} = {k / n:.3f} [{lo:.3f}, {hi:.3f}]")
    steps = sum(int(r["steps"]) for r in rows)
    viol = sum(float(r["violation_rate"]) * int(r["steps"]) for r in rows)
    print(f"  violating steps: {viol:.0f}/{steps} = {viol / steps:.4f}")
    out = folder / "failures"
    out.mkdir(exist_ok=True)
    lw, ref, n_lanes = meta["lane_width"], meta["reference_lane"], meta["n_lanes"]
    edges = [(i - ref - 0.5) * lw for i in range(n_lanes + 1)]
    print("| seed | episode | replaced vehicle | start s | reason | min clearance m | "
          "violation rate | figure |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if not (float(r["collision"]) > 0 or float(r["any_violation"]) > 0):
            continue
        seed = int(r["seed"])
        e = stream.episode_for_seed(seed)
        z = np.load(folder / "trajectories" / f"NGSIM__{agent}__{seed}.npz")
        s, ey, obst, half = z["s"], z["e_y"], z["obstacles"], z["obstacle_half"]
        ego_w, ego_l = 1.9, 4.8
        lo_b, hi_b = z["bounds"]
        bad = np.flatnonzero((ey[1:] < lo_b) | (ey[1:] > hi_b))
        if r["reason"] in ("collision", "offroad", "stalled", "spun_out"):
            k = len(obst) - 1  # the terminal step
        else:  # the first step outside the bounds
            k = int(bad[0]) if bad.size else len(obst) - 1
        fig, ax = plt.subplots(figsize=(10, 3.2))
        for y in edges:
            ax.axhline(y, color="0.7", lw=0.8, ls="-" if y in (edges[0], edges[-1]) else "--")
        for j in range(obst.shape[1]):
            ax.plot(obst[:, j, 0], obst[:, j, 1], color="0.75", lw=0.8)
            if np.isfinite(obst[k, j, 0]):
                _rect(ax, obst[k, j, 0], obst[k, j, 1], 2 * half[k, j, 0], 2 * half[k, j, 1],
                      color="0.3", alpha=0.8)
        ax.plot(s, ey, color="tab:blue", lw=1.5, label=f"{agent} (ego)")
        _rect(ax, s[k + 1], ey[k + 1], ego_l, ego_w, z["states"][k + 1, 3],
              color="tab:blue", alpha=0.8)
        ax.set_xlim(s.min() - 20, s.max() + 20)
        ax.set_ylim(edges[0] - 1, edges[-1] + 1)
        ax.set_xlabel("s (m)")
        ax.set_ylabel("e_y (m)")
        ax.set_title(f"NGSIM seed {seed}: episode {e}, ego replaces vehicle "
                     f"{pv['ego_vehicle'][e]} at t = {pv['ego_start_time'][e]} s; "
                     f"{r['reason'] or 'bound violation'} at t = {(k + 1) * meta['dt']:.2f} s, "
                     f"v = {z['states'][k + 1, 0]:.1f} m/s",
                     fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        path = out / f"NGSIM_{agent}_{seed}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        print(f"| {seed} | {e} | {pv['ego_vehicle'][e]} | {rec.ego_start[e, 0]:.1f} | "
              f"{r['reason'] or '-'} | {float(r['min_clearance']):.2f} | "
              f"{float(r['violation_rate']):.3f} | {path.name} |")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="results folder of the bench run")
    ap.add_argument("--agent", default="smpc_p0.9")
    args = ap.parse_args()
    main(args.folder, args.agent)
