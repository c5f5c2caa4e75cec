"""Merge and lane-drop scenes (live and replayed): their geometry in the observation's road
bounds, judged against highway-env's own lane network, and merging vehicles in view."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import smpc_gym  # noqa: F401 - registers the envs
from smpc_gym.envs.layout import ROAD0, obstacle_slots
from smpc_gym.obstacles.highway_ramps import RampScene

pytest.importorskip("highway_env")

LIVE = {"merge": "smpc_gym/HighwayMerge-v0", "lane_drop": "smpc_gym/HighwayLaneDrop-v0"}
REPLAY = {"merge": "smpc_gym/HighwayMergeReplay-v0",
          "lane_drop": "smpc_gym/HighwayLaneDropReplay-v0"}


def _right_edge_truth(env, kind: str, x: float) -> float:
    """highway-env y of the road's right edge at network x, from its lanes: the rightmost
    lane whose longitudinal extent holds x and that is not behind a solid barrier (the
    merge-v0 ramp before its merge lane)."""
    net = env.unwrapped.stream.road.network
    if kind == "merge":
        merge = net.get_lane(("b", "c", 2))
        lanes = [merge, net.get_lane(("a", "b", 1))]
    else:
        lanes = [net.get_lane(("a", "b", 2)), net.get_lane(("b", "c", 1))]
    ys = [ln.start[1] + 0.5 * ln.width for ln in lanes if ln.start[0] <= x < ln.end[0]]
    return max(ys) if ys else lanes[-1].start[1] + 0.5 * lanes[-1].width


@pytest.mark.parametrize("kind", sorted(LIVE))
def test_road_bounds_follow_highway_envs_lanes(kind):
    """Along the episode, the observed lower e_y bound is the right edge of highway-env's
    lanes at the ego's x (frame e_y = y_ref - y) plus the ego's half width and the margin;
    it changes where the merge lane opens and where the ending lane's barrier is. Over the
    taper before the barrier it lies between the two edges, rising toward the barrier."""
    env = gym.make(LIVE[kind])
    obs, info = env.reset(seed=3)
    cfg = env.unwrapped.config
    d = 0.5 * cfg.params.width + cfg.road.margin
    x0, y_ref = env.unwrapped.stream.origin
    scene = env.unwrapped.stream.scene
    end = scene.lane_end()
    seen, checked, in_taper = set(), 0, []
    for _ in range(260):  # 13 s at 25 m/s: past the merge lane / the drop
        obs, _, te, tr, info = env.step(np.array([0.0, 0.0]))
        s = float(info["state"][5])
        truth = y_ref - _right_edge_truth(env, kind, x0 + s) + d
        if end - scene.taper < s < end:
            in_taper.append((s, float(obs[ROAD0]), truth))
        elif min(abs(s - k) for k in cfg.road.edges_s) > 0.6:  # off the half-metre step
            assert obs[ROAD0] == pytest.approx(truth, abs=1e-4), s
            checked += 1
        seen.add(round(float(obs[ROAD0]), 2))
        if te:
            break
    assert len(seen) >= 2 and checked > 100  # the geometry changed along the way
    lanes_open = [b for _, b, tr in in_taper if b >= tr - 1e-4 and b <= tr + 4.0 + 1e-4]
    assert len(in_taper) > 20 and len(lanes_open) == len(in_taper)
    assert np.all(np.diff([b for _, b, _ in in_taper]) >= 0)
    env.close()


def test_merging_vehicle_is_observed_before_it_enters_the_egos_lane():
    """A ramp vehicle of the live merge scene is in an observation slot (at its true place,
    within the detection noise) while still right of the ego's lane, before it enters it."""
    env = gym.make(LIVE["merge"])
    found = False
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        stream = env.unwrapped.stream
        ramp = [v for v in stream.road.vehicles if v.lane_index[:2] == ("j", "k")]
        assert ramp
        seen_before = {id(v): False for v in ramp}
        for _ in range(300):
            obs, _, te, _, info = env.step(np.array([0.0, -0.15]))  # let them in ahead
            st = info["state"]
            slots = obstacle_slots(obs)
            x0, y_ref = stream.origin
            for v in ramp:
                e_y = y_ref - v.position[1]
                s = v.position[0] - x0
                if abs(e_y - 4.0) < 2.0:  # in the ego's lane (our lane 1, centre 4 m)
                    if seen_before[id(v)]:
                        found = True
                    continue
                for o in slots:
                    if o[0] > 0.5 and abs(st[5] + o[1] - s) < 2.0 and abs(
                            st[4] + o[2] - e_y) < 1.0 and e_y < 2.0:
                        seen_before[id(v)] = True
            if te or found:
                break
        if found:
            break
    env.close()
    assert found


@pytest.mark.parametrize("kind", sorted(REPLAY))
def test_ramp_replay_is_deterministic_and_has_50_scenes(kind):
    env = gym.make(REPLAY[kind])
    rec = env.unwrapped.stream.rec
    assert rec.n_episodes >= 50 and len(set(rec.seeds.tolist())) == rec.n_episodes
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=10003)
        seq = [obs]
        for _ in range(100):
            obs, *_ = env.step(np.array([0.0, 0.0]))
            seq.append(obs)
        runs.append(np.array(seq))
    assert np.array_equal(runs[0], runs[1])
    env.close()


def test_lane_drop_vehicles_leave_the_dropped_lane():
    """In the recorded lane drop, no vehicle is in the dropped lane (e_y < 2) past the drop:
    highway-env's IDM stops them at its barrier and MOBIL moves them over."""
    env = gym.make(REPLAY["lane_drop"])
    rec = env.unwrapped.stream.rec
    drop_s = RampScene.from_options(rec.meta["scene"]).lane_end()  # the barrier
    pos, act = rec.pos, rec.active
    beyond = act & (pos[..., 0] > drop_s + 2.0)
    assert beyond.any()
    assert (pos[..., 1][beyond] > 1.0).all()
    # and some did change over from the dropped lane
    before = act & (pos[..., 0] < drop_s - 50.0) & (pos[..., 1] < 1.0)
    assert before.any()
    env.close()


@pytest.mark.parametrize("kind", sorted(REPLAY))
def test_ramp_replay_takes_the_episode_splits_of_highway_replay(kind):
    env = gym.make(REPLAY[kind], episodes=[4, 1])  # an explicit list plays in its order
    assert [(env.reset(seed=k), env.unwrapped.stream.episode)[1] for k in range(4)] == [4, 1, 4, 1]
    n = env.unwrapped.stream.rec.n_episodes
    held = gym.make(REPLAY[kind], episodes="heldout").unwrapped.stream.episodes
    assert held.tolist() == list(range(n - n // 5, n))
    with pytest.raises(ValueError, match="episodes must be one of"):
        gym.make(REPLAY[kind], episodes="test")
