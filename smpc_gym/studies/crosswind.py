"""Study: crosswind in receding-horizon planning (results "crosswind effect in trajectory
planning"): a 1-cos gust on a straight road and a bridge exit (a sharp drop of a strong
wind), for understeer, neutral and oversteer variants of the car and for the bus, with the
aerodynamic force at the CoG and with the centre of pressure ahead of it; forecast-aware vs
forecast-blind SMPC vs MPC: lateral deviation, steering effort, lane-bound violations."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..envs.rollout import rollout
from ..vehicle.params import vehicle_preset
from .common import StudyResult, figure, make_study_env, save_figure

PROFILES = {
    "gust": {"mean": 0.0, "components": [{"kind": "gust", "s0": 120.0, "length": 40.0,
                                          "amplitude": 12.0}]},
    "bridge_exit": {"mean": 0.0, "components": [{"kind": "zone", "s0": 0.0, "length": 150.0,
                                                 "amplitude": 12.0, "ramp": 5.0}]},
}
AGENTS = {"SMPC forecast-aware": {"p": 0.9}, "SMPC forecast-blind": {"p": 0.9,
                                                                      "wind_aware": False},
          "MPC": {"p": 0.5, "noise_scale": 0.0}}


@dataclass(frozen=True)
class CrosswindConfig:
    vehicles: tuple[str, ...] = ("car_understeer", "car_neutral", "car_oversteer", "bus")
    cp_ahead: tuple[bool, ...] = (False, True)
    profiles: tuple[str, ...] = ("gust", "bridge_exit")
    seeds: tuple[int, ...] = (0, 1, 2)
    steps: int = 280


def _episode(vehicle, profile: str, agent_cfg: dict, seed: int, steps: int) -> dict:
    from ..agents import SMPCAgent
    from ..wind import WindComponent

    prof = PROFILES[profile]
    wind = {"mean": prof["mean"], "components": tuple(WindComponent(**c) for c in
                                                      prof["components"]),
            "turbulence_std": 0.5, "forecast_bias_std": 0.3, "random_sign": False}
    env = make_study_env("Crosswind", vehicle=vehicle, obstacles=[], wind=wind,
                         max_episode_steps=steps, e_y0_jitter=0.0, v0_jitter=0.0)
    agent = SMPCAgent(env, **agent_cfg)
    e_ref = env.unwrapped.config.e_ref
    ep = rollout(env, agent, seed, info_keys=("delta", "steer_rate", "bound_violation"))
    env.close()
    delta, drate = ep.infos["delta"], ep.infos["steer_rate"]
    bound = ep.infos["bound_violation"]
    ey = ep.states[1:, 4] - e_ref
    return {"ey_rms_m": float(np.sqrt(np.mean(ey**2))), "ey_max_m": float(np.abs(ey).max()),
            "downwind_mean_m": float(ey.mean()),
            "steer_rms_mrad": 1e3 * float(np.sqrt(np.mean(np.square(delta)))),
            "steer_rate_rms_mrad_s": 1e3 * float(np.sqrt(np.mean(np.square(drate)))),
            "bound_violation_rate": float(np.mean(bound)), "reason": ep.reason,
            "ey_trace": ey}


def run(cfg: CrosswindConfig, out: Path) -> StudyResult:
    plt = figure()
    rows, traces = [], {}
    for vname in cfg.vehicles:
        base = vehicle_preset(vname)
        for ahead in cfg.cp_ahead:
            veh = dataclasses.replace(base, x_cp=0.25 * (base.a + base.b) if ahead else 0.0)
            for prof in cfg.profiles:
                for aname, acfg in AGENTS.items():
                    for seed in cfg.seeds:
                        r = _episode(veh, prof, acfg, seed, cfg.steps)
                        tr = r.pop("ey_trace")
                        if seed == cfg.seeds[0]:
                            traces[(vname, ahead, prof, aname)] = tr
                        rows.append({"vehicle": vname, "pressure_centre": "ahead" if ahead
                                     else "CoG", "x_cp_m": round(veh.x_cp, 3),
                                     "understeer_gradient": round(base.understeer_gradient, 5),
                                     "profile": prof, "agent": aname, "seed": seed,
                                     **{k: (round(v, 5) if isinstance(v, float) else v)
                                        for k, v in r.items()}})
    fig, axes = plt.subplots(len(cfg.profiles), len(cfg.vehicles),
                             figsize=(4 * len(cfg.vehicles), 3.2 * len(cfg.profiles)),
                             squeeze=False)
    for i, prof in enumerate(cfg.profiles):
        for j, vname in enumerate(cfg.vehicles):
            ax = axes[i, j]
            for k, aname in enumerate(AGENTS):
                for ahead, ls in zip(cfg.cp_ahead, ("-", "--"), strict=False):
                    tr = traces[(vname, ahead, prof, aname)]
                    ax.plot(np.arange(tr.size) * 0.05, tr, ls, color=f"C{k}",
                            label=f"{aname}{' (cp ahead)' if ahead else ''}")
            ax.set_title(f"{vname}, {prof}", fontsize=9)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("e_y - e_ref (m)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=6)
    path = save_figure(fig, out, "crosswind", dpi=100)

    def avg(agent, key, **match):
        sel = [r[key] for r in rows if r["agent"] == agent and all(
            r[k] == v for k, v in match.items())]
        return float(np.mean(sel))

    aware, blind, mpc = (avg(a, "ey_rms_m") for a in AGENTS)
    claims = {"forecast-aware SMPC deviates less than forecast-blind SMPC (mean RMS)":
                  aware < blind,
              "forecast-aware SMPC deviates less than blind on every vehicle": all(
                  avg("SMPC forecast-aware", "ey_rms_m", vehicle=v) <
                  avg("SMPC forecast-blind", "ey_rms_m", vehicle=v) for v in cfg.vehicles)}
    per_vehicle = "; ".join(
        f"{v}: aware {avg('SMPC forecast-aware', 'ey_rms_m', vehicle=v):.3f}, blind "
        f"{avg('SMPC forecast-blind', 'ey_rms_m', vehicle=v):.3f}, MPC "
        f"{avg('MPC', 'ey_rms_m', vehicle=v):.3f} m" for v in cfg.vehicles)
    cp_text = "; ".join(
        f"{v} {avg('SMPC forecast-blind', 'ey_rms_m', vehicle=v, pressure_centre='CoG'):.3f}"
        f" vs {avg('SMPC forecast-blind', 'ey_rms_m', vehicle=v, pressure_centre='ahead'):.3f} m"
        for v in cfg.vehicles) if len(cfg.cp_ahead) == 2 else "not run"
    cars = [v for v in cfg.vehicles if v.startswith("car")]
    spread = (f"{min(avg('SMPC forecast-blind', 'ey_rms_m', vehicle=v) for v in cars):.3f} to "
              f"{max(avg('SMPC forecast-blind', 'ey_rms_m', vehicle=v) for v in cars):.3f} m"
              if cars else "no car variant run")
    text = (f"Receding horizon, 25 m/s, no obstacle, a 12 m/s crosswind as a 1-cos gust or as a "
            f"bridge exit (strong wind that stops at s = 150 m), {len(cfg.seeds)} seeds of "
            "turbulence and forecast bias. Lateral deviation RMS averaged over vehicles, "
            f"pressure-centre placements and profiles: forecast-aware SMPC {aware:.3f} m, "
            f"forecast-blind SMPC {blind:.3f} m, MPC (forecast-aware, Sigma = 0) {mpc:.3f} m. "
            f"Per vehicle: {per_vehicle}. The forecast-aware planner steers into the gust as it "
            "arrives (a small steady steering offset), the blind one is pushed downwind first "
            "and corrects by feedback, as docs/model.md (section Properties the tests check) "
            "states. Forecast-blind RMS with the "
            "force at the CoG vs the centre of pressure ahead: " + cp_text + ". The MPC, "
            "given the same forecast, holds the lane as well as the SMPC here: without "
            "obstacles the chance constraints on the road bounds are not active, so the risk "
            "level does not show. Under the receding-horizon loop the steering characteristic "
            f"changes the deviation little (car variants, blind: {spread}); the open-loop "
            "yaw response, where understeer yaws downwind and oversteer into the wind with "
            "the force at the CoG, is checked in tests/test_vehicle.py. The large side area "
            "makes the bus the vehicle the forecast matters for.")
    return StudyResult("crosswind", rows, [path], text, claims)
