"""highway-env traffic: step rates, how the traffic surrounds and reacts to the ego, and the
calibration of obstacle predictions.

    python benchmarks/bench_highway.py [--seeds 10] [--quick | --surround | --scenes]

1. Step rate of highway-env's own env for the same scene (the same spawn layout, its ``step``
   with a continuous action at one simulation frame per 0.05 s step, its default Kinematics
   observation), of its bare traffic update (``road.act(); road.step(dt)``, the floor of any
   co-simulation), of our live co-simulation (``HighwayTraffic-v0``: traffic + our RK4 plant
   + conversion + observation) and of the replay (``HighwayReplay-v0``). Rounds interleaved,
   medians of 3.
2. Surround: the SMPC (p = 0.9) on the evaluation seeds of the live scene: the share of time
   with a vehicle within 50 m behind the ego in its lane, the nearest follower's IDM
   acceleration (min, and the share of follower steps below -4 m/s^2, MOBIL's b_safe), the
   ego's collisions (total, at fault) and the collisions among the other vehicles.
3. Reactivity check: per seed, the ego cruising vs braking hard for 3 s (lane keeping
   steers), the nearest follower's speed difference at the end (target >= 2 m/s).
4. Calibration: over recorded scenes, the error of the constant-velocity prediction of every
   other vehicle at 1 s and 3 s lead (RMS and p95, per axis), skipping the first 3 s after
   reset, and the ``sigma_rate`` a linear-in-lead-time std fits at 3 s.
5. ``--scenes``: step rates of the replay ids (HighwayReplay, NGSIM, merge and lane-drop
   replays) and of the live merge / lane-drop ids next to highway-env's own ``env.step`` on
   the same scene (same interleaving and medians).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import smpc_gym  # noqa: F401
from smpc_gym.envs.attribution import in_lane_change
from smpc_gym.envs.config import EVAL_SEEDS
from smpc_gym.envs.traffic_checks import FOLLOW_RANGE, follower_distance, reactivity_check
from smpc_gym.obstacles.highway import HighwayScene, make_highway_env, record_traffic
from smpc_gym.obstacles.highway_ramps import RampScene, make_ramp_env

DT = 0.05
N_STEPS = 300


def highway_own(n: int = N_STEPS) -> tuple[float, float]:
    env = make_highway_env(HighwayScene(), 1, simulation_frequency=20, policy_frequency=20)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    t = time.perf_counter()
    for _ in range(n):
        env.step(a)
    own = n / (time.perf_counter() - t)
    road = env.unwrapped.road
    t = time.perf_counter()
    for _ in range(n):
        road.act()
        road.step(DT)
    return own, n / (time.perf_counter() - t)


def ramp_own(kind: str, n: int = N_STEPS) -> float:
    """highway-env's own env.step on the merge / lane-drop scene (same layout as ours)."""
    env = make_ramp_env(RampScene(kind=kind), simulation_frequency=20, policy_frequency=20)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    t = time.perf_counter()
    for _ in range(n):
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    return n / (time.perf_counter() - t)


def ours(env_id: str, n: int) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    a = np.zeros(2, np.float32)
    t = time.perf_counter()
    done = 0
    while done < n:
        _, _, te, tr, _ = env.step(a)
        done += 1
        if te or tr:
            env.reset()
    return n / (time.perf_counter() - t)


def calibration(n_episodes: int = 12, duration: float = 30.0) -> dict[str, float]:
    rec = record_traffic(HighwayScene(), range(500, 500 + n_episodes), duration, DT)
    out: dict[str, float] = {}
    skip = int(3.0 / DT)
    for lead in (1.0, 3.0):
        k = int(round(lead / DT))
        pred = rec.pos[:, skip:-k] + lead * rec.vel[:, skip:-k]
        err = (rec.pos[:, skip + k:] - pred).reshape(-1, 2)
        ok = (rec.active[:, skip:-k] & rec.active[:, skip + k:]).reshape(-1)
        err = err[ok]
        norm = np.hypot(err[:, 0], err[:, 1])
        out[f"rms_s_{lead:g}"] = float(np.sqrt(np.mean(err[:, 0] ** 2)))
        out[f"rms_ey_{lead:g}"] = float(np.sqrt(np.mean(err[:, 1] ** 2)))
        out[f"p95_{lead:g}"] = float(np.percentile(norm, 95))
    out["sigma_rate_fit"] = max(out["rms_s_3"], out["rms_ey_3"]) / 3.0
    return out


def surround(seeds, agent: str = "smpc") -> dict[str, float]:
    """The agent in the live scene over ``seeds``: follower presence, follower braking,
    collisions (module docstring, item 2)."""
    from smpc_gym.agents import MPCAgent, SMPCAgent

    env = gym.make("smpc_gym/HighwayTraffic-v0")
    ag = SMPCAgent(env) if agent == "smpc" else MPCAgent(env)
    steps = near = hard = follower_steps = coll = fault = traffic = 0
    hard_lc = hard_brake = hard_settling = 0
    a_min = np.inf
    centres = np.array([env.unwrapped.config.road.lane_center(i) for i in range(3)])
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        ag.reset()
        stream = env.unwrapped.stream
        k = 0
        while True:
            a, _ = ag.predict(obs)
            obs, _, te, tr, info = env.step(a)
            steps += 1
            k += 1
            near += follower_distance(info) <= FOLLOW_RANGE
            _, rear = stream.road.neighbour_vehicles(stream.ego_vehicle)
            if rear is not None and stream.ego_vehicle.position[0] - rear.position[0] < \
                    FOLLOW_RANGE:
                acc = float(rear.action.get("acceleration", 0.0))
                a_min = min(a_min, acc)
                if acc < -4.0:  # what the ego was doing: changing lanes, braking
                    hard += 1
                    hard_lc += in_lane_change(info["state"], centres)
                    hard_brake += info["a_x"] < -2.0
                    hard_settling += k * DT <= 3.0  # the spawn's speeds settling
                follower_steps += 1
            traffic += info["traffic_collisions"]
            if te or tr:
                coll += info["collision"]
                fault += info["collision_at_fault"]
                break
    env.close()
    return {"share": near / steps, "a_min": a_min, "hard": hard / max(follower_steps, 1),
            "hard_lc": hard_lc / max(hard, 1), "hard_brake": hard_brake / max(hard, 1),
            "hard_settling": hard_settling / max(hard, 1),
            "collisions": coll, "at_fault": fault, "traffic": traffic, "n": len(seeds)}


REPLAY_IDS = ("HighwayReplay", "NGSIM", "HighwayMergeReplay", "HighwayLaneDropReplay")
RAMP_IDS = {"merge": "HighwayMerge", "lane_drop": "HighwayLaneDrop"}


def scene_rates(repeats: int = 3) -> None:
    """Step rates of the replay ids and of the live merge / lane-drop ids vs highway-env's
    own env.step on the same scene (interleaved rounds, medians)."""
    rates: dict[str, list[float]] = {}
    for _ in range(repeats):
        for kind, name in RAMP_IDS.items():
            rates.setdefault(f"own_{kind}", []).append(ramp_own(kind))
            rates.setdefault(name, []).append(ours(f"smpc_gym/{name}-v0", N_STEPS))
        for name in REPLAY_IDS:
            rates.setdefault(name, []).append(ours(f"smpc_gym/{name}-v0", 20000))
    med = {k: float(np.median(v)) for k, v in rates.items()}
    print(f"| env id | steps/s (median of {repeats}) | vs highway-env's own env.step |")
    print("|---|---|---|")
    for kind, name in RAMP_IDS.items():
        print(f"| highway-env's own env.step, {kind} scene | {med['own_' + kind]:,.0f} | |")
        print(f"| {name}-v0 (live) | {med[name]:,.0f} | {med[name] / med['own_' + kind]:.2f}x |")
    for name in REPLAY_IDS:
        print(f"| {name}-v0 | {med[name]:,.0f} | |")


def main(repeats: int = 3, n_seeds: int = 10, quick: bool = False) -> None:
    own, floor, live, replay = [], [], [], []
    for _ in range(repeats):  # interleaved rounds
        o, f = highway_own()
        own.append(o)
        floor.append(f)
        live.append(ours("smpc_gym/HighwayTraffic-v0", N_STEPS))
        replay.append(ours("smpc_gym/HighwayReplay-v0", 20000))
    o = float(np.median(own))
    print(f"| step (same scene: 3 lanes, 20 vehicles around the ego, dt {DT} s) | steps/s "
          f"(median of "
          f"{repeats}) |")
    print("|---|---|")
    print(f"| highway-env's own env.step (continuous action, 1 frame/step) | {o:,.0f} |")
    print(f"| highway-env traffic only (road.act + road.step) | {np.median(floor):,.0f} |")
    print(f"| ours, HighwayTraffic-v0 (live) | {np.median(live):,.0f} "
          f"({np.median(live) / o:.2f}x highway-env) |")
    print(f"| ours, HighwayReplay-v0 | {np.median(replay):,.0f} |")
    seeds = EVAL_SEEDS[:n_seeds]
    react = [reactivity_check(s) for s in seeds]
    dv = np.array([r["dv"] for r in react])
    print(f"\nreactivity check ({len(seeds)} evaluation seeds; cruise vs 3 s hard braking after "
          f"1 s): follower speed difference median {np.median(dv):.2f} m/s, min {dv.min():.2f}, "
          f"initial gap median {np.median([r['gap'] for r in react]):.1f} m")
    if not quick:
        for agent in ("smpc", "mpc"):
            r = surround(seeds, agent)
            print(f"{agent} in the live scene ({r['n']} seeds): a vehicle within "
                  f"{FOLLOW_RANGE:g} m behind in the ego's lane {100 * r['share']:.0f}% of the "
                  f"time; nearest follower's IDM acceleration min {r['a_min']:.2f} m/s^2, below "
                  f"-4 m/s^2 in {100 * r['hard']:.1f}% of follower steps (of these, the ego "
                  f"was changing lanes in {100 * r['hard_lc']:.0f}%, braking harder than 2 "
                  f"m/s^2 in {100 * r['hard_brake']:.0f}%; in the first 3 s after the spawn "
                  f"{100 * r['hard_settling']:.0f}%); ego collisions "
                  f"{r['collisions']} (at fault {r['at_fault']}); collisions among the others "
                  f"{r['traffic']}")
    cal = calibration()
    print("\nconstant-velocity prediction error of other vehicles (after the first 3 s):")
    for lead in ("1", "3"):
        print(f"  {lead} s: RMS along s {cal['rms_s_' + lead]:.2f} m, across "
              f"{cal['rms_ey_' + lead]:.2f} m, p95 of the distance {cal['p95_' + lead]:.2f} m")
    print(f"  linear std fit at 3 s: sigma_rate = {cal['sigma_rate_fit']:.2f} m/s "
          f"(HighwayScene.sigma_rate default {HighwayScene().sigma_rate})")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="evaluation seeds (surround, "
                    "reactivity)")
    ap.add_argument("--quick", action="store_true", help="skip the agents' episodes")
    ap.add_argument("--surround", action="store_true", help="only the agents' episodes")
    ap.add_argument("--scenes", action="store_true", help="only the step rates of the replay "
                    "ids and of the live merge / lane-drop ids")
    args = ap.parse_args()
    if args.scenes:
        scene_rates()
    elif args.surround:
        print(surround(EVAL_SEEDS[:args.seeds]))
    else:
        main(n_seeds=args.seeds, quick=args.quick)
