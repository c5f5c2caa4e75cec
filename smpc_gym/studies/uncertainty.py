"""Study: uncertainty assessment (results "uncertainty assessment"; thesis 3.1.8): the
model-mismatch covariance Sigma_w from `smpc-gym estimate-noise` against scaled versions.
For each scale, receding-horizon SMPC on StaticObstacle-v0 over many seeds: how the plan's
predicted e_y at 0.5 s and 1 s compares with where the vehicle then was (error normalised by
the plan's own sqrt(Sigma_k): std 1 = calibrated), the rate at which the executed e_y leaves
the plan's +- Phi^{-1}(p) sigma band (nominal 2 (1 - p)), and the price in conservativeness
(clearance, path length, lateral excursion)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..envs.rollout import rollout
from ..planning.uncertainty import risk_quantile
from .common import StudyResult, figure, make_study_env, monotone, save_figure


@dataclass(frozen=True)
class UncertaintyConfig:
    scales: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)
    seeds: tuple[int, ...] = tuple(range(10))
    p: float = 0.9
    leads: tuple[int, ...] = (10, 20)


def run(cfg: UncertaintyConfig, out: Path) -> StudyResult:
    from ..agents import SMPCAgent

    plt = figure()
    zq = risk_quantile(cfg.p)
    rows, paths = [], {}
    for scale in cfg.scales:
        z = {h: [] for h in cfg.leads}
        clear, ratio, excursion, hits = [], [], [], 0
        for seed in cfg.seeds:
            env = make_study_env("StaticObstacle")
            agent = SMPCAgent(env, p=cfg.p, noise_scale=scale)
            ep = rollout(env, agent, seed, info_keys=("clearance",), record_plans=True)
            env.close()
            plans = [(pl.states[:, 4], np.sqrt(np.maximum(pl.sigma[:, 4, 4], 0.0)))
                     for pl in ep.plans]
            s_exec, ey_exec = ep.states[:, 5], ep.states[:, 4]
            mc = float(ep.infos["clearance"].min())
            for k, (ey_plan, sig) in enumerate(plans):
                for h in cfg.leads:
                    if k + h < ey_exec.size and sig[h] > 1e-9:
                        z[h].append((ey_exec[k + h] - ey_plan[h]) / sig[h])
            seg = np.hypot(np.diff(s_exec), np.diff(ey_exec))
            clear.append(mc)
            ratio.append(seg.sum() / (s_exec[-1] - s_exec[0]))
            excursion.append(float(np.abs(ey_exec).max()))
            hits += ep.reason == "collision"
            if seed == cfg.seeds[0]:
                paths[scale] = (s_exec, ey_exec)
        row = {"noise_scale": scale, "p": cfg.p, "episodes": len(cfg.seeds),
               "collisions": hits, "min_clearance_m": round(float(np.min(clear)), 4),
               "mean_min_clearance_m": round(float(np.mean(clear)), 4),
               "path_length_ratio": round(float(np.mean(ratio)), 6),
               "max_excursion_m": round(float(np.mean(excursion)), 4)}
        for h in cfg.leads:
            zz = np.array(z[h])
            row[f"z_std_{h}"] = round(float(zz.std()), 4)
            row[f"band_exit_rate_{h}"] = round(float(np.mean(np.abs(zz) > zq)), 4)
        rows.append(row)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for scale, (s, ey) in paths.items():
        axes[0].plot(s, ey, label=f"Sigma_w x {scale:g}")
    axes[0].set_xlabel("s (m)")
    axes[0].set_ylabel("executed e_y (m)")
    axes[0].set_title(f"executed paths, seed {cfg.seeds[0]}")
    for h, mk in zip(cfg.leads, ("o-", "s-"), strict=False):
        axes[1].plot(cfg.scales, [r[f"band_exit_rate_{h}"] for r in rows], mk,
                     label=f"lead {h * 0.05:g} s")
    axes[1].axhline(2 * (1 - cfg.p), color="k", ls="--", label="nominal 2(1-p)")
    axes[1].set_xscale("log", base=2)
    axes[1].set_xlabel("Sigma_w scale")
    axes[1].set_ylabel("executed e_y outside the plan's band")
    axes[2].plot(cfg.scales, [r["mean_min_clearance_m"] for r in rows], "o-",
                 label="mean min clearance (m)")
    axes[2].plot(cfg.scales, [r["max_excursion_m"] for r in rows], "s-",
                 label="mean max |e_y| (m)")
    axes[2].set_xscale("log", base=2)
    axes[2].set_xlabel("Sigma_w scale")
    axes[2].set_title("conservativeness")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    path = save_figure(fig, out, "uncertainty")
    h = cfg.leads[-1]
    claims = {"the band-exit rate falls as Sigma_w is scaled up": monotone(
                  [r[f"band_exit_rate_{h}"] for r in rows], increasing=False, tol=0.01),
              "clearance does not shrink as Sigma_w is scaled up (more conservative)":
                  rows[-1]["mean_min_clearance_m"] >= rows[0]["mean_min_clearance_m"] - 0.005,
              "executed deviations from a plan are not Sigma_w's: the normalised error's std "
              "is far above 1 at every scale (replanning, not model mismatch, moves the path)":
                  all(r[f"z_std_{h}"] > 3.0 for r in rows)}
    dclear = rows[-1]["mean_min_clearance_m"] - rows[0]["mean_min_clearance_m"]
    one = next(r for r in rows if r["noise_scale"] == 1.0) if 1.0 in cfg.scales else rows[0]
    text = (f"Receding-horizon SMPC (p = {cfg.p}) on StaticObstacle-v0, {len(cfg.seeds)} seeds "
            f"per scale. With the estimated Sigma_w (scale 1) the executed e_y leaves the "
            f"plan's +-{zq:.2f} sigma band {one[f'band_exit_rate_{h}']:.1%} of the time at "
            f"{h * 0.05:g} s lead (nominal {2 * (1 - cfg.p):.0%}); the normalised error has std "
            f"{one[f'z_std_{h}']:.2f}. "
            + "Per scale (band exit at the longest lead / mean min clearance / path ratio): "
            + "; ".join(f"x{r['noise_scale']:g}: {r[f'band_exit_rate_{h}']:.1%} / "
                        f"{r['mean_min_clearance_m']:.2f} m / {r['path_length_ratio']:.4f}"
                        for r in rows)
            + f". Findings: (1) the mismatch-only Sigma_w is over-confident about the "
              "closed-loop path: the planner re-plans every step (a changed passing manoeuvre, "
              "the detection jitter of the obstacle), which moves the executed path further "
              "than the one-step model error does; scaling Sigma_w up brings the band-exit "
              f"rate toward nominal. (2) The price in clearance is small here "
              f"({dclear:+.3f} m from the smallest to the largest scale): the obstacle's "
              "tightening is dominated by its detection std, not by Sigma_w. Conservativeness "
              "therefore comes mainly from p and the obstacle uncertainty; that trade-off is "
              "the one the thesis concludes with. (3) This is no calibration of the chance "
              "constraints: a plan's Sigma describes the spread of ONE plan executed with its "
              "feedback law, while this closed loop replans each step on new detections; with "
              "the exact discretisation Sigma_w is about 100x smaller than the thesis's Euler "
              "one, hence the normalised std of 30-100 (it was about 4 with Euler). Whether p "
              "holds is measured by `smpc-gym study calibration`.")
    return StudyResult("uncertainty", rows, [path], text, claims)
