"""The observation layout shared by every scenario (and read by the agents).

A flat ``Box(float32)`` vector; every agent (SMPC, MPC, baselines, RL) reads the same one:

==========  =====  ==============================================================
slice       size   content
==========  =====  ==============================================================
EGO         7      vx (m/s), vy (m/s), r (rad/s), e_psi (rad), e_y (m),
                   last applied delta_f (rad), last applied a_x (m/s^2)
OBSTACLES   K*10   per slot, nearest first: present (0/1), ds, de_y (detected
                   position minus ego, m), v_s, v_ey (m/s), a, b (semi-axes
                   inflated by the ego's half length / width, m), sigma_s,
                   sigma_ey (detection std, m), sigma_rate (prediction std
                   growth, m/s); zeros when absent
WIND        2*H    forecast of the lateral wind at t = dt..H dt: mean (m/s), then
                   std (m/s)
ROAD        4+R    e_y,min and e_y,max bounds for the CoG (m, eq. 3.8), e_y of the
                   reference (target lane centre, m), reference speed (m/s), then
                   curvature at ds = 0, DS_ROAD, ..., (R-1) DS_ROAD ahead (1/m)
==========  =====  ==============================================================
"""

from __future__ import annotations

import numpy as np

K_OBSTACLES = 5
OBSTACLE_FIELDS = 10
H_FORECAST = 40
R_ROAD = 20
DS_ROAD = 5.0
SENSOR_RANGE_AHEAD = 150.0
SENSOR_RANGE_BEHIND = 50.0

EGO = slice(0, 7)
OBST0 = 7
WIND0 = OBST0 + K_OBSTACLES * OBSTACLE_FIELDS
ROAD0 = WIND0 + 2 * H_FORECAST
OBS_DIM = ROAD0 + 4 + R_ROAD

(O_PRESENT, O_DS, O_DEY, O_VS, O_VEY, O_A, O_B, O_SIG_S, O_SIG_EY, O_SIG_RATE) = range(10)


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Finite low/high bounds of the observation Box (values are clipped into them)."""
    lo, hi = np.empty(OBS_DIM), np.empty(OBS_DIM)
    lo[EGO] = [0.0, -30.0, -5.0, -np.pi, -50.0, -1.0, -10.0]
    hi[EGO] = [80.0, 30.0, 5.0, np.pi, 50.0, 1.0, 10.0]
    per = np.array([[0, 1], [-SENSOR_RANGE_BEHIND, SENSOR_RANGE_AHEAD], [-60, 60], [-80, 80],
                    [-20, 20], [0, 50], [0, 20], [0, 20], [0, 20], [0, 20]], float)
    for k in range(K_OBSTACLES):
        i = OBST0 + k * OBSTACLE_FIELDS
        lo[i:i + OBSTACLE_FIELDS], hi[i:i + OBSTACLE_FIELDS] = per[:, 0], per[:, 1]
    lo[WIND0:WIND0 + H_FORECAST], hi[WIND0:WIND0 + H_FORECAST] = -60.0, 60.0
    lo[WIND0 + H_FORECAST:ROAD0], hi[WIND0 + H_FORECAST:ROAD0] = 0.0, 60.0
    lo[ROAD0:ROAD0 + 4] = [-60.0, -60.0, -60.0, 0.0]
    hi[ROAD0:ROAD0 + 4] = [60.0, 60.0, 60.0, 80.0]
    lo[ROAD0 + 4:], hi[ROAD0 + 4:] = -0.05, 0.05
    return lo, hi


def obstacle_slots(obs: np.ndarray) -> np.ndarray:
    """View of the obstacle part as (..., K, 10)."""
    return obs[..., OBST0:WIND0].reshape(*obs.shape[:-1], K_OBSTACLES, OBSTACLE_FIELDS)


def wind_forecast(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) of the lateral-wind forecast, each (..., H)."""
    return obs[..., WIND0:WIND0 + H_FORECAST], obs[..., WIND0 + H_FORECAST:ROAD0]


def road_info(obs: np.ndarray) -> tuple[float, float, float, float, np.ndarray]:
    """(e_y_min, e_y_max, e_y_ref, v_ref, curvature samples) of a single observation."""
    r = obs[ROAD0:]
    return float(r[0]), float(r[1]), float(r[2]), float(r[3]), r[4:]
