"""The ego inside live traffic: spawn layout, reactivity, at-fault attribution, collisions
among highway-env's own vehicles."""

import gymnasium as gym
import numpy as np
import pytest

import smpc_gym  # noqa: F401
from smpc_gym.envs.attribution import collision_at_fault, struck_part
from smpc_gym.envs.config import ScenarioConfig
from smpc_gym.envs.road_env import RoadEnv
from smpc_gym.obstacles.highway import HighwayScene, from_highway, spawn_counts
from smpc_gym.obstacles.streams import ObstacleSpec

LIVE = "smpc_gym/HighwayTraffic-v0"


def _others_by_lane(env):
    sim = env.unwrapped.stream._sim
    out = {}
    for v in sim.others():
        s, ey, _ = from_highway(v.position[0], v.position[1], 0.0, sim.x0, sim.y_ref)
        out.setdefault(int(round(ey / 4.0)), []).append((float(s), v))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spawn_puts_vehicles_behind_and_ahead_in_every_lane(seed):
    pytest.importorskip("highway_env")
    scene = HighwayScene()
    env = gym.make(LIVE)
    env.reset(seed=seed)
    lanes = _others_by_lane(env)
    assert sorted(lanes) == [0, 1, 2]
    n_behind = 0
    for lane, vs in lanes.items():
        s = np.array([x for x, _ in vs])
        assert (s < 0).any() and (s > 0).any(), (lane, np.sort(s))
        n_behind += int((s < 0).sum())
        if lane == 1:  # the ego's lane keeps the spawn spacing around the ego
            assert np.abs(s).min() >= scene.ego_spacing * scene.spawn_offset - 1e-6
    assert n_behind == round(scene.behind_share * scene.vehicles_count)
    # desired speeds spread around the ego's reference (25 m/s): some faster, some slower
    v_des = np.array([v.target_speed for vs in lanes.values() for _, v in vs])
    assert v_des.min() >= 20.0 and v_des.max() <= 30.0
    assert (v_des > 26.0).sum() >= 3 and (v_des < 24.0).sum() >= 3
    # density: highway-fast's vehicles per metre of road (3 lanes: 71 m between vehicles)
    s_all = np.sort([x for vs in lanes.values() for x, _ in vs])
    per_lane_gap = 3 * np.ptp(s_all) / (len(s_all) - 1)
    assert 0.6 * scene.lane_gap < per_lane_gap < 1.4 * scene.lane_gap
    env.close()


def test_spawn_options_density_share_and_behaviour_mix():
    pytest.importorskip("highway_env")
    from highway_env.vehicle.behavior import AggressiveVehicle, DefensiveVehicle

    env = gym.make(LIVE, traffic={"behind_share": 0.0, "vehicles_density": 2.0})
    env.reset(seed=0)
    s = [x for vs in _others_by_lane(env).values() for x, _ in vs]
    assert min(s) > 0  # all ahead, as highway-env spawns
    assert np.ptp(s) < 0.7 * 19 * HighwayScene().lane_gap / 3  # denser than at density 1
    env.close()
    env = gym.make(LIVE, traffic={"aggressive_share": 0.5, "defensive_share": 0.5})
    env.reset(seed=0)
    kinds = [type(v) for v in env.unwrapped.stream._sim.others()]
    assert set(kinds) == {AggressiveVehicle, DefensiveVehicle}
    for _ in range(20):
        env.step(np.zeros(2, np.float32))
    env.close()
    assert spawn_counts(HighwayScene(vehicles_count=7, behind_share=3 / 7), 1).tolist() == \
        [[1, 1], [1, 2], [1, 1]]


@pytest.mark.parametrize("bad, match", [
    ({"behind_share": 1.5}, "behind_share must be a number in"),
    ({"speed_spread": -1.0}, "speed_spread must be a number in"),
    ({"aggressive_share": 0.7, "defensive_share": 0.5}, "aggressive_share.*<= 1"),
    ({"speed_spread": 14.0, "ego_speed": 10.0}, "slowest desired speed"),
    ({"vehicles_density": "dense"}, "vehicles_density must be a number"),
    ({"traffic_crashes": 1}, "traffic_crashes must be true or false"),
])
def test_bad_spawn_options_are_refused_by_name(bad, match):
    with pytest.raises(ValueError, match=match):
        HighwayScene.from_options(bad)


def test_follower_brakes_when_the_ego_brakes():
    """Reactivity check: same seed, the ego cruising vs braking hard for 3 s; the nearest
    follower in its lane ends slower when the ego brakes (target >= 2 m/s)."""
    pytest.importorskip("highway_env")
    from smpc_gym.envs.traffic_checks import reactivity_check

    r = reactivity_check(10000)
    assert r["ego_cruise"] - r["ego_brake"] > 10.0
    assert r["gap"] < 50.0
    assert r["dv"] >= 2.0, r


# --- attribution on scripted collisions -------------------------------------------------
CALM = dict(wind={"mean": 0.0, "turbulence_std": 0.0, "components": []}, v0=25.0,
            v0_jitter=0.0, e_y0_jitter=0.0, road={"n_lanes": 2, "lane_width": 4.0})


def _crash(obstacle: ObstacleSpec, steer=None, accel=0.0, n=200):
    """Run a calm 2-lane road with one scripted obstacle until the first collision, lane
    keeping unless ``steer`` (normalised) is given; returns the collision step's info."""
    from smpc_gym.agents import LaneKeepingAgent

    env = RoadEnv(ScenarioConfig().replace(**CALM, obstacles=[obstacle]))
    lk = LaneKeepingAgent(env)
    obs, _ = env.reset(seed=0)
    for k in range(n):
        a, _ = lk.predict(obs)
        if steer is not None:
            a[0] = steer(k)
        a[1] = accel
        obs, _, te, _, info = env.step(a)
        if info["collision"]:
            return info
        assert not te, info["reason"]
    raise AssertionError("no collision")


def test_rear_ended_while_keeping_the_lane_is_not_at_fault():
    info = _crash(ObstacleSpec(s0=-15.0, v_s=32.0))  # faster vehicle from behind
    assert info["collision"] and not info["collision_at_fault"]
    assert info["reason"] == "collision"


def test_front_strike_is_at_fault():
    info = _crash(ObstacleSpec(s0=40.0, v_s=15.0))  # ego runs into a slower vehicle
    assert info["collision"] and info["collision_at_fault"]


def test_cut_in_into_the_ego_is_not_its_fault_but_its_own_cut_in_is():
    # a vehicle from the left lane moves across into the ego, which keeps its lane
    other = ObstacleSpec(s0=1.0, e_y=4.0, waypoints=((0.0, 1.0, 4.0), (1.0, 26.0, 4.0),
                                                     (3.0, 76.0, 0.0)))
    info = _crash(other)
    assert info["collision"] and not info["collision_at_fault"]
    # the ego steers into a vehicle driving beside it in the left lane
    beside = ObstacleSpec(s0=0.5, e_y=4.0, v_s=25.0)
    info = _crash(beside, steer=lambda k: 0.15 if k < 10 else 0.0)
    assert info["collision"] and info["collision_at_fault"]


def test_struck_part_rule():
    st = np.array([25.0, 0.0, 0.0, 0.0, 0.0, 100.0])
    rtab = np.zeros((1, 3))
    size = (4.8, 1.9)
    assert struck_part(st, size, np.array([104.0, 0.3, 0.0, 4.8, 1.9]), rtab) == "front"
    assert struck_part(st, size, np.array([96.0, -0.3, 0.0, 4.8, 1.9]), rtab) == "rear"
    assert struck_part(st, size, np.array([101.0, 1.8, 0.0, 4.8, 1.9]), rtab) == "side"
    centres = np.array([0.0, 4.0])
    rear = np.array([[96.0, 0.0, 0.0, 4.8, 1.9]])
    assert not collision_at_fault(st, size, rear, centres, rtab)
    moving = st.copy()
    moving[1] = 1.0  # lateral speed 1 m/s: a lane change
    assert collision_at_fault(moving, size, rear, centres, rtab)
    far = np.array([[80.0, 0.0, 0.0, 4.8, 1.9]])  # not touching: no fault
    assert not collision_at_fault(moving, size, far, centres, rtab)


def test_an_evasive_move_away_from_a_vehicle_cutting_in_is_not_a_lane_change_into_it():
    """A car from the right lane cuts in beside the ego's front at 4.5 m/s across the road;
    the ego, near its lane centre, swerves left at 1.5 m/s: not at fault. The same contact is
    the ego's when it moves toward the other, when the other does not cut in (a parked car, or
    one drifting at 0.3 m/s), or when the ego straddles two lanes."""
    rtab, size, centres = np.zeros((1, 3)), (5.0, 2.0), np.array([0.0, 4.0, 8.0])
    ego = np.array([25.0, 1.5, 0.0, 0.0, 4.2, 100.0])  # e_y 4.2, moving left at 1.5 m/s
    car = np.array([[102.4, 2.3, 0.22, 5.0, 2.0]])  # ahead right, overlapping the ego's side
    assert struck_part(ego, size, car[0], rtab) == "side"
    cutting_in = np.array([[18.3, 4.5]])
    assert not collision_at_fault(ego, size, car, centres, rtab, cutting_in)
    assert collision_at_fault(ego, size, car, centres, rtab)  # velocities unknown: 0
    assert collision_at_fault(ego, size, car, centres, rtab, np.array([[18.3, 0.3]]))
    toward = ego.copy()
    toward[1] = -1.5  # the ego moves right, into the car
    assert collision_at_fault(toward, size, car, centres, rtab, cutting_in)
    straddling = ego.copy()
    straddling[4] = 5.6  # 1.6 m from the nearest lane centre
    car_high = car.copy()
    car_high[0, 1] = 3.7
    assert collision_at_fault(straddling, size, car_high, centres, rtab, cutting_in)
    keeping = ego.copy()
    keeping[1] = 0.0  # in its lane, struck on the side: not at fault, as before
    assert not collision_at_fault(keeping, size, car, centres, rtab, cutting_in)
    mirror, car_left = ego.copy(), car.copy()  # the same scene mirrored across the lane
    mirror[1], mirror[4], car_left[0, 1:3] = -1.5, 3.8, (5.7, -0.22)
    assert not collision_at_fault(mirror, size, car_left, centres, rtab, np.array([[18.3, -4.5]]))
    assert collision_at_fault(mirror, size, car_left, centres, rtab)


def test_a_follower_that_follows_the_ego_out_of_its_lane_does_not_cut_in():
    """The ego leaves its lane at 1 m/s and its follower, directly behind, moves the same way
    and strikes its rear: a rear contact in a lane change stays the ego's, whatever the
    follower's lateral speed (the exemption is for side contacts only), in either direction."""
    rtab, size, centres = np.zeros((1, 3)), (5.0, 2.0), np.array([0.0, 4.0, 8.0])
    for sign in (1.0, -1.0):
        ego = np.array([25.0, sign * 1.0, 0.0, 0.0, 4.0 + sign * 0.3, 100.0])
        follower = np.array([[95.5, 4.0, 0.0, 5.0, 2.0]])
        assert struck_part(ego, size, follower[0], rtab) == "rear"
        assert collision_at_fault(ego, size, follower, centres, rtab,
                                  np.array([[27.0, sign * 1.0]]))


@pytest.mark.parametrize("crashes", [False, True])
def test_collisions_among_highway_vehicles_are_counted_apart(crashes):
    """Two highway-env vehicles put on top of each other far from the ego: counted once in
    info['traffic_collisions'], not a collision of the ego, the episode goes on."""
    pytest.importorskip("highway_env")
    env = gym.make(LIVE, traffic={"traffic_crashes": crashes})
    env.reset(seed=4)
    lanes = _others_by_lane(env)
    ahead = sorted((x, v) for x, v in lanes[0] if x > 60.0)
    (_, a), (_, b) = ahead[:2]
    b.position = a.position + np.array([2.0, 0.3])
    b.on_state_update()
    counts, total = [], 0
    for _ in range(10):
        _, _, te, _, info = env.step(np.zeros(2, np.float32))
        counts.append(info["traffic_collisions"])
        assert not info["collision"] and not info["collision_at_fault"] and not te
    total = env.unwrapped.stream.traffic_collisions_total
    assert counts[0] == 1 and sum(counts) == total == 1
    if crashes:
        assert a.crashed and b.crashed  # highway-env's own physics took over
    env.close()


def test_lane_choice_keeps_mobil_safe_gap_to_the_new_follower():
    """MOBIL's safe-deceleration criterion on the observation: a follower in the next lane at
    the ego's speed is safe 45 m behind, not 25 m; one 5 m/s faster is unsafe even at 45 m
    (the follower would have to brake harder than 4 m/s^2)."""
    from smpc_gym.agents.lane_choice import LaneChoiceSettings, LaneChooser
    from smpc_gym.envs.layout import O_A, O_B, O_DEY, O_DS, O_PRESENT, O_VS, OBSTACLE_FIELDS

    chooser = LaneChooser(np.array([0.0, 4.0, 8.0]), home=1, lane_width=4.0, dt=0.05)

    def left_lane_ok(ds, v_f, vx=25.0):
        o = np.zeros((1, OBSTACLE_FIELDS))
        o[0, O_PRESENT], o[0, O_DS], o[0, O_DEY], o[0, O_VS] = 1.0, ds, 4.0, v_f
        o[0, O_A], o[0, O_B] = 4.85, 1.9
        _, ok = chooser.lane_stats(o, 4.0, vx, 25.0)
        return bool(ok[2])

    assert left_lane_ok(-45.0, 25.0) and not left_lane_ok(-25.0, 25.0)
    assert not left_lane_ok(-45.0, 30.0)
    assert left_lane_ok(-25.0, 18.0)  # a slower follower falls back
    c = LaneChoiceSettings()
    assert c.follower_accel(40.15, 25.0, 25.0) == pytest.approx(-3.0 * (42.5 / 40.15) ** 2)


def test_traffic_rules_follow_the_scenarios_flag_not_its_name():
    import gymnasium as gym

    from smpc_gym.agents import SMPCAgent

    # a scene named "Highway" without the flag keeps the thesis's pass-on-a-side rule
    assert not SMPCAgent(gym.make("smpc_gym/StaticObstacle-v0", name="Highway")).settings.traffic
    # any name with the flag gets the traffic rules, and so do the ramp scenes
    assert SMPCAgent(gym.make("smpc_gym/StaticObstacle-v0", name="my_scene",
                              traffic=True)).settings.traffic
    assert SMPCAgent(gym.make("smpc_gym/HighwayMerge-v0")).settings.traffic
