"""One metric set for every agent, computed from the env's ``info`` (never an agent's reward
alone), and confidence intervals for their aggregation."""

from __future__ import annotations

from typing import Any

import numpy as np

METRICS: dict[str, str] = {
    "collision": "episode with a collision (0/1)",
    "offroad": "episode that left the road (0/1)",
    "violation_rate": "share of steps with info['cost'] = 1",
    "any_violation": "episode with at least one violating step (0/1)",
    "bound_violation_rate": "share of steps with the CoG outside the eq. 3.8 bounds",
    "min_clearance": "smallest clearance to an inflated obstacle (m)",
    "mean_clearance": "mean clearance over steps with an obstacle within 50 m (m)",
    "ey_rms": "RMS of e_y - e_ref, lateral deviation from the reference (m)",
    "path_length": "length driven in the road frame (m)",
    "progress": "distance covered along the road (m)",
    "length_ratio": "path_length / progress (1 = shortest)",
    "a_lat_max": "max |lateral acceleration| (m/s^2)",
    "a_lat_rms": "RMS lateral acceleration (m/s^2)",
    "jerk_max": "max |lateral jerk| (m/s^3)",
    "jerk_rms": "RMS lateral jerk (m/s^3)",
    "steer_rate_max": "max |steering rate| (rad/s)",
    "steer_rate_rms": "RMS steering rate (rad/s)",
    "return": "sum of rewards",
    "step_time_median": "median control-step time of the agent (ms)",
    "step_time_p95": "95th percentile control-step time (ms)",
    "step_time_max": "max control-step time (ms)",
    "real_time_factor": "simulated time / agent compute time",
}
RATES = ("collision", "offroad", "any_violation")


def episode_metrics(rec: dict[str, np.ndarray], dt: float, e_ref: float) -> dict[str, float]:
    """Metrics of one episode from per-step records: arrays ``s``, ``e_y`` (with the initial
    state first, n+1 values), and per step (n values) ``cost``, ``collision``, ``offroad``,
    ``bound``, ``clearance``, ``a_lat``, ``jerk``, ``steer_rate``, ``reward``,
    ``step_time`` (s)."""
    s, ey = np.asarray(rec["s"], float), np.asarray(rec["e_y"], float)
    n = len(rec["cost"])
    if n == 0:
        raise ValueError("an episode needs at least one step")
    clear = np.asarray(rec["clearance"], float)
    near = clear[np.isfinite(clear) & (clear < 50.0)]
    seg = np.hypot(np.diff(s), np.diff(ey))
    progress = float(s[-1] - s[0])
    st = np.asarray(rec["step_time"], float)
    a_lat, jerk = np.asarray(rec["a_lat"], float), np.asarray(rec["jerk"], float)
    drate = np.asarray(rec["steer_rate"], float)

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(x))))

    return {
        "steps": n,
        "collision": float(np.any(rec["collision"])),
        "offroad": float(np.any(rec["offroad"])),
        "violation_rate": float(np.mean(rec["cost"])),
        "any_violation": float(np.any(rec["cost"])),
        "bound_violation_rate": float(np.mean(rec["bound"])),
        "min_clearance": float(np.min(clear)) if np.isfinite(clear).any() else float("inf"),
        "mean_clearance": float(np.mean(near)) if near.size else float("nan"),
        "ey_rms": rms(ey[1:] - e_ref),
        "path_length": float(seg.sum()),
        "progress": progress,
        "length_ratio": float(seg.sum() / progress) if progress > 0 else float("nan"),
        "a_lat_max": float(np.max(np.abs(a_lat))),
        "a_lat_rms": rms(a_lat),
        "jerk_max": float(np.max(np.abs(jerk))),
        "jerk_rms": rms(jerk),
        "steer_rate_max": float(np.max(np.abs(drate))),
        "steer_rate_rms": rms(drate),
        "return": float(np.sum(rec["reward"])),
        "step_time_median": 1e3 * float(np.median(st)),
        "step_time_p95": 1e3 * float(np.percentile(st, 95)),
        "step_time_max": 1e3 * float(np.max(st)),
        "real_time_factor": float(n * dt / max(st.sum(), 1e-12)),
    }


def mean_ci(x: np.ndarray, z: float = 1.96) -> tuple[float, float, float]:
    """Mean and a normal-approximation 95% interval (lo, hi); NaNs are dropped."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(x.mean())
    h = z * float(x.std(ddof=1)) / np.sqrt(x.size) if x.size > 1 else 0.0
    return m, m - h, m + h


def wilson_ci(k: float, n: int, z: float = 1.96) -> tuple[float, float, float]:
    """Rate k/n with the Wilson score 95% interval (sensible at 0 and 1)."""
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return p, max(0.0, c - h), min(1.0, c + h)


def aggregate(rows: list[dict[str, Any]], metric: str) -> tuple[float, float, float]:
    """Mean and 95% interval of a metric over episode rows (Wilson for 0/1 rates)."""
    vals = np.array([float(r[metric]) for r in rows], float)
    if metric in RATES:
        vals = vals[np.isfinite(vals)]
        return wilson_ci(float(vals.sum()), int(vals.size))
    return mean_ci(vals)
