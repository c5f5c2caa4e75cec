"""Study: does p hold over the whole horizon, for road bounds as well as obstacles?

Open loop, on the ``-v1`` ids (the forecast covers the horizon; ``version: v0`` runs the same
check on the ``-v0`` ids, whose forecast ends after 40 control steps). In each seed's
closed-loop SMPC episode, the first plan with an active road bound at any step 1 <= k <= T
(the planned e_y within 1 cm of its tightened bound, tightening > 1 mm) and the first with an
active obstacle half-plane (the same test on its slack) are taken. N worlds are drawn from the
env's own error model, conditioned on what the agent saw:

* the wind: the forecast with its errors re-drawn. The forecast of the episode is
  ``sign * profile(s; features shifted by delta) + bias + trend t + phi^j tau_0``; world i's
  truth is ``sign * profile(s + z_i; shifted by delta) + bias - b_i + (trend - g_i) t +
  tau_i(t)`` with ``z_i``, ``b_i``, ``g_i`` drawn from the published location, bias and trend
  std and ``tau_i`` an AR(1) path of the turbulence from tau_0, evaluated where the sampled
  vehicle really is and when it gets there;
* each detected obstacle: the planner's estimate (the tracked detection,
  agents/tracking.py) minus a draw of its error, with the std the planner was given.

The real plant (RK4 sub-steps of the env) is rolled out with the plan's inputs and its feedback
``u = h + K (x - z)``. For every active constraint the violation fraction of the untightened
constraint is set against 1 - p (Monte Carlo standard error), and the share of its planned
variance that comes from the detection (obstacles) is reported. Along the whole horizon: the
planned-vs-sampled e_y mean offset in planned std and the ratio of the sampled to the planned
e_y std, at every k. The fallback share (plans below the requested p) of the episodes up to
the analysed plan is reported too.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from ..agents.smpc_agent import SMPCAgent
from ..envs.layout import EGO
from ..vehicle.dynamics import rk4_step_batch
from ..wind import mean_profile
from .common import StudyResult, figure, save_figure

ACTIVE_SLACK = 0.01  # m: a constraint whose planned slack is below this is active
MIN_GAMMA = 1e-3  # m: a constraint tightened by less than this promises nothing measurable
MIN_STD = 0.005  # m: planned e_y std below this is not compared (ratio of two tiny numbers)


@dataclass(frozen=True)
class HorizonConfig:
    ps: tuple[float, ...] = (0.9, 0.99)
    cells: tuple[tuple[str, str], ...] = (("StaticObstacle", "car"), ("StaticObstacle", "bus"),
                                          ("Crosswind", "car"), ("Crosswind", "bus"),
                                          ("CurvedRoad", "bus"))
    seeds: tuple[int, ...] = tuple(range(98_000, 98_020))
    samples: int = 1000
    max_steps: int = 400
    workers: int = 2
    version: str = "v1"
    """Env version: "v1" (the forecast by position over the horizon) or "v0" (40 steps)."""


def _active(plan) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Active road rows [(k, side)] and obstacle rows [(j, k)] of a plan (k = 0 .. T-1 is the
    state at step k + 1)."""
    z = plan.states[1:]
    road = []
    if plan.status == "optimal":
        g = plan.gamma_road
        lo, hi = plan.road_bounds
        for side, slack in ((1, hi - g - z[:, 4]), (-1, z[:, 4] - (lo + g))):
            for k in np.flatnonzero((slack < ACTIVE_SLACK) & (g > MIN_GAMMA)):
                road.append((int(k), side))
    obst = []
    if plan.status == "optimal":
        for j in np.flatnonzero(plan.active):
            slack = plan.normals[j, :, 0] * z[:, 5] + plan.normals[j, :, 1] * z[:, 4] \
                - plan.rhs[j]
            for k in np.flatnonzero((slack < ACTIVE_SLACK)
                                    & (plan.gamma_obstacles[j] > MIN_GAMMA)):
                obst.append((int(j), int(k)))
    return road, obst


def _first_active_plans(agent, env, seed: int, max_steps: int) -> dict[str, tuple]:
    """Run the SMPC; the first plan with an active road row and the first with an active
    obstacle row: {kind: (obs, plan, rows, s_abs, turbulence now, the obstacle slots the plan
    was made from)} (either may be missing)."""
    obs, _ = env.reset(seed=seed)
    agent.reset()
    found: dict[str, tuple] = {}
    for _ in range(max_steps):
        s_abs = float(env.unwrapped.state[5])
        turb = float(env.unwrapped.wind_state.turbulence)
        action, _ = agent.predict(obs)
        plan = agent.last_plan
        for kind, rows in zip(("road", "obstacle"), _active(plan), strict=True):
            if rows and kind not in found:
                found[kind] = (obs.copy(), plan, rows, s_abs, turb,  # a new Plan each step
                               agent.inputs[0].obstacles)
        if len(found) == 2:
            break
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    return found


def _worlds(plan, obs, s_abs, turb0, cfg, wind, planner, rng, n):
    """The plant rolled out in n worlds of re-drawn forecast errors (module docstring)."""
    T, dt, sp = plan.inputs.shape[0], cfg.dt, cfg.wind
    z_loc = rng.standard_normal(n) * sp.forecast_location_std
    b = rng.standard_normal(n) * sp.forecast_bias_std
    g = rng.standard_normal(n) * sp.forecast_error_growth
    tau = np.full(n, turb0)
    phi = wind.phi
    K = planner.feedback_gain(float(obs[EGO][0]))
    prm = cfg.params.as_array()
    ks, kv = cfg.road.knots()
    X = np.zeros((n, T + 1, 6))
    X[:, 0] = plan.states[0]
    X[:, 0, 5] = s_abs  # rolled out in road coordinates: the curvature is the road's at s
    for k in range(T):
        t = k * dt
        s_now = X[:, k, 5]
        prof = np.array([mean_profile(float(s + z), sp.mean, wind.table, wind.shift)
                         for s, z in zip(s_now, z_loc, strict=True)])
        wy = wind.sign * prof + wind.bias - b + (wind.trend - g) * t + tau
        err = X[:, k] - plan.states[k][None]
        err[:, 5] -= s_abs
        u = np.clip(plan.inputs[k][None] + err @ K.T, planner.u_min, planner.u_max)
        X[:, k + 1] = rk4_step_batch(X[:, k].copy(), u, dt, cfg.n_substeps, ks, kv,
                                     np.full(n, sp.longitudinal), wy, prm)
        tau = phi * tau + sp.turbulence_std * np.sqrt(1 - phi * phi) * rng.standard_normal(n)
    X[:, :, 5] -= s_abs  # back in the plan's frame (s = 0 at the ego when planning)
    return X


def plan_check(scenario: str, vehicle: str, p: float, seed: int, n: int,
               max_steps: int = 400, version: str = "v1") -> dict:
    """The Monte Carlo of one seed's first road-active and first obstacle-active plan (module
    docstring): {"rows": [one row per kind found]}."""
    env = gym.make(f"smpc_gym/{scenario}-{version}", vehicle=vehicle)
    agent = SMPCAgent(env, p=p, solver="piqp")  # exact plans: the promise, not the solver
    found = _first_active_plans(agent, env, seed, max_steps)
    cfg, wind = env.unwrapped.config, env.unwrapped.wind_state
    planner = agent.planners[0]
    below = agent.below_p_share["total"]
    env.close()
    rows = []
    for kind, (obs, plan, active, s_abs, turb0, slots) in sorted(found.items()):
        rng = np.random.default_rng([seed, int(round(1000 * p)), kind == "road"])
        X = _worlds(plan, obs, s_abs, turb0, cfg, wind, planner, rng, n)
        T, dt = plan.inputs.shape[0], cfg.dt
        ey = X[:, 1:, 4]
        row = {"scenario": scenario, "vehicle": vehicle, "p": p, "seed": seed, "samples": n,
               "kind": kind, "episode_below_p_share": below}
        if kind == "road":  # the most tightened active road row
            k, side = max(active, key=lambda r: plan.gamma_road[r[0]])
            bound = plan.road_bounds[1 if side > 0 else 0][k]
            viol = ey[:, k] > bound if side > 0 else ey[:, k] < bound
            row.update(step=k + 1, violation=float(viol.mean()),
                       gamma_m=float(plan.gamma_road[k]), detection_share=0.0,
                       planned_std_m=float(np.sqrt(max(plan.sigma[k + 1, 4, 4], 0.0))))
        else:  # the most tightened active obstacle row
            j, k = max(active, key=lambda r: plan.gamma_obstacles[r[0], r[1]])
            slot = slots[j]
            e = rng.standard_normal((n, 2)) * slot[7:9]
            nrm = plan.normals[j, k]
            r0 = plan.rhs[j, k] - plan.gamma_obstacles[j, k]
            proj = nrm[0] * X[:, k + 1, 5] + nrm[1] * X[:, k + 1, 4]
            viol = proj < r0 - e @ nrm
            S = plan.sigma[k + 1][np.ix_([5, 4], [5, 4])]
            grow = (slot[9] * (k + 1) * dt) ** 2
            det = nrm[0] ** 2 * (slot[7] ** 2 + grow) + nrm[1] ** 2 * (slot[8] ** 2 + grow)
            row.update(step=k + 1, violation=float(viol.mean()),
                       gamma_m=float(plan.gamma_obstacles[j, k]),
                       detection_share=float(det / max(det + nrm @ S @ nrm, 1e-18)),
                       planned_std_m=float(np.sqrt(det + nrm @ S @ nrm)))
        row["mc_se"] = float(np.sqrt(max(row["violation"] * (1 - row["violation"]),
                                         p * (1 - p)) / n))
        sd_plan = np.sqrt(np.maximum(plan.sigma[1:, 4, 4], 0.0))
        keep = sd_plan > MIN_STD
        safe = np.maximum(sd_plan, 1e-12)
        ratio = np.where(keep, ey.std(axis=0) / safe, np.nan)
        offset = np.where(keep, (ey.mean(axis=0) - plan.states[1:, 4]) / safe, np.nan)
        for kk in (10, 20, 40, 60, 80):
            if kk <= T:
                row[f"spread_ratio_k{kk}"] = round(float(ratio[kk - 1]), 3)
                row[f"offset_std_k{kk}"] = round(float(offset[kk - 1]), 3)
        if keep.any():
            row["spread_ratio_min"] = round(float(np.nanmin(ratio)), 3)
            row["spread_ratio_max"] = round(float(np.nanmax(ratio)), 3)
            row["offset_std_max_abs"] = round(float(np.nanmax(np.abs(offset))), 3)
        rows.append(row)
    return {"rows": rows}


def _task(args):
    return plan_check(*args)


def run(cfg: HorizonConfig, out: Path) -> StudyResult:
    tasks = [(scen, veh, p, seed, cfg.samples, cfg.max_steps, cfg.version)
             for scen, veh in cfg.cells for p in cfg.ps for seed in cfg.seeds]
    if cfg.workers > 1:
        with ProcessPoolExecutor(cfg.workers) as ex:
            results = list(ex.map(_task, tasks))
    else:
        results = [_task(t) for t in tasks]
    rows = [r for res in results if res for r in res["rows"]]
    figs = _figure(rows, cfg, out)
    claims, text = _write_up(rows, cfg)
    keys = sorted({k for r in rows for k in r})
    text = f"Env version {cfg.version}, {cfg.samples} worlds per plan.\n\n" + text
    return StudyResult("horizon", [{k: r.get(k, "") for k in keys} for r in rows], figs, text,
                       claims)


def _pooled(sel, p):
    n = sum(r["samples"] for r in sel)
    v = sum(r["violation"] * r["samples"] for r in sel) / n
    return v, float(np.sqrt(max(v * (1 - v), p * (1 - p)) / n))


def _cells(rows):
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault((r["kind"], r["scenario"], r["vehicle"], r["p"]), []).append(r)
    return out


def _figure(rows, cfg, out: Path) -> list[Path]:
    plt = figure()
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    risk = np.array([1 - p for p in cfg.ps])
    grid = np.geomspace(risk.min() * 0.5, risk.max() * 2.0, 50)
    cells = _cells(rows)
    for ax, kind in zip(axes, ("road", "obstacle"), strict=True):
        ax.plot(grid, grid, "k--", lw=1, label="promise 1 - p")
        ax.fill_between(grid, 0.5 * grid, grid, color="0.9", label="[0.5, 1] (1 - p)")
        for scen, veh in cfg.cells:
            pts = [(1 - p, *_pooled(cells[(kind, scen, veh, p)], p)) for p in cfg.ps
                   if (kind, scen, veh, p) in cells
                   and _mean(cells[(kind, scen, veh, p)], "planned_std_m") >= MIN_STD]
            if pts:
                x, v, se = np.array(pts).T
                ax.errorbar(x, np.maximum(v, 1e-4), yerr=3 * se, marker="o", capsize=3,
                            label=f"{scen}, {veh}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("1 - p (promised violation probability)")
        ax.set_title(f"{kind} constraints, active at any step 1..T (planned std >= 5 mm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[0].set_ylabel("Monte Carlo violation fraction (+- 3 SE)")
    path = save_figure(fig, out, "horizon")
    return [path]


def _mean(sel, key):
    vals = [r[key] for r in sel if r.get(key, "") != "" and np.isfinite(r[key])]
    return float(np.mean(vals)) if vals else float("nan")


def _write_up(rows, cfg):
    lines = ["Per cell: plans (one per seed whose episode reached an active constraint), the "
             "pooled violation fraction of the untightened constraint at its active step, "
             "whether it lies in [0.5 (1-p), (1-p) + 3 SE], the detection's share of an "
             "obstacle row's planned variance, the e_y spread ratio (sampled / planned std, "
             "mean over plans of its minimum and maximum over k) and the largest |mean offset| "
             "in planned std over k (mean over plans), and the share of those episodes' steps "
             "planned below p.", "",
             "| constraint | scenario | vehicle | p | plans | violation | 1 - p | in band | "
             "detection share | spread min | spread max | max offset (std) | below p |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    band_ok = True
    for (kind, scen, veh, p), sel in sorted(_cells(rows).items()):
        v, se = _pooled(sel, p)
        if _mean(sel, "planned_std_m") < MIN_STD:  # nothing random to promise about
            band = "n/a (planned std < 5 mm)"
        else:
            ok = 0.5 * (1 - p) <= v <= (1 - p) + 3 * se
            band_ok &= ok
            band = "yes" if ok else "NO"
        lines.append(f"| {kind} | {scen} | {veh} | {p} | {len(sel)} | {v:.4f} | {1 - p:.2f} | "
                     f"{band} | {_mean(sel, 'detection_share'):.2f} | "
                     f"{_mean(sel, 'spread_ratio_min'):.2f} | "
                     f"{_mean(sel, 'spread_ratio_max'):.2f} | "
                     f"{_mean(sel, 'offset_std_max_abs'):.2f} | "
                     f"{_mean(sel, 'episode_below_p_share'):.1%} |")
    cells = _cells(rows).values()
    offset_ok = all(not _mean(sel, "offset_std_max_abs") >= 1.0 for sel in cells)
    spread = [(_mean(sel, "spread_ratio_min"), _mean(sel, "spread_ratio_max")) for sel in cells]
    spread_ok = all(lo >= 0.8 and hi <= 1.25 for lo, hi in spread if np.isfinite(lo))
    claims = {"every cell's violation within [0.5 (1 - p), (1 - p) + 3 SE] (cells with a planned "
              "std of at least 5 mm)": bool(band_ok),
              "mean offset below one planned std at every k (mean over plans)": bool(offset_ok),
              "e_y spread ratio within 0.8-1.25 at every k (mean over plans of its minimum and "
              "maximum)": bool(spread_ok)}
    return claims, "\n".join(lines)
