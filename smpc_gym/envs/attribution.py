"""Who caused a collision: at-fault attribution of the ego's collisions (info key
``collision_at_fault``).

Rule, on the true bodies at the step the collision is detected (each obstacle whose body
rectangle overlaps the ego's):

* The struck part of the ego is where the other body's centre lies in the ego's body frame,
  scaled by the two bodies' summed half sizes, ``u = dx / (hl_e + hl_o)``, ``v = dy / (hw_e +
  hw_o)``: the FRONT if ``u >= |v|``, the REAR if ``-u >= |v|``, else a SIDE.
* The ego is IN A LANE CHANGE when its lateral speed across the road exceeds
  :data:`LANE_CHANGE_SPEED` or its centre is more than :data:`LANE_CHANGE_OFFSET` from every
  lane centre.
* The other CUTS IN when it moves across the road toward the ego faster than
  :data:`LANE_CHANGE_SPEED`.
* At fault: the ego's front strikes; or the ego is in a lane change (its side or rear is
  struck while it moves into a lane), unless its SIDE is struck while it is within
  :data:`LANE_CHANGE_OFFSET` of a lane centre, moving away from the other (whose side of the
  ego is the sign of ``v``), and the other cuts in (an evasive move away from a vehicle
  cutting in is not a lane change into it). Not at fault: struck from behind or from the side
  while keeping its lane (rear-ended; a vehicle cutting into it), or on the side while evading
  such a vehicle.

The rule's number is :data:`RULE`; results folders record it, and folders of different rules
are not merged.

Collisions among the other vehicles are not the ego's (``info["traffic_collisions"]``).
"""

from __future__ import annotations

from math import cos, sin

import numpy as np

from ..obstacles.geometry import rectangles_signed_distance
from ..road import WORLD_DS, road_to_world

RULE = 2
"""The at-fault rule's number: 1 blamed every lane change, 2 exempts the evasive move above."""
LANE_CHANGE_SPEED = 0.5
"""Lateral speed (m/s, across the road) above which the ego counts as changing lanes."""
LANE_CHANGE_OFFSET = 1.0
"""Distance of the ego's centre from the nearest lane centre (m) beyond which it counts as
changing lanes."""


def lateral_speed(state: np.ndarray) -> float:
    """The ego's speed across the road (m/s, + toward +e_y) from state [vx, vy, r, e_psi, ...]."""
    vx, vy, _, e_psi = state[:4]
    return float(vx * sin(e_psi) + vy * cos(e_psi))


def between_lanes(state: np.ndarray, lane_centres: np.ndarray) -> bool:
    """Whether the ego's centre is more than :data:`LANE_CHANGE_OFFSET` from every lane
    centre."""
    return bool(np.min(np.abs(np.asarray(lane_centres) - state[4])) > LANE_CHANGE_OFFSET)


def in_lane_change(state: np.ndarray, lane_centres: np.ndarray) -> bool:
    """Whether the ego (state [vx, vy, r, e_psi, e_y, s]) is changing lanes (module rule)."""
    return abs(lateral_speed(state)) > LANE_CHANGE_SPEED or between_lanes(state, lane_centres)


def contact_offset(state: np.ndarray, ego_size: tuple[float, float], other: np.ndarray,
                   rtab: np.ndarray) -> tuple[float, float]:
    """(u, v): the centre of an obstacle (s, e_y, heading, length, width) in the ego's body
    frame (forward, left), scaled by the two bodies' summed half lengths and half widths
    (module rule), in the world frame of ``rtab`` (road.world_table)."""
    xe, ye, he = road_to_world(state[5], state[4], state[3], rtab, WORLD_DS)
    xo, yo, _ = road_to_world(other[0], other[1], other[2], rtab, WORLD_DS)
    c, s = cos(he), sin(he)
    dx, dy = c * (xo - xe) + s * (yo - ye), -s * (xo - xe) + c * (yo - ye)
    return dx / (0.5 * (ego_size[0] + other[3])), dy / (0.5 * (ego_size[1] + other[4]))


def struck_part(state: np.ndarray, ego_size: tuple[float, float], other: np.ndarray,
                rtab: np.ndarray) -> str:
    """"front", "rear" or "side": the ego's part an obstacle (s, e_y, heading, length, width)
    strikes (module rule)."""
    u, v = contact_offset(state, ego_size, other, rtab)
    if u >= abs(v):
        return "front"
    return "rear" if -u >= abs(v) else "side"


def collision_at_fault(state: np.ndarray, ego_size: tuple[float, float],
                       obstacles: np.ndarray, lane_centres: np.ndarray,
                       rtab: np.ndarray, velocities: np.ndarray | None = None) -> bool:
    """Whether the ego is at fault for its collision with the obstacles (M, 5) (true s, e_y,
    heading, length, width) whose bodies overlap its own (module rule); False without one.
    ``velocities`` (M, 2): the obstacles' true (v_s, v_ey) (m/s); None: taken as 0 (no
    obstacle cuts in)."""
    xe, ye, he = road_to_world(state[5], state[4], state[3], rtab, WORLD_DS)
    v_lat = lateral_speed(state)
    straddling = between_lanes(state, lane_centres)
    obstacles = np.asarray(obstacles, float).reshape(-1, 5)
    v_ey = (np.zeros(len(obstacles)) if velocities is None
            else np.asarray(velocities, float).reshape(-1, 2)[:, 1])
    if len(v_ey) != len(obstacles):
        raise ValueError(f"velocities must have one row per obstacle: {len(v_ey)} rows for "
                         f"{len(obstacles)} obstacles")
    for o, v_other in zip(obstacles, v_ey, strict=True):
        xo, yo, ho = road_to_world(o[0], o[1], o[2], rtab, WORLD_DS)
        if rectangles_signed_distance(xe, ye, he, ego_size[0], ego_size[1], xo, yo, ho,
                                      o[3], o[4]) >= 0.0:
            continue
        u, v = contact_offset(state, ego_size, o, rtab)
        if straddling or u >= abs(v):  # between lanes, or its front strikes
            return True
        if abs(v_lat) > LANE_CHANGE_SPEED:
            toward = 1.0 if v > 0.0 else -1.0  # the other's side of the ego (left: +e_y)
            evading = (-u < abs(v) and v_lat * toward < 0.0
                       and -v_other * toward > LANE_CHANGE_SPEED)
            if not evading:
                return True
    return False
