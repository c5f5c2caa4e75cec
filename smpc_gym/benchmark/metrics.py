"""One metric set for every agent, computed from the env's ``info`` (never an agent's reward
alone), and confidence intervals for their aggregation."""

from __future__ import annotations

from typing import Any

import numpy as np

METRICS: dict[str, str] = {
    "collision": "episode with a collision (0/1)",
    "collision_at_fault": "episode with a collision the ego caused (0/1): its front struck, or "
                          "it was changing lanes (README, envs/attribution.py)",
    "traffic_collisions": "collisions among the other vehicles (per episode; not the ego's)",
    "offroad": "episode that left the road (0/1)",
    "violation_rate": "share of steps with info['cost'] = 1",
    "any_violation": "episode with at least one violating step (0/1)",
    "bound_violation_rate": "share of steps with the CoG outside the eq. 3.8 bounds",
    "min_clearance": "smallest clearance to an inflated obstacle (m)",
    "mean_clearance": "mean clearance over steps with an obstacle within 50 m (m)",
    "ey_rms": "RMS of e_y - e_ref, lateral deviation from the reference (m)",
    "path_length": "length driven (m), with the road's curvature",
    "progress": "distance covered along the road (m)",
    "extra_length": "path_length minus the length of the reference path (e_y = e_ref) over "
                    "the same s (m)",
    "a_lat_max": "max |lateral acceleration| (m/s^2)",
    "a_lat_rms": "RMS lateral acceleration (m/s^2)",
    "jerk_max": "max |lateral jerk| (m/s^3)",
    "jerk_rms": "RMS lateral jerk (m/s^3)",
    "steer_rate_max": "max |steering rate| (rad/s)",
    "steer_rate_rms": "RMS steering rate (rad/s)",
    "between_lanes_max": "longest time (s) the ego's CoG stayed more than 1 m from every lane "
                         "centre (multi-lane roads; NaN on one lane)",
    "return": "sum of rewards",
    "step_time_median": "median control-step time of the agent (ms)",
    "step_time_p95": "95th percentile control-step time (ms)",
    "step_time_max": "max control-step time (ms)",
    "real_time_factor": "simulated time / agent compute time",
}
RATES = ("collision", "collision_at_fault", "offroad", "any_violation")
"""Per-episode 0/1 metrics: aggregated as a rate with a Wilson interval."""
BOOTSTRAP_RESAMPLES = 2000
INTERVAL_KIND = {m: "Wilson" if m in RATES else "bootstrap" for m in METRICS}
"""How each metric's 95% interval is computed: Wilson score for rates, else a percentile
bootstrap of the mean over episodes (its bounds never leave the range of the data)."""


def episode_metrics(rec: dict[str, np.ndarray], dt: float, e_ref: float) -> dict[str, float]:
    """Metrics of one episode from per-step records: arrays ``s``, ``e_y`` (with the initial
    state first, n+1 values), optionally ``kappa`` (road curvature at ``s``, n+1 values;
    0 if absent), and per step (n values) ``cost``, ``collision``, ``offroad``, ``bound``,
    ``clearance``, ``a_lat``, ``jerk``, ``steer_rate``, ``reward``, ``step_time`` (s), and
    optionally ``collision_at_fault``, ``traffic_collisions`` (0 if absent) and
    ``lane_offset`` (distance of the CoG from the nearest lane centre, n+1 values, m; absent
    on a one-lane road)."""
    s, ey = np.asarray(rec["s"], float), np.asarray(rec["e_y"], float)
    n = len(rec["cost"])
    if n == 0:
        raise ValueError("an episode needs at least one step")
    clear = np.asarray(rec["clearance"], float)
    near = clear[np.isfinite(clear) & (clear < 50.0)]
    kappa = np.asarray(rec.get("kappa", np.zeros_like(s)), float)
    ds, k_mid = np.diff(s), 0.5 * (kappa[1:] + kappa[:-1])
    # a road-frame step ds at offset e_y is (1 - kappa e_y) ds long; the reference path
    # (e_y = e_ref) over the same ds is (1 - kappa e_ref) ds
    seg = np.hypot((1.0 - k_mid * 0.5 * (ey[1:] + ey[:-1])) * ds, np.diff(ey))
    ref_length = float(np.sum((1.0 - k_mid * e_ref) * ds))
    progress = float(s[-1] - s[0])
    st = np.asarray(rec["step_time"], float)
    a_lat, jerk = np.asarray(rec["a_lat"], float), np.asarray(rec["jerk"], float)
    drate = np.asarray(rec["steer_rate"], float)

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(x))))

    between = float("nan")
    if "lane_offset" in rec:
        from ..envs.attribution import LANE_CHANGE_OFFSET

        between = longest_run(np.asarray(rec["lane_offset"], float)[1:] > LANE_CHANGE_OFFSET
                              ) * dt
    return {
        "steps": n,
        "collision": float(np.any(rec["collision"])),
        "collision_at_fault": float(np.any(rec.get("collision_at_fault", 0.0))),
        "traffic_collisions": float(np.sum(rec.get("traffic_collisions", 0.0))),
        "offroad": float(np.any(rec["offroad"])),
        "violation_rate": float(np.mean(rec["cost"])),
        "any_violation": float(np.any(rec["cost"])),
        "bound_violation_rate": float(np.mean(rec["bound"])),
        "min_clearance": float(np.min(clear)) if np.isfinite(clear).any() else float("inf"),
        "mean_clearance": float(np.mean(near)) if near.size else float("nan"),
        "ey_rms": rms(ey[1:] - e_ref),
        "path_length": float(seg.sum()),
        "progress": progress,
        "extra_length": float(seg.sum() - ref_length),
        "a_lat_max": float(np.max(np.abs(a_lat))),
        "a_lat_rms": rms(a_lat),
        "jerk_max": float(np.max(np.abs(jerk))),
        "jerk_rms": rms(jerk),
        "steer_rate_max": float(np.max(np.abs(drate))),
        "steer_rate_rms": rms(drate),
        "between_lanes_max": between,
        "return": float(np.sum(rec["reward"])),
        "step_time_median": 1e3 * float(np.median(st)),
        "step_time_p95": 1e3 * float(np.percentile(st, 95)),
        "step_time_max": 1e3 * float(np.max(st)),
        "real_time_factor": float(n * dt / max(st.sum(), 1e-12)),
    }


def longest_run(flags: np.ndarray) -> int:
    """Length of the longest run of True in a 1-D boolean array (0 if none)."""
    f = np.r_[False, np.asarray(flags, bool), False].astype(np.int8)
    edges = np.flatnonzero(np.diff(f))
    return int(np.max(edges[1::2] - edges[::2])) if edges.size else 0


def mean_ci(x: np.ndarray, z: float = 1.96) -> tuple[float, float, float]:
    """Mean and a normal-approximation 95% interval (lo, hi); NaNs are dropped. Its bounds can
    leave a metric's domain: the report uses :func:`bootstrap_ci`."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(x.mean())
    h = z * float(x.std(ddof=1)) / np.sqrt(x.size) if x.size > 1 else 0.0
    return m, m - h, m + h


def bootstrap_ci(x: np.ndarray, level: float = 0.95, n_resamples: int = BOOTSTRAP_RESAMPLES,
                 seed: int = 0) -> tuple[float, float, float]:
    """Mean and its percentile-bootstrap interval over episodes (non-finite values dropped;
    seeded and taken over the sorted values, so a report is reproducible whatever order the
    episodes finished in). The bounds lie within [min(x), max(x)]."""
    x = np.asarray(x, float)
    x = np.sort(x[np.isfinite(x)])
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(x.mean())
    if x.size == 1 or np.ptp(x) == 0:
        return m, m, m
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, (n_resamples, x.size))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return m, float(min(lo, m)), float(max(hi, m))


def format_rate(k: int, n: int, decimals: int = 1) -> str:
    """``"k/n = rate [lo, hi]"`` in percent with its Wilson 95% interval (:func:`wilson_ci`)."""
    r, lo, hi = wilson_ci(k, n)
    return f"{k}/{n} = {r:.{decimals}%} [{lo:.{decimals}%}, {hi:.{decimals}%}]"


def wilson_ci(k: float, n: int, z: float = 1.96) -> tuple[float, float, float]:
    """Rate k/n with the Wilson score 95% interval; the bounds are clipped to [0, 1] and
    always contain the rate (exactly 0 / 1 at k = 0 / k = n, where rounding fell short)."""
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    lo = 0.0 if k <= 0 else min(max(0.0, float(c - h)), p)
    hi = 1.0 if k >= n else max(min(1.0, float(c + h)), p)
    return p, lo, hi


def aggregate(rows: list[dict[str, Any]], metric: str) -> tuple[float, float, float]:
    """Mean and 95% interval of a metric over episode rows (:data:`INTERVAL_KIND`)."""
    vals = np.array([float(r[metric]) for r in rows], float)
    if metric in RATES:
        vals = vals[np.isfinite(vals)]
        return wilson_ci(float(vals.sum()), int(vals.size))
    return bootstrap_ci(vals)
