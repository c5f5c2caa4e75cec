"""Measures of how the traffic surrounds and reacts to the ego (analysis, never for agents).

* :func:`follower_distance`: distance to the nearest vehicle behind the ego in its lane, from
  an ``info`` (its true ``obstacles`` and ``state``).
* :func:`reactivity_check`: the same seeded live scene twice, the ego cruising vs braking hard
  for ``brake_time`` s (steering by lane keeping either way); returns the speeds the nearest
  follower in the ego's lane reached in both runs. A reactive follower brakes with the ego.
"""

from __future__ import annotations

from typing import Any

import numpy as np

FOLLOW_RANGE = 50.0
"""A follower counts as close within this distance behind the ego (m, centre to centre)."""


def follower_distance(info: dict[str, Any], lane_width: float = 4.0) -> float:
    """Distance (m, centre to centre along s) to the nearest vehicle behind the ego whose
    centre is within half a lane of the ego's; inf if none."""
    o, st = np.asarray(info["obstacles"]), info["state"]
    if o.size == 0:
        return float("inf")
    ds = st[5] - o[:, 0]
    mask = (np.abs(o[:, 1] - st[4]) < 0.5 * lane_width) & (ds > 0.0)
    return float(ds[mask].min()) if mask.any() else float("inf")


def _nearest_follower(stream) -> Any:
    """highway-env's nearest vehicle behind the ego in the ego's lane (or None)."""
    _, rear = stream.road.neighbour_vehicles(stream.ego_vehicle)
    return rear


def reactivity_check(seed: int, brake_time: float = 3.0, warmup: float = 1.0,
                     **env_kwargs: Any) -> dict[str, float]:
    """Run ``HighwayTraffic-v0`` (``env_kwargs``) from ``seed`` twice: ``warmup`` s cruising,
    then ``brake_time`` s either cruising (acceleration 0) or braking at the vehicle's limit.
    Returns the follower's gap at the start (m, centre to centre) and its speed at the end of
    both runs (m/s), the ego's end speeds, and ``dv`` = cruise - brake follower speed."""
    import gymnasium as gym

    from ..agents import LaneKeepingAgent

    out: dict[str, float] = {}
    for mode, accel in (("cruise", 0.0), ("brake", -1.0)):
        env = gym.make("smpc_gym/HighwayTraffic-v0", **env_kwargs)
        lk = LaneKeepingAgent(env)
        obs, _ = env.reset(seed=int(seed))
        stream = env.unwrapped.stream
        dt = env.unwrapped.config.dt
        follower = None
        for k in range(int(round((warmup + brake_time) / dt))):
            a, _ = lk.predict(obs)
            braking = k * dt >= warmup - 1e-9
            if braking and follower is None:
                follower = _nearest_follower(stream)
                if follower is None:
                    env.close()
                    raise ValueError(f"seed {seed}: no follower in the ego's lane")
                ego = stream.ego_vehicle
                out["gap"] = float(ego.position[0] - follower.position[0])
                out["follower_v0"] = float(follower.speed)
            a[1] = accel if braking else 0.0
            obs, _, te, _, info = env.step(a)
            if te:
                env.close()
                raise ValueError(f"seed {seed} ({mode}): the episode ended: {info['reason']}")
        out[f"follower_{mode}"] = float(follower.speed)
        out[f"ego_{mode}"] = float(np.hypot(*info["state"][:2]))
        env.close()
    out["dv"] = out["follower_cruise"] - out["follower_brake"]
    return out
