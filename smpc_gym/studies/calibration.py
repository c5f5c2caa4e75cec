"""Study: does the risk parameter keep its promise? (not in the thesis)

(a) Open loop. At the first control step of a closed-loop SMPC episode where an obstacle
    constraint is active (its planned slack below 1 cm), N worlds are drawn from the env's own
    generative model conditioned on what the agent saw: the true obstacle is the planner's
    estimate (the tracked detection, agents/tracking.py) minus an error with the std the
    planner was given (the per-episode offset and what tracking left of the per-step
    jitter); the true wind is the forecast plus an error path of
    the env's forecast-error process (bias, trend, AR(1) turbulence from zero, the gust
    location error evaluated where the sampled vehicle really is). The real plant (RK4
    sub-steps) is rolled with the plan's inputs and its feedback law u = h + K (x - z). Per
    constraint (the active obstacle half-plane, an active road bound) the violation fraction
    of the untightened constraint is set against 1 - p, with a Monte Carlo standard error.
    The same samples give the planned-vs-sampled mean offset at the active step (in planned
    standard deviations), the e_y spread ratio along the horizon and body contacts.
(b) Closed loop: the per-episode body-contact rate of the receding-horizon SMPC over many
    seeds, with Wilson intervals, against 1 - p.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from ..agents.smpc_agent import SMPCAgent
from ..benchmark.metrics import wilson_ci
from ..envs.layout import EGO, road_info, wind_forecast
from ..envs.rollout import rollout
from ..obstacles.geometry import rectangles_signed_distance
from ..vehicle.dynamics import rk4_step_batch
from ..wind import mean_profile
from .common import StudyResult, figure, make_study_env, save_figure

ACTIVE_SLACK = 0.01  # m: a constraint whose planned slack is below this is active
MAX_ACTIVE_STEP = 40  # the active step lies in the first 2 s of the plan (mid-avoidance)


@dataclass(frozen=True)
class CalibrationConfig:
    ps: tuple[float, ...] = (0.6, 0.8, 0.9, 0.95, 0.99)
    scenarios: tuple[str, ...] = ("StaticObstacle", "Crosswind")
    vehicles: tuple[str, ...] = ("car", "bus")
    samples: int = 2000
    open_loop_seeds: tuple[int, ...] = (10000, 10001, 10002, 10003)
    closed_loop_ps: tuple[float, ...] = (0.9, 0.95, 0.99)
    closed_loop_scenarios: tuple[str, ...] = ("StaticObstacle", "Crosswind")
    closed_loop_seeds: int = 200
    workers: int = 2


@njit(cache=True)
def _contacts(X, centers, head_o, half_o, ego_len, ego_wid):
    """Per sample: did the ego body (X (N, T, 6)) touch the obstacle body (centers (N, T, 2))
    at any step (straight road)."""
    n, t = X.shape[0], X.shape[1]
    hit = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        for k in range(t):
            d = rectangles_signed_distance(X[i, k, 5], X[i, k, 4], X[i, k, 3], ego_len, ego_wid,
                                           centers[i, k, 0], centers[i, k, 1], head_o,
                                           2.0 * half_o[0], 2.0 * half_o[1])
            if d < 0.0:
                hit[i] = True
                break
    return hit


def _active_step(agent, env, seed, max_steps=400):
    """Run the SMPC until its plan has an active obstacle constraint; returns (obs, plan,
    slot, k, s_abs, slots) or None; ``slots`` are the obstacle slots the plan was made from
    (the tracked detections, agents/tracking.py)."""
    obs, _ = env.reset(seed=seed)
    agent.reset()
    for _ in range(max_steps):
        s_abs = env.unwrapped.state[5]
        action, _ = agent.predict(obs)
        plan = agent.last_plan
        if plan.status == "optimal" and plan.active.any():
            z = plan.states[1:]
            for j in np.flatnonzero(plan.active):
                slack = plan.normals[j, :, 0] * z[:, 5] + plan.normals[j, :, 1] * z[:, 4] \
                    - plan.rhs[j]
                k = int(np.argmin(slack))
                if (slack[k] < ACTIVE_SLACK and plan.gamma_obstacles[j, k] > 1e-3
                        and 2 <= k < MAX_ACTIVE_STEP):
                    return obs, plan, int(j), k, float(s_abs), agent.inputs[0].obstacles
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            return None
    return None


def open_loop(scenario: str, vehicle: str, p: float, seed: int, n: int) -> dict | None:
    """One open-loop Monte Carlo of an active plan (module docstring, part a)."""
    env = make_study_env(scenario, vehicle=vehicle)
    # the exact solver: the plan's nominal must follow its inputs through the model to well
    # under its planned std along the normal (about 1 mm here); a plan OSQP left within 1 cm
    # of its dynamics rows is off by several of those
    agent = SMPCAgent(env, p=p, solver="piqp")
    found = _active_step(agent, env, seed)
    if found is None:
        return None
    obs, plan, j, k_act, s_abs, slots = found
    cfg = env.unwrapped.config
    wind = env.unwrapped.wind_state
    planner = agent.planners[0]
    rng = np.random.default_rng(seed)
    T, dt = plan.inputs.shape[0], cfg.dt
    slot = slots[j]
    # the true obstacle: the planner's estimate minus an error of the std it was given
    e = rng.standard_normal((n, 2)) * slot[7:9]
    centers = plan.obstacle_centers[j][None] - e[:, None, :]  # (n, T, 2), planner frame
    # the true wind: forecast + an error path of the env's forecast-error process
    w_mean, _ = wind_forecast(obs.astype(float))
    w_mean = np.asarray(w_mean, float)
    sp = cfg.wind
    bias = rng.standard_normal(n) * sp.forecast_bias_std
    trend = rng.standard_normal(n) * sp.forecast_error_growth
    zloc = rng.standard_normal(n) * sp.forecast_location_std
    tau = np.zeros(n)
    phi = wind.phi
    vx0 = float(obs[EGO][0])
    K = planner.feedback_gain(vx0)
    prm = cfg.params.as_array()
    ks, kv = cfg.road.knots()
    X = np.zeros((n, T + 1, 6))
    X[:, 0] = plan.states[0]
    u_lo, u_hi = planner.u_min, planner.u_max

    def profile(s):
        return np.array([wind.sign * mean_profile(float(v), sp.mean, wind.table, wind.shift)
                         for v in np.ravel(s)])

    for k in range(T):
        jf = min(k, w_mean.size - 1)
        s_now = s_abs + X[:, k, 5]
        s_assumed = s_abs + vx0 * k * dt
        loc = (profile(s_now + zloc) - profile(np.array([s_assumed]))[0]
               if sp.forecast_location_std > 0 else 0.0)
        wy = w_mean[jf] + loc - bias - trend * k * dt + tau
        u = plan.inputs[k][None] + (X[:, k] - plan.states[k][None]) @ K.T
        u = np.clip(u, u_lo, u_hi)
        X[:, k + 1] = rk4_step_batch(X[:, k].copy(), u, dt, cfg.n_substeps, ks, kv,
                                     np.full(n, sp.longitudinal), wy, prm)
        tau = phi * tau + sp.turbulence_std * np.sqrt(1 - phi * phi) * rng.standard_normal(n)
    nrm = plan.normals[j, k_act]
    r0 = plan.rhs[j, k_act] - plan.gamma_obstacles[j, k_act]
    xk = X[:, k_act + 1]
    proj = nrm[0] * xk[:, 5] + nrm[1] * xk[:, 4]
    viol = proj < r0 - (nrm @ e.T)
    z = plan.states[k_act + 1]
    S = plan.sigma[k_act + 1][np.ix_([5, 4], [5, 4])]
    std_plan = float(np.sqrt(nrm @ S @ nrm))
    offset = (proj.mean() - (nrm[0] * z[5] + nrm[1] * z[4])) / max(std_plan, 1e-9)
    ks_idx = [k for k in (10, 20, 40, 60, 80) if k <= T]
    spread = {k: float(X[:, k, 4].std() / np.sqrt(plan.sigma[k, 4, 4])) for k in ks_idx
              if plan.sigma[k, 4, 4] > 0.005 ** 2}  # a planned spread worth comparing
    half_o = slot[5:7] - 0.5 * np.array([cfg.params.length, cfg.params.width])
    head_o = float(np.arctan2(slot[4], slot[3])) if np.hypot(slot[3], slot[4]) > 0.1 else 0.0
    contact = _contacts(X[:, 1:], centers, head_o, half_o, cfg.params.length, cfg.params.width)
    # an active road bound in the same plan, if any
    road = {}
    ey_min, ey_max = road_info(obs.astype(float))[:2]
    for k in range(T):
        zk = plan.states[k + 1, 4]
        g = plan.gamma_road[k]
        for side, bound in ((1, ey_max), (-1, ey_min)):
            if g > 1e-3 and abs(bound - side * g - zk) < ACTIVE_SLACK:
                ey = X[:, k + 1, 4]
                road = {"road_step": k + 1, "road_violation": float(np.mean(
                    ey > bound if side > 0 else ey < bound))}
                break
        if road:
            break
    env.close()
    return {"scenario": scenario, "vehicle": vehicle, "p": p, "seed": seed, "samples": n,
            "active_step": k_act + 1, "violation": float(viol.mean()),
            "mc_se": float(np.sqrt(max(viol.mean() * (1 - viol.mean()), (1 - p) * p) / n)),
            "mean_offset_std": float(offset), "planned_std_m": std_plan,
            "plan_slack_m": float(nrm[0] * z[5] + nrm[1] * z[4] - plan.rhs[j, k_act]),
            "gamma_m": float(plan.gamma_obstacles[j, k_act]),
            "contact_rate": float(contact.mean()),
            **{f"ey_spread_ratio_k{k}": round(v, 3) for k, v in spread.items()},
            "road_step": road.get("road_step", ""),
            "road_violation": road.get("road_violation", "")}


def _closed_loop_episode(scenario: str, p: float, seed: int) -> tuple[bool, float]:
    env = make_study_env(scenario)
    ep = rollout(env, SMPCAgent(env, p=p), seed, info_keys=("collision", "clearance"))
    env.close()
    return bool(ep.infos["collision"].any()), float(ep.infos["clearance"].min())


def run(cfg: CalibrationConfig, out: Path) -> StudyResult:
    rows = []
    for scenario in cfg.scenarios:
        for vehicle in cfg.vehicles:
            for p in cfg.ps:
                for seed in cfg.open_loop_seeds:
                    r = open_loop(scenario, vehicle, p, seed, cfg.samples)
                    if r is not None:
                        rows.append({"part": "open_loop", **r})
    closed = []
    seeds = [20_000 + i for i in range(cfg.closed_loop_seeds)]
    with ProcessPoolExecutor(max(cfg.workers, 1)) as ex:
        for scenario in cfg.closed_loop_scenarios:
            for p in cfg.closed_loop_ps:
                res = list(ex.map(_closed_loop_episode, [scenario] * len(seeds),
                                  [p] * len(seeds), seeds))
                hits = sum(h for h, _ in res)
                rate, lo, hi = wilson_ci(hits, len(res))
                closed.append({"part": "closed_loop", "scenario": scenario, "vehicle": "car",
                               "p": p, "episodes": len(res), "contacts": hits,
                               "contact_rate": rate, "wilson_lo": lo, "wilson_hi": hi,
                               "min_clearance_m": float(np.min([c for _, c in res]))})
    keys = sorted({k for r in rows + closed for k in r}, key=lambda k: (k != "part", k))
    table = [{k: r.get(k, "") for k in keys} for r in rows + closed]
    figs = _figure(rows, closed, cfg, out)
    claims, text = _write_up(rows, closed, cfg)
    return StudyResult("calibration", table, figs, text, claims)


def _groups(rows):
    g: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        g.setdefault((r["scenario"], r["vehicle"]), []).append(r)
    return g


def _pooled(rs, p):
    sel = [r for r in rs if r["p"] == p]
    if not sel:
        return float("nan"), float("nan")
    n = sum(r["samples"] for r in sel)
    v = sum(r["violation"] * r["samples"] for r in sel) / n
    return v, float(np.sqrt(max(v * (1 - v), p * (1 - p)) / n))


def _figure(rows, closed, cfg, out: Path) -> list[Path]:
    plt = figure()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 4.8))
    risk = np.array([1 - p for p in cfg.ps])
    grid = np.geomspace(risk.min() * 0.7, risk.max() * 1.4, 50)
    ax.plot(grid, grid, "k--", lw=1, label="promise 1 - p")
    ax.fill_between(grid, 0.5 * grid, grid, color="0.9", label="target band [0.5, 1] (1 - p)")
    for (scen, veh), rs in _groups(rows).items():
        vs = [_pooled(rs, p) for p in cfg.ps]
        ax.errorbar(risk, [v for v, _ in vs], yerr=[3 * s for _, s in vs], marker="o",
                    capsize=3, label=f"{scen}, {veh}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("1 - p (promised violation probability)")
    ax.set_ylabel("Monte Carlo violation fraction (+- 3 SE)")
    ax.set_title("open loop: active obstacle constraint, real plant")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    for i, scen in enumerate(cfg.closed_loop_scenarios):
        cs = [c for c in closed if c["scenario"] == scen]
        x = np.array([1 - c["p"] for c in cs]) + 0.0015 * (i - 0.5)  # side by side
        y = np.array([c["contact_rate"] for c in cs])
        err = np.array([[max(c["contact_rate"] - c["wilson_lo"], 0) for c in cs],
                        [max(c["wilson_hi"] - c["contact_rate"], 0) for c in cs]])
        ax2.errorbar(x, y, yerr=err, marker="s", capsize=3, ls="none", label=scen)
    ax2.plot([0, 0.11], [0, 0.11], "k--", lw=1, label="1 - p")
    ax2.set_xlabel("1 - p")
    ax2.set_ylabel("episodes with body contact (Wilson 95%)")
    ax2.set_title(f"closed loop: {cfg.closed_loop_seeds} seeds per p, car")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    path = save_figure(fig, out, "calibration")
    return [path]


def _write_up(rows, closed, cfg):
    lines = ["Open loop (pooled over the seeds whose episode reached an active obstacle "
             "constraint; violation fraction of the untightened half-plane at the active "
             "step, Monte Carlo SE, mean offset in planned std, e_y spread ratio at k = 40):",
             "", "| scenario | vehicle | p | plans | violation | 1 - p | within [0.5 (1-p), "
             "(1-p) + 3 SE] | mean offset (std) | e_y spread ratio k=40 | body contacts | "
             "plan slack at the active step (mm, min) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    ok_all, offset_ok, spread_ok = True, True, True
    for (scen, veh), rs in _groups(rows).items():
        for p in cfg.ps:
            sel = [r for r in rs if r["p"] == p]
            if not sel:
                continue
            v, se = _pooled(rs, p)
            ok = 0.5 * (1 - p) <= v <= (1 - p) + 3 * se
            ok_all &= ok
            off = float(np.mean([abs(r["mean_offset_std"]) for r in sel]))
            offset_ok &= off < 1.0
            spr = [r.get("ey_spread_ratio_k40", "") for r in sel]
            spr = [x for x in spr if x != ""]
            sr = float(np.mean(spr)) if spr else float("nan")
            if veh == "bus" and spr:
                spread_ok &= 0.8 <= sr <= 1.25
            con = float(np.mean([r["contact_rate"] for r in sel]))
            slack = 1000 * min(r["plan_slack_m"] for r in sel)
            lines.append(f"| {scen} | {veh} | {p} | {len(sel)} | {v:.3f} | {1 - p:.2f} | "
                         f"{'yes' if ok else 'NO'} | {off:.2f} | {sr:.2f} | {con:.3f} | "
                         f"{slack:.1f} |")
    lines += ["", "Closed loop (receding horizon, car, per-episode body contact):", "",
              "| scenario | p | episodes | contacts | rate [Wilson 95%] | 1 - p "
              "| min clearance m |",
              "|---|---|---|---|---|---|---|"]
    closed_ok = True
    for c in closed:
        ok = c["wilson_lo"] <= 1 - c["p"]
        closed_ok &= ok
        lines.append(f"| {c['scenario']} | {c['p']} | {c['episodes']} | {c['contacts']} | "
                     f"{c['contact_rate']:.3f} [{c['wilson_lo']:.3f}, {c['wilson_hi']:.3f}] | "
                     f"{1 - c['p']:.2f} | {c['min_clearance_m']:.2f} |")
    claims = {
        "open loop: violation within [0.5 (1 - p), (1 - p) + 3 SE] for every (p, vehicle, "
        "scenario)": bool(ok_all),
        "planned vs Monte Carlo mean offset at the active step below one planned std":
            bool(offset_ok),
        "bus e_y spread within 0.8-1.25 of planned (k = 40)": bool(spread_ok),
        "closed loop: contact-rate interval contains or lies below 1 - p": bool(closed_ok)}
    return claims, "\n".join(lines)
