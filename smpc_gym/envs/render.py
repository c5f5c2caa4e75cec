"""Top-down rendering with matplotlib: road, inflated obstacles, ego, wind arrows, plan."""

from __future__ import annotations

import numpy as np

from . import core
from .config import ScenarioConfig


class TopDownRenderer:
    """Draws the road-aligned frame (s horizontal, e_y vertical) around the ego."""

    def __init__(self, cfg: ScenarioConfig, human: bool = False, width_m: float = 120.0,
                 ego_color: str = "tab:blue"):
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self.plt, self.cfg, self.human, self.width_m = plt, cfg, human, width_m
        self.ego_color = ego_color  # the agent's colour (smpc_gym.benchmark.figures)
        self.fig, self.ax = plt.subplots(figsize=(8, 2.6), dpi=80)

    def draw(self, st, frame, cfgv, wtab, plan):
        from matplotlib.patches import Ellipse, Rectangle

        ax, road, p = self.ax, self.cfg.road, self.cfg.params
        ax.clear()
        s, ey = st[core.S_S], st[core.S_EY]
        x0, x1 = s - 0.25 * self.width_m, s + 0.75 * self.width_m
        ax.axhspan(road.right_edge, road.left_edge, color="0.85")
        for i in range(1, road.n_lanes):
            ax.axhline(road.right_edge + i * road.lane_width, color="w", ls="--", lw=1)
        lo, hi = road.bounds(0.5 * p.width)
        ax.axhline(lo, color="black", lw=0.6, ls=":")
        ax.axhline(hi, color="black", lw=0.6, ls=":")
        if frame is not None:
            for i in np.flatnonzero(frame.active):
                so, eo = frame.pos[i]
                a, b = frame.half[i, 0] + 0.5 * p.length, frame.half[i, 1] + 0.5 * p.width
                ax.add_patch(Ellipse((so, eo), 2 * a, 2 * b, fc="0.45", alpha=0.35))
                ax.add_patch(Rectangle((so - frame.half[i, 0], eo - frame.half[i, 1]),
                                       2 * frame.half[i, 0], 2 * frame.half[i, 1], fc="0.2"))
        ax.add_patch(Rectangle((s - 0.5 * p.length, ey - 0.5 * p.width), p.length, p.width,
                               angle=float(np.rad2deg(st[core.S_EPSI])), rotation_point="center",
                               fc=self.ego_color))
        if plan is not None and len(plan):  # rows (s, e_y[, std of e_y]): line and band
            if plan.shape[1] >= 3:
                ax.fill_between(plan[:, 0], plan[:, 1] - plan[:, 2], plan[:, 1] + plan[:, 2],
                                color="0.6", alpha=0.5, lw=0, label="plan +-1 sigma")
            ax.plot(plan[:, 0], plan[:, 1], "-", color="black", lw=1.2, label="plan")
        from ..wind import mean_profile

        for xs in np.linspace(x0 + 5, x1 - 5, 8):
            w = cfgv[0]["wind_sign"] * mean_profile(xs, cfgv[0]["wind_mean"], wtab, 0.0)
            if abs(w) > 0.2:
                y = road.right_edge if w > 0 else road.left_edge
                ax.annotate("", (xs, y + 0.15 * w), (xs, y),
                            arrowprops={"arrowstyle": "->", "color": "0.3"})
        ax.set_xlim(x0, x1)
        ax.set_ylim(road.right_edge - 3, road.left_edge + 3)
        ax.set_xlabel("s (m)")
        ax.set_ylabel("e_y (m)")
        ax.set_title(f"t = {st[core.S_T]:.2f} s   vx = {st[core.S_VX]:.1f} m/s", fontsize=9)
        self.fig.tight_layout()
        self.fig.canvas.draw()
        img = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self.plt.pause(1e-3)
            return None
        return img

    def close(self):
        self.plt.close(self.fig)
