"""The observation layouts shared by every scenario (and read by the agents).

A flat ``Box(float32)`` vector; every agent (SMPC, MPC, baselines, RL) reads the same one. Two
layouts exist, one per env version (``smpc_gym/<Scenario>-v0`` and ``-v1``); the observation
of an env is ``env.unwrapped.layout``, and a vector's length names its layout.

Layout v1 (the ``-v1`` ids: the road ahead on one grid of ``N_AHEAD`` points at
``s + i DS_AHEAD``, i = 0 .. N_AHEAD - 1, covering the planning horizon):

==========  ======  ==============================================================
slice       size    content
==========  ======  ==============================================================
EGO         7       vx (m/s), vy (m/s), r (rad/s), e_psi (rad), e_y (m),
                    last applied delta_f (rad), last applied a_x (m/s^2)
OBSTACLES   K*10    per slot, nearest first: present (0/1), ds, de_y (detected
                    position minus ego, m), v_s, v_ey (m/s), a, b (semi-axes
                    inflated by the ego's half length / width, m), sigma_s,
                    sigma_ey (detection std, m), sigma_rate (prediction std
                    growth, m/s); zeros when absent
WIND        2*N     forecast of the lateral wind the ego meets at s + i DS_AHEAD
                    (m/s): mean, then std; its time-dependent parts (trend,
                    turbulence decay, error growth) at the arrival time
                    i DS_AHEAD / max(vx, 1 m/s)
ROAD        2+3*N   e_y of the reference (target lane centre, m), reference
                    speed (m/s); then along the grid: e_y,min (N), e_y,max (N)
                    bounds for the CoG (m, eq. 3.8 at each s) and curvature (N,
                    1/m)
==========  ======  ==============================================================

Layout v0 (the ``-v0`` ids; the earlier RL checkpoints were trained on it): EGO and OBSTACLES as
above; WIND 2*H_FORECAST, the forecast at t = 0, dt, .., (H-1) dt placed at s + vx t (mean
then std); ROAD 4 + R_ROAD: e_y,min and e_y,max at the ego, e_y of the reference, reference
speed, then curvature at ds = 0, DS_ROAD, .., (R_ROAD - 1) DS_ROAD.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

K_OBSTACLES = 5
OBSTACLE_FIELDS = 10
SENSOR_RANGE_AHEAD = 150.0
SENSOR_RANGE_BEHIND = 50.0

EGO = slice(0, 7)
OBST0 = 7
(O_PRESENT, O_DS, O_DEY, O_VS, O_VEY, O_A, O_B, O_SIG_S, O_SIG_EY, O_SIG_RATE) = range(10)

# --- layout v0 --------------------------------------------------------------------------
H_FORECAST = 40
R_ROAD = 20
DS_ROAD = 5.0
WIND0 = OBST0 + K_OBSTACLES * OBSTACLE_FIELDS
ROAD0 = WIND0 + 2 * H_FORECAST
OBS_DIM = ROAD0 + 4 + R_ROAD
"""Length of a v0 observation (161)."""

# --- layout v1 --------------------------------------------------------------------------
N_AHEAD = 64
DS_AHEAD = 2.5
"""The road-ahead grid of layout v1: 64 points 2.5 m apart (0 .. 157.5 m ahead)."""
V1_WIND0 = WIND0
V1_ROAD0 = V1_WIND0 + 2 * N_AHEAD
OBS_DIM_V1 = V1_ROAD0 + 2 + 3 * N_AHEAD
"""Length of a v1 observation (379)."""

LAYOUT_V0, LAYOUT_V1 = 0, 1
"""Layout codes of the compiled observation pass."""


@dataclass(frozen=True)
class ObservationLayout:
    """One observation layout: its name, code, length and how to read its blocks."""

    name: str
    """"v0" or "v1" (the env version that uses it)."""
    code: int
    """LAYOUT_V0 or LAYOUT_V1."""
    dim: int
    """Length of the observation vector."""
    signature: str
    """What a checkpoint records of the layout it was trained on."""

    def __post_init__(self) -> None:
        if self.code not in (LAYOUT_V0, LAYOUT_V1):
            raise ValueError(f"layout code must be {LAYOUT_V0} or {LAYOUT_V1}, got {self.code!r}")

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite low/high bounds of the observation Box (values are clipped into them)."""
        return observation_bounds(self.name)


LAYOUTS: dict[str, ObservationLayout] = {
    "v0": ObservationLayout("v0", LAYOUT_V0, OBS_DIM,
                            f"{OBS_DIM}:{K_OBSTACLES}x{OBSTACLE_FIELDS}:{H_FORECAST}:{R_ROAD}"
                            f"@{DS_ROAD}"),
    "v1": ObservationLayout("v1", LAYOUT_V1, OBS_DIM_V1,
                            f"v1:{OBS_DIM_V1}:{K_OBSTACLES}x{OBSTACLE_FIELDS}:ahead{N_AHEAD}"
                            f"@{DS_AHEAD}"),
}
"""The layouts by name."""
CURRENT_LAYOUT = "v0"
"""The layout of an env built directly (``RoadEnv(...)``, ``RoadVectorEnv(...)``) and of the
``-v0`` ids; the ``-v1`` ids, which the presets, suites and shipped checkpoints use, observe in
v1."""


def layout_named(name: str) -> ObservationLayout:
    """The layout called ``name`` ("v0" or "v1"), or a ValueError listing them."""
    if name not in LAYOUTS:
        raise ValueError(f"unknown observation layout {name!r}; known: {sorted(LAYOUTS)}")
    return LAYOUTS[name]


def layout_of(obs_or_dim) -> ObservationLayout:
    """The layout of an observation (or batch, or a length): found by its length."""
    dim = obs_or_dim if isinstance(obs_or_dim, (int, np.integer)) else np.shape(obs_or_dim)[-1]
    for lay in LAYOUTS.values():
        if lay.dim == dim:
            return lay
    raise ValueError(f"an observation of length {dim} matches no layout; known: "
                     + ", ".join(f"{n} ({lay.dim})" for n, lay in LAYOUTS.items()))


def observation_bounds(name: str = "v0") -> tuple[np.ndarray, np.ndarray]:
    """Finite low/high bounds of layout ``name``'s observation Box."""
    lay = layout_named(name)
    lo, hi = np.empty(lay.dim), np.empty(lay.dim)
    lo[EGO] = [0.0, -30.0, -5.0, -np.pi, -50.0, -1.0, -10.0]
    hi[EGO] = [80.0, 30.0, 5.0, np.pi, 50.0, 1.0, 10.0]
    per = np.array([[0, 1], [-SENSOR_RANGE_BEHIND, SENSOR_RANGE_AHEAD], [-60, 60], [-80, 80],
                    [-20, 20], [0, 50], [0, 20], [0, 20], [0, 20], [0, 20]], float)
    for k in range(K_OBSTACLES):
        i = OBST0 + k * OBSTACLE_FIELDS
        lo[i:i + OBSTACLE_FIELDS], hi[i:i + OBSTACLE_FIELDS] = per[:, 0], per[:, 1]
    n = H_FORECAST if lay.code == LAYOUT_V0 else N_AHEAD
    lo[WIND0:WIND0 + n], hi[WIND0:WIND0 + n] = -60.0, 60.0
    lo[WIND0 + n:WIND0 + 2 * n], hi[WIND0 + n:WIND0 + 2 * n] = 0.0, 60.0
    r0 = WIND0 + 2 * n
    if lay.code == LAYOUT_V0:
        lo[r0:r0 + 4] = [-60.0, -60.0, -60.0, 0.0]
        hi[r0:r0 + 4] = [60.0, 60.0, 60.0, 80.0]
        lo[r0 + 4:], hi[r0 + 4:] = -0.05, 0.05
    else:
        lo[r0:r0 + 2], hi[r0:r0 + 2] = [-60.0, 0.0], [60.0, 80.0]
        lo[r0 + 2:r0 + 2 + 2 * N_AHEAD], hi[r0 + 2:r0 + 2 + 2 * N_AHEAD] = -60.0, 60.0
        lo[r0 + 2 + 2 * N_AHEAD:], hi[r0 + 2 + 2 * N_AHEAD:] = -0.05, 0.05
    return lo, hi


def obstacle_slots(obs: np.ndarray) -> np.ndarray:
    """View of the obstacle part as (..., K, 10) (the same in every layout)."""
    return obs[..., OBST0:WIND0].reshape(*obs.shape[:-1], K_OBSTACLES, OBSTACLE_FIELDS)


def wind_forecast(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) of the lateral-wind forecast, each (..., H) in v0, (..., N_AHEAD) in v1."""
    n = H_FORECAST if layout_of(obs).code == LAYOUT_V0 else N_AHEAD
    return obs[..., WIND0:WIND0 + n], obs[..., WIND0 + n:WIND0 + 2 * n]


@dataclass(frozen=True)
class RoadAhead:
    """The road block of one observation, as the planner reads it."""

    ey_ref: float
    """e_y of the reference lane centre (m)."""
    v_ref: float
    """Reference speed (m/s)."""
    ds: float
    """Spacing of the samples below (m); sample i lies i ds ahead of the ego."""
    ey_min: np.ndarray
    """e_y lower bound of the CoG along the grid (m); v0: one sample, at the ego."""
    ey_max: np.ndarray
    """e_y upper bound of the CoG along the grid (m); v0: one sample, at the ego."""
    curvature: np.ndarray
    """Road curvature along the grid (1/m)."""


def road_ahead(obs: np.ndarray) -> RoadAhead:
    """The road block of a single observation of either layout."""
    o = np.asarray(obs, dtype=float)
    if layout_of(o).code == LAYOUT_V0:
        r = o[ROAD0:]
        return RoadAhead(float(r[2]), float(r[3]), DS_ROAD, r[0:1].copy(), r[1:2].copy(),
                         r[4:].copy())
    r = o[V1_ROAD0:]
    n = N_AHEAD
    return RoadAhead(float(r[0]), float(r[1]), DS_AHEAD, r[2:2 + n].copy(),
                     r[2 + n:2 + 2 * n].copy(), r[2 + 2 * n:].copy())


def road_info(obs: np.ndarray) -> tuple[float, float, float, float, np.ndarray]:
    """(e_y_min, e_y_max at the ego, e_y_ref, v_ref, curvature samples) of one observation."""
    r = road_ahead(obs)
    return float(r.ey_min[0]), float(r.ey_max[0]), r.ey_ref, r.v_ref, r.curvature
