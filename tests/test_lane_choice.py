"""Lane choice in traffic: lanes that end are seen ahead and never chosen, an ending lane is
left, and a lane change is completed or aborted back, never held between lanes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import smpc_gym  # noqa: F401 - registers the envs
from smpc_gym.agents.lane_choice import LaneChoiceSettings, LaneChooser
from smpc_gym.envs.layout import O_A, O_B, O_DEY, O_DS, O_PRESENT, O_VS, OBSTACLE_FIELDS, road_ahead

CENTRES = np.array([0.0, 4.0, 8.0])
OFFSET = 1.1  # half the car's width and the road margin (m)
DT = 0.05
GRID = np.arange(64) * 2.5


def _car(ds: float, dey: float, v: float) -> np.ndarray:
    o = np.zeros(OBSTACLE_FIELDS)
    o[O_PRESENT], o[O_DS], o[O_DEY], o[O_VS], o[O_A], o[O_B] = 1.0, ds, dey, v, 4.85, 1.9
    return o


def _obstacles(*cars: np.ndarray) -> np.ndarray:
    out = np.zeros((10, OBSTACLE_FIELDS))
    for i, c in enumerate(cars):
        out[i] = c
    return out


def _bounds(right_close_at: float | None) -> tuple[np.ndarray, np.ndarray]:
    """CoG bounds of a three-lane road of 4 m lanes; with ``right_close_at`` the right lane
    closes over 60 m from that distance ahead (m)."""
    right = np.full(GRID.size, -2.0)
    if right_close_at is not None:
        right = -2.0 + 4.0 * np.clip((GRID - right_close_at) / 60.0, 0.0, 1.0)
    return right + OFFSET, np.full(GRID.size, 10.0 - OFFSET)


def _chooser(home: int = 1, follows_traffic: bool = True, **settings) -> LaneChooser:
    return LaneChooser(CENTRES, home, 4.0, DT, LaneChoiceSettings(**settings),
                       edge_offset=OFFSET, follows_traffic=follows_traffic)


def test_open_lanes_follow_the_bounds_ahead():
    ch = _chooser()
    assert ch.open_lanes(*_bounds(None), 2.5).tolist() == [True, True, True]
    assert ch.open_lanes(*_bounds(120.0), 2.5).tolist() == [False, True, True]
    # beyond the view the closing does not count
    far = _chooser(end_view=100.0)
    assert far.open_lanes(*_bounds(120.0), 2.5).tolist() == [True, True, True]


def test_a_closing_lane_is_refused_even_when_faster():
    """A slow leader in the ego's lane, the right lane free but closing 120 m ahead and the
    left lane blocked by a fast follower: without the road ahead the chooser takes the right
    lane; with it, it stays."""
    obs = _obstacles(_car(30.0, 0.0, 15.0), _car(-15.0, 4.0, 30.0))
    blind = _chooser()
    assert blind(obs, 4.0, 25.0, 25.0) == 0
    seeing = _chooser()
    lo, hi = _bounds(120.0)
    for _ in range(200):
        assert seeing(obs, 4.0, 25.0, 25.0, lo, hi, 2.5) == 1


def test_an_ending_lane_is_left_when_the_next_is_safe():
    """The ego's (home) lane ends ahead: it moves to the open lane at once, but only while
    the new follower is safe (MOBIL), and never comes back."""
    lo, hi = _bounds(100.0)
    ch = _chooser(home=0)
    unsafe = _obstacles(_car(-12.0, 4.0, 28.0))
    for _ in range(40):
        assert ch(unsafe, 0.0, 25.0, 25.0, lo, hi, 2.5) == 0  # waits for a gap
        assert ch.refuge == 1  # a braking fallback would steer to the open lane
    assert ch(_obstacles(), 0.0, 25.0, 25.0, lo, hi, 2.5) == 1
    for _ in range(200):  # home is closed: no return, whatever the hold time
        assert ch(_obstacles(), 4.0, 25.0, 25.0, lo, hi, 2.5) == 1


def test_a_lane_change_held_between_lanes_is_aborted_back():
    ch = _chooser(abort_after=2.0)
    slow = _obstacles(_car(30.0, 0.0, 15.0), _car(30.0, -4.0, 15.0))
    assert ch(slow, 4.0, 25.0, 25.0) == 2  # the left lane is the fast one
    n_between = 0
    while ch.target == 2:
        ch(slow, 6.0, 25.0, 25.0)  # stuck on the line between lanes 1 and 2
        n_between += 1
        assert n_between * DT <= 2.0 + 2 * DT
    assert ch.target == 1 and ch.aborts == 1 and n_between * DT > 1.9
    # an abort is a decision: it holds, and the ego goes back to its lane
    for _ in range(10):
        assert ch(slow, 5.0, 25.0, 25.0) == 1


def test_a_lane_change_completes_once_across_and_aborts_before():
    """The target lane closes up (an unsafe follower appears) during the change: before the
    midline the change is aborted, past it the ego completes it."""
    slow = _obstacles(_car(30.0, 0.0, 15.0), _car(30.0, -4.0, 15.0))
    for ey, expected in ((5.3, 1), (6.5, 2)):
        ch = _chooser()
        assert ch(slow, 4.0, 25.0, 25.0) == 2
        # the slow leaders stay in lanes 0 and 1, a fast follower appears in lane 2
        fol = _obstacles(_car(30.0, 4.0 - ey, 15.0), _car(30.0, -ey, 15.0),
                         _car(-10.0, 8.0 - ey, 30.0))
        assert ch(fol, ey, 25.0, 25.0) == expected
    ch = _chooser()
    ch(slow, 4.0, 25.0, 25.0)
    ch(_obstacles(), 7.6, 25.0, 25.0)  # arrived: the change is complete
    assert ch.origin == ch.target == 2


def test_an_ending_lane_is_visible_before_its_taper():
    """HighwayLaneDrop-v1: the right lane's closing shows in the observation's bounds ahead
    (the chooser calls it closed) before the ego reaches the taper; layout v0 shows the
    bound at the ego only, so the lane still looks open there."""
    pytest.importorskip("highway_env")
    seen = {}
    for version in ("v1", "v0"):
        env = gym.make(f"smpc_gym/HighwayLaneDrop-{version}")
        obs, _ = env.reset(seed=3)
        u = env.unwrapped
        cfg, scene = u.config, u.stream.scene
        taper_start = scene.lane_end() - scene.taper
        centres = np.array([cfg.road.lane_center(i) for i in range(cfg.road.n_lanes)])
        ch = LaneChooser(centres, 1, cfg.road.lane_width, cfg.dt,
                         edge_offset=0.5 * cfg.params.width + cfg.road.margin)
        closed_at = None
        for _ in range(300):
            road = road_ahead(obs)
            s = float(u.state[5])
            if not ch.open_lanes(road.ey_min, road.ey_max, road.ds)[0]:
                closed_at = s
                break
            obs, _, te, tr, _ = env.step(np.zeros(2))
            if te or tr:
                break
        seen[version] = (closed_at, taper_start)
        env.close()
    closed_at, taper_start = seen["v1"]
    assert closed_at is not None and closed_at < taper_start - 100.0
    assert seen["v0"][0] is None or seen["v0"][0] >= taper_start


@pytest.mark.slow
@pytest.mark.parametrize("env_id, seed", [("smpc_gym/HighwayLaneDropReplay-v1", 0),
                                          ("smpc_gym/HighwayMergeReplay-v1", 96002)])
def test_smpc_leaves_the_ending_lane_and_stays_on_the_road(env_id, seed):
    """Scripted: the lane drop with the ego starting in the dropped lane, and the merge scene
    whose merge lane once drew the ego off the road. The SMPC's target leaves (lane drop) or
    never takes (merge) the ending lane 0, and the ego stays on the road, in an open lane."""
    pytest.importorskip("highway_env")
    from smpc_gym.agents import SMPCAgent

    drop = "LaneDrop" in env_id
    env = gym.make(env_id, **({"target_lane": 0} if drop else {}))
    agent = SMPCAgent(env, p=0.9)
    obs, _ = env.reset(seed=seed)
    taper_start = env.unwrapped.config.road.edges_s[-2]  # where the ending lane starts closing
    targets, off = [], False
    for _ in range(400):
        action, _ = agent.predict(obs)
        obs, _, te, tr, info = env.step(action)
        targets.append((float(info["state"][5]), agent.choosers[0].target))
        off |= bool(info["offroad"])
        if te or tr:
            break
    assert not off and not info["collision"]
    if drop:
        assert any(t == 1 for s, t in targets if s < taper_start)
    else:
        assert all(t != 0 for _, t in targets)
    road = env.unwrapped.config.road
    assert min(abs(float(info["state"][4]) - road.lane_center(i)) for i in (1, 2)) < 1.0
    env.close()



def test_a_vehicle_cutting_in_ahead_is_followed_unless_it_merges_from_an_ending_lane():
    """A vehicle ahead in the next lane moving toward the ego's lane gets the follow rule when
    its lateral speed brings it into the lane within CUT_IN_TIME and the ego can fall in
    behind it; one driving straight, moving away, too slow to arrive, too close to brake
    for, or merging from a lane that ends (``cut_in=False``) is passed on a side."""
    from smpc_gym.planning.obstacle_constraints import traffic_side

    args = dict(ds=12.0, e_o=0.0, v_s=20.0, a=4.85, b=2.3, ey_ego=4.0, ey_ref=4.0)
    assert traffic_side(**args, v_ey=1.5, v_ego=24.0) == 0  # at 4 - 3 m in 2 s: in lane
    assert traffic_side(**args, v_ego=24.0) is None
    assert traffic_side(**args, v_ey=-1.5, v_ego=24.0) is None
    assert traffic_side(**args, v_ey=0.5, v_ego=24.0) is None  # only 1 m closer in 2 s
    assert traffic_side(**{**args, "ds": -3.0}, v_ey=1.5, v_ego=24.0) is None  # it yields
    assert traffic_side(**args, v_ey=1.5, v_ego=30.0) is None  # 10 m/s to shed in 7 m
    assert traffic_side(**args, v_ey=1.5, v_ego=24.0, cut_in=False) is None


def test_the_target_lanes_leader_is_followed_during_a_lane_change():
    """Changing into the next lane with a slower vehicle ahead in it: the ego falls in behind
    it (follow rule) when it can at CUT_IN_DECEL, instead of being held on one side of it; a
    vehicle too close to brake for, or outside the target lane, is passed on a side."""
    from smpc_gym.planning.obstacle_constraints import traffic_side

    args = dict(e_o=4.0, v_s=15.0, a=4.85, b=2.3, ey_ego=0.0, ey_ref=4.0, v_ego=22.0)
    assert traffic_side(ds=25.0, **args) == 0  # 7 m/s to shed in 20 m at 4 m/s^2: behind it
    assert traffic_side(ds=8.0, **args) is None  # 7 m/s in 3 m: too late, pass on a side
    assert traffic_side(ds=25.0, **{**args, "e_o": 8.0}) is None  # not in the target lane
    assert traffic_side(ds=25.0, **{**args, "v_s": 0.5}) is None  # a parked car: passed
    assert traffic_side(ds=25.0, **args, cut_in=False) is None  # merging from an ending lane


@pytest.mark.slow
def test_returning_to_the_home_lane_falls_in_behind_its_slow_leader():
    """HighwayLaneDropReplay seed 10009: returning from the left lane with a slower car 25 m
    ahead in the home lane, the ego was held left of that car by a pass-on-the-left row,
    passed it on the right into the dropped lane and struck the queue at that lane's end. It
    now falls in behind it and ends the recording without a collision, on the road."""
    pytest.importorskip("highway_env")
    from smpc_gym.agents import SMPCAgent

    env = gym.make("smpc_gym/HighwayLaneDropReplay-v1")
    agent = SMPCAgent(env, p=0.9)
    obs, _ = env.reset(seed=10009)
    hit = off = False
    for _ in range(400):
        action, _ = agent.predict(obs)
        obs, _, te, tr, info = env.step(action)
        hit |= bool(info["collision"])
        off |= bool(info["offroad"])
        if te or tr:
            break
    assert not hit and not off
    env.close()


def test_vehicles_in_an_ending_lane_are_marked_as_merging():
    ch = _chooser()
    lo, hi = _bounds(100.0)
    ch(_obstacles(), 4.0, 25.0, 25.0, lo, hi, 2.5)  # lane 0 ends ahead
    obs = _obstacles(_car(10.0, -4.0, 20.0), _car(10.0, 4.0, 20.0))
    assert ch.in_open_lane(obs, 4.0)[:3].tolist() == [False, True, False]


def _simulated_closing(dv: float, jerk: float, c: LaneChoiceSettings, accel: float = 0.0,
                       decel: float | None = None, dt: float = 1e-4) -> float:
    """The closing distance integrated in small time steps (the other at constant speed):
    the ego keeps ``accel`` for the reaction time, then its acceleration falls at ``jerk``
    down to ``-decel``."""
    b = c.pass_decel if decel is None else decel
    dist, rel, a, t = 0.0, dv, max(accel, 0.0), 0.0
    while rel > 0.0 or a > 0.0:
        if t >= c.pass_delay:
            a = max(a - jerk * dt, -b)
        rel += a * dt
        dist += max(rel, 0.0) * dt
        t += dt
    return dist


@pytest.mark.parametrize("dv, accel, decel", [(0.5, 0.0, None), (1.5, 0.0, None),
                                              (3.0, 0.0, None), (6.0, 0.0, None),
                                              (12.0, 0.0, None), (1.0, 2.0, None),
                                              (6.0, 1.0, None), (6.0, 0.0, 2.5)])
def test_the_closing_distance_of_a_cut_in_matches_a_time_stepped_braking(dv, accel, decel):
    """Every branch: speed matched during the jerk ramp or after it at full braking, from
    no acceleration or from accelerating, at the default braking or a weaker one."""
    c = LaneChoiceSettings()
    assert c.closing_distance(dv, 5.0, accel, decel) == pytest.approx(
        _simulated_closing(dv, 5.0, c, accel, decel), abs=0.01)


@pytest.mark.parametrize("jerk, accel, decel", [(5.0, 0.0, 4.0), (2.0, 1.5, 8.0),
                                                (20.0, 0.0, 2.0), (1e-4, 0.0, 4.0)])
def test_passing_dv_inverts_the_closing_distance(jerk, accel, decel):
    c = LaneChoiceSettings()
    for gap in (2.0, 2.001, 3.0, 7.3, 15.0, 50.0, 150.0):
        dv = c.passing_dv(gap, jerk, accel, decel)
        room = gap - c.pass_gap
        if dv == 0.0:
            assert c.closing_distance(0.0, jerk, accel, decel) >= room - 1e-9
        else:
            assert c.closing_distance(dv, jerk, accel, decel) == pytest.approx(room, abs=1e-6)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="jerk"):
            c.passing_dv(10.0, bad)


def test_passing_is_capped_at_the_speed_from_which_a_cut_in_can_be_braked_for():
    """A vehicle ahead in an open lane next to the ego's caps the ego's speed at its own
    plus the closing speed whose braking distance leaves ``pass_gap`` of the bumper gap, but
    never below its own plus ``pass_margin``; vehicles behind, alongside, two lanes away, in
    the ego's lane, in a closed lane or slower than ``pass_min_speed`` do not; the nearest of
    several counts; accelerating, or a vehicle that brakes less hard, lowers the cap."""
    c = LaneChoiceSettings()
    ch = _chooser()
    jerk = 5.0
    lo, hi = _bounds(None)
    ch(_obstacles(), 4.0, 25.0, 25.0, lo, hi, 2.5)  # every lane open
    cap = ch.passing_speed(_obstacles(_car(12.0, 4.0, 18.0)), 4.0, jerk)
    gap = 12.0 - 4.85
    assert 18.0 + c.pass_margin < cap < 25.0
    assert c.closing_distance(cap - 18.0, jerk) == pytest.approx(gap - c.pass_gap, abs=1e-6)
    assert ch.passing_speed(_obstacles(_car(12.0, 4.0, 18.0)), 4.0, jerk, accel=2.0) < cap
    assert ch.passing_speed(_obstacles(_car(12.0, 4.0, 18.0)), 4.0, jerk, max_decel=3.0) < cap
    near_far = _obstacles(_car(30.0, -4.0, 18.0), _car(12.0, 4.0, 18.0))
    assert ch.passing_speed(near_far, 4.0, jerk) == pytest.approx(cap)
    for other in (_car(-12.0, 4.0, 18.0), _car(3.0, 4.0, 18.0), _car(12.0, 0.0, 18.0),
                  _car(12.0, 4.0, 3.0)):  # behind, alongside, in the ego's lane, slow
        assert ch.passing_speed(_obstacles(other), 4.0, jerk) == np.inf
    assert ch.passing_speed(_obstacles(_car(12.0, 8.0, 18.0)), 0.0, jerk) == np.inf  # 2 lanes
    ch(_obstacles(), 4.0, 25.0, 25.0, *_bounds(60.0), 2.5)  # the right lane closes ahead
    assert ch.passing_speed(_obstacles(_car(12.0, -4.0, 18.0)), 4.0, jerk) == np.inf
    close = ch.passing_speed(_obstacles(_car(1.0 + 4.85, 4.0, 18.0)), 4.0, jerk)
    assert close == 18.0 + c.pass_margin  # 1 m of gap: no braking fits, the margin holds
    off = _chooser(defensive_passing=False)
    off(_obstacles(), 4.0, 25.0, 25.0, lo, hi, 2.5)
    assert off.passing_speed(_obstacles(_car(12.0, 4.0, 18.0)), 4.0, jerk) == np.inf
    for bad in ({"defensive_passing": 1}, {"pass_gap": True}, {"pass_delay": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            LaneChoiceSettings(**bad)


def test_an_ego_held_to_the_passing_speed_still_overtakes():
    """Driving exactly at the cap the ego closes on a car in the next lane from 40 m back
    and gets alongside it within a minute (without ``pass_margin`` the cap would fall to the
    car's speed as the gap shrinks to ``pass_gap``, and the ego would trail it forever)."""
    ch = _chooser()
    ch(_obstacles(), 4.0, 25.0, 25.0, *_bounds(None), 2.5)
    ds, v_o, dt = 40.0, 18.0, 0.05
    for _ in range(int(60.0 / dt)):
        cap = ch.passing_speed(_obstacles(_car(ds, 4.0, v_o)), 4.0, 5.0)
        v_ego = min(25.0, cap)
        ds -= (v_ego - v_o) * dt
        if ds - 4.85 <= 0.0:
            break
    assert ds - 4.85 <= 0.0


def test_the_home_lane_is_reset_per_episode_and_validated():
    ch = _chooser(home=1)
    ch(_obstacles(), 4.0, 25.0, 25.0)
    assert ch.started
    ch.reset(home=2)
    assert (ch.home, ch.target, ch.origin, ch.refuge, ch.started) == (2, 2, 2, 2, False)
    ch.reset()
    assert ch.home == 2
    for bad in (3, -1, 1.5, True, "1"):
        with pytest.raises(ValueError, match=r"home must be a lane index in \[0, 2\]"):
            ch.reset(home=bad)


def test_the_smpc_chooses_lanes_from_the_lane_each_ngsim_episode_starts_in():
    """In a recorded scene the SMPC chooses lanes (without the traffic rules: its traffic never
    brakes for the ego), and its home lane is the lane of the vehicle the ego replaces (the
    episode's reference e_y), not one lane for the whole recording."""
    from smpc_gym.agents import SMPCAgent

    env = gym.make("smpc_gym/NGSIM_US101-v1")
    base, agent = env.unwrapped, SMPCAgent(env, p=0.9)
    assert not agent.settings.traffic and base.config.chooses_lanes()
    road = base.config.road
    homes = set()
    for seed in (10002, 10006, 10010):
        obs, _ = env.reset(seed=seed)
        agent.predict(obs)
        lane = road.lane_of(base.e_ref)
        assert agent.choosers[0].home == lane
        assert agent.inputs[0].ey_ref == pytest.approx(road.lane_center(agent.choosers[0].target))
        homes.add(lane)
    assert len(homes) == 3
    env.close()


def test_an_ego_pushed_off_its_lane_commits_to_the_lane_it_was_pushed_toward():
    """Without the traffic rules: no lane change asked for, but the ego is held 1.6 m left of
    its lane centre (keeping clear of a car beside it in its lane); after ``displaced_after`` s
    the chooser takes the left lane when it is free, and keeps the lane while a car blocks the
    left one."""
    beside = _car(0.5, -1.6, 25.0)  # in lane 1, beside the ego at e_y = 5.6
    with_rules = _chooser(displaced_after=1.5)  # the traffic rules: no such commitment
    for _ in range(100):
        assert with_rules(_obstacles(beside), 5.6, 25.0, 25.0) == 1
    ch = _chooser(displaced_after=1.5, follows_traffic=False)
    n = 0
    while ch.target == 1:
        ch(_obstacles(beside), 5.6, 25.0, 25.0)
        n += 1
        assert n * DT <= 1.5 + 2 * DT
    assert ch.target == 2 and ch.displaced == 1 and n * DT > 1.45
    blocked = _chooser(displaced_after=1.5, follows_traffic=False)
    left = _car(2.0, 2.4, 25.0)  # a car in the left lane beside the ego too
    for _ in range(100):
        assert blocked(_obstacles(beside, left), 5.6, 25.0, 25.0) == 1
    assert blocked.displaced == 0


def test_without_the_traffic_rules_the_chooser_seeks_no_speed_and_returns_home():
    """Slow leaders in the ego's and the right lane: with the traffic rules the chooser takes
    the free left lane for its speed, without them it keeps its lane. Placed in the left lane
    with a slow car ahead in the home lane, it returns home only without the rules."""
    slow = _obstacles(_car(30.0, 0.0, 15.0), _car(30.0, -4.0, 15.0))
    assert _chooser()(slow, 4.0, 25.0, 25.0) == 2
    assert _chooser(follows_traffic=False)(slow, 4.0, 25.0, 25.0) == 1
    for rules, home_at_end in ((True, False), (False, True)):
        ch = _chooser(follows_traffic=rules)
        ch.target = ch.origin = 2  # in the left lane, the home lane 1 on its right
        for _ in range(int(4.0 / DT)):
            ch(_obstacles(_car(30.0, -4.0, 15.0)), 8.0, 25.0, 25.0)
        assert (ch.target == 1) == home_at_end


def test_a_scenes_lane_choice_flag_decides_over_the_agents_traffic_rules():
    from smpc_gym.agents import SMPCAgent

    for kwargs, traffic, expected in (({}, None, True), ({"lane_choice": False}, None, False),
                                      ({"lane_choice": False}, True, False)):
        env = gym.make("smpc_gym/HighwayReplay-v1", **kwargs)
        agent = SMPCAgent(env, **({} if traffic is None else {"traffic": traffic}))
        agent.predict(env.reset(seed=0)[0])
        assert agent.settings.traffic and bool(agent.choosers) == expected
        env.close()
    env = gym.make("smpc_gym/Crosswind-v1")  # no lane choice of its own: the rules decide
    for traffic in (True, False):
        agent = SMPCAgent(env, traffic=traffic)
        agent.predict(env.reset(seed=0)[0])
        assert bool(agent.choosers) == traffic
    env.close()


def test_a_push_to_the_right_commits_right_and_is_not_aborted_back_into_the_blocked_lane():
    """Mirror of the left push, held between lanes after the commit: the change is not aborted
    back into lane 1 while the car that pushed the ego is still beside it there."""
    beside = _car(0.5, 1.6, 25.0)  # in lane 1, beside the ego at e_y = 2.4
    ch = _chooser(displaced_after=1.5, abort_after=2.0, follows_traffic=False)
    for _ in range(int(1.6 / DT)):
        ch(_obstacles(beside), 2.4, 25.0, 25.0)
    assert ch.target == 0 and ch.displaced == 1
    for _ in range(int(6.0 / DT)):  # the planner keeps it between lanes 0 and 1
        assert ch(_obstacles(beside), 2.4, 25.0, 25.0) == 0
    assert ch.aborts == 0


@pytest.mark.parametrize("kwargs, message", [
    ({"centres": np.array([8.0, 4.0, 0.0])}, "centres must increase strictly"),
    ({"follows_traffic": "False"}, "follows_traffic must be True or False"),
])
def test_the_chooser_refuses_decreasing_centres_and_a_non_bool_mode(kwargs, message):
    args = {"centres": CENTRES, "home": 1, "lane_width": 4.0, "dt": DT, **kwargs}
    with pytest.raises(ValueError, match=message):
        LaneChooser(**args)


def test_without_the_traffic_rules_the_reference_speed_stays_behind_the_target_lanes_leader():
    """following_speed: a leader ahead in the target lane caps the speed at its own plus the
    gap beyond follow_gap + follow_time_gap v, closed over follow_tau; vehicles in other lanes
    or behind do not; the lowest of several leaders counts."""
    ch = _chooser(home=1, follows_traffic=False)
    c = ch.cfg
    assert ch.following_speed(_obstacles(), 4.0) == np.inf
    lead = _car(30.0, 0.2, 10.0)  # in lane 1, 30 m ahead at 10 m/s
    room = 30.0 - 4.85 - (c.follow_gap + c.follow_time_gap * 10.0)
    assert ch.following_speed(_obstacles(lead), 4.0) == pytest.approx(10.0 + room / c.follow_tau)
    close = _car(8.0, 0.0, 6.0)  # nearer than the gap wanted: its speed
    assert ch.following_speed(_obstacles(lead, close), 4.0) == pytest.approx(6.0)
    others = _obstacles(_car(20.0, 4.0, 3.0), _car(-15.0, 0.0, 30.0), _car(20.0, -4.0, 2.0))
    assert ch.following_speed(others, 4.0) == np.inf  # next lanes and behind
    with pytest.raises(ValueError, match="follow_tau"):
        LaneChoiceSettings(follow_tau=0.0)


@pytest.mark.slow
def test_the_smpc_passes_no_recorded_leader_between_two_lanes():
    """US-101 episode of seed 10036: without a speed behind the leader in its lane the SMPC
    planned past slower traffic on a side and held the ego more than 1 m from every lane
    centre for 4.1 s; with it, no run between lanes lasts 3 s."""
    from smpc_gym.agents import SMPCAgent, rollout

    env = gym.make("smpc_gym/NGSIM_US101-v1")
    ep = rollout(env, SMPCAgent(env, p=0.9), 10036, info_keys=("collision",))
    road = env.unwrapped.config.road
    centres = np.array([road.lane_center(i) for i in range(road.n_lanes)])
    off = np.min(np.abs(ep.states[1:, 4][:, None] - centres[None]), axis=1) > 1.0
    longest = run = 0
    for b in off:
        run = run + 1 if b else 0
        longest = max(longest, run)
    assert longest * env.unwrapped.config.dt < 3.0
    assert not ep.infos["collision"].any()
    env.close()
