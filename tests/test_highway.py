"""highway-env traffic: frames, live co-simulation, recording and replay, the SMPC in traffic."""

import json
import subprocess
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import smpc_gym  # noqa: F401
from smpc_gym.envs.highway import default_recording_path, make_highway_replay_env
from smpc_gym.obstacles.highway import (
    HighwayScene,
    TrafficRecording,
    from_highway,
    record_traffic,
    to_highway,
)

LIVE = "smpc_gym/HighwayTraffic-v0"
REPLAY = "smpc_gym/HighwayReplay-v0"


def test_frame_round_trip_and_directions():
    rng = np.random.default_rng(0)
    s, ey, psi = rng.uniform(0, 500, 50), rng.uniform(-4, 8, 50), rng.uniform(-0.3, 0.3, 50)
    x, y, h = to_highway(s, ey, psi, x0=37.0, y_ref=8.0)
    s2, ey2, psi2 = from_highway(x, y, h, x0=37.0, y_ref=8.0)
    np.testing.assert_allclose(np.c_[s2, ey2, psi2], np.c_[s, ey, psi], atol=1e-12)
    # left of the reference (e_y > 0) is toward highway-env's lane 0, i.e. smaller y
    assert to_highway(0.0, 4.0, 0.0, 0.0, 8.0)[1] == 4.0
    # a left heading (e_psi > 0) is a negative highway-env heading (its y points down)
    assert to_highway(0.0, 0.0, 0.1, 0.0, 8.0)[2] < 0


def test_live_ego_pose_round_trip_through_highway_env():
    pytest.importorskip("highway_env")
    env = gym.make(LIVE)
    env.reset(seed=3)
    stream = env.unwrapped.stream
    for k in range(30):
        _, _, te, _, _ = env.step(np.array([0.04 * np.sin(k / 5), 0.2], np.float32))
        assert not te
    st = env.unwrapped.state
    stream.write_ego(st)
    ego = stream.ego_vehicle
    s, ey, psi = from_highway(ego.position[0], ego.position[1], ego.heading,
                              stream._sim.x0, stream._sim.y_ref)
    np.testing.assert_allclose([s, ey, psi], [st[5], st[4], st[3]], atol=1e-9)
    assert ego.speed == pytest.approx(np.hypot(st[0], st[1]))
    env.close()


def test_live_obstacles_equal_highway_vehicles_and_traffic_reacts():
    pytest.importorskip("highway_env")
    env = gym.make(LIVE)
    env.reset(seed=1)
    stream = env.unwrapped.stream
    for _ in range(40):
        env.step(np.zeros(2, np.float32))
    fr = env.unwrapped._frame
    sim = stream._sim
    others = sim.others()
    assert fr.active.sum() == len(others) == HighwayScene().vehicles_count
    for v in others:
        s, ey, _ = from_highway(v.position[0], v.position[1], 0.0, sim.x0, sim.y_ref)
        slot = stream._slots[id(v)]
        np.testing.assert_allclose(fr.pos[slot], [s, ey], atol=1e-9)
        np.testing.assert_allclose(fr.vel[slot], [v.velocity[0], -v.velocity[1]], atol=1e-9)
        np.testing.assert_allclose(fr.half[slot], [v.LENGTH / 2, v.WIDTH / 2])
    # the ego's speed as written is what highway-env's IDM vehicles see
    assert stream.ego_vehicle.speed == pytest.approx(np.hypot(*env.unwrapped.state[:2]))


def _episode(env_id, seed, n=60, **kw):
    env = gym.make(env_id, **kw)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(7)
    rows = [obs]
    for _ in range(n):
        obs, r, te, tr, info = env.step(rng.uniform(-0.3, 0.3, 2).astype(np.float32))
        rows.append(np.r_[obs, r, info["clearance"]])
        if te or tr:
            break
    env.close()
    return np.concatenate(rows)


@pytest.mark.parametrize("env_id", [LIVE, REPLAY])
def test_same_seed_same_episode(env_id):
    if env_id == LIVE:
        pytest.importorskip("highway_env")
    a, b = _episode(env_id, 5), _episode(env_id, 5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _episode(env_id, 6))


@pytest.mark.parametrize("env_id", [LIVE, REPLAY])
def test_check_env(env_id):
    if env_id == LIVE:
        pytest.importorskip("highway_env")
    env = gym.make(env_id)
    check_env(env.unwrapped)
    env.close()


def test_collision_agrees_with_highway_env_crash_flag():
    """Full throttle straight ahead until our clearance says collision: highway-env's own
    rectangle check must agree (our inflated ellipse lies inside the rectangles' Minkowski
    sum, so ours never fires without theirs)."""
    pytest.importorskip("highway_env")
    hits = 0
    for seed in range(6):
        env = gym.make(LIVE, traffic={"vehicles_density": 2.0})
        env.reset(seed=seed)
        stream = env.unwrapped.stream
        for _ in range(800):
            _, _, te, _, info = env.step(np.array([0.0, 1.0], np.float32))
            if te:
                break
        if info["reason"] == "collision":
            hits += 1
            stream.write_ego(env.unwrapped.state)
            ego = stream.ego_vehicle
            for v in stream._sim.others():
                ego.handle_collisions(v, 0.0)
            assert stream.ego_crashed, f"seed {seed}: our collision, highway-env sees none"
        env.close()
    assert hits >= 2


def test_recording_roundtrip_and_exact_replay(tmp_path):
    pytest.importorskip("highway_env")
    rec = record_traffic(HighwayScene(vehicles_count=8), [11, 12], duration=3.0)
    path = rec.save(tmp_path / "r.npz")
    back = TrafficRecording.load(path)  # stored to 1 mm and 1 mm/s (format 2)
    for k in ("pos", "vel"):
        assert np.abs(getattr(back, k) - getattr(rec, k)).max() <= 0.5e-3 + 1e-5
    np.testing.assert_array_equal(back.active, rec.active)
    env = make_highway_replay_env(path)
    for e in range(2):
        env.reset(seed=0, options={"episode": e})
        np.testing.assert_array_equal(env._frame.pos, back.pos[e, 0].astype(float))
        for k in range(1, 60):
            env.step(np.zeros(2, np.float32))
            np.testing.assert_array_equal(env._frame.pos, back.pos[e, k].astype(float))
            np.testing.assert_array_equal(env._frame.vel, back.vel[e, k].astype(float))
    # the recorded traffic is highway-env's: vehicles move at highway speeds, mostly in lanes
    v = rec.vel[..., 0][rec.active]
    assert 15 < np.median(v) < 35


def test_format_1_recordings_are_still_read(tmp_path):
    """A version-1 file (float32 arrays, no optional ones) loads as it was written."""
    rng = np.random.default_rng(0)
    n, t1, m = 2, 11, 3
    arrays = {"pos": rng.normal(size=(n, t1, m, 2)).astype(np.float32),
              "vel": rng.normal(size=(n, t1, m, 2)).astype(np.float32),
              "half": np.full((n, m, 2), 1.0, np.float32), "active": np.ones((n, t1, m), bool)}
    meta = {"dt": 0.05, "n_lanes": 3, "lane_width": 4.0, "reference_lane": 0, "ego_lane": 1}
    np.savez_compressed(tmp_path / "v1.npz", format_version=np.int64(1),
                        meta=np.array(json.dumps(meta)), seeds=np.arange(n),
                        n_steps=np.full(n, t1 - 1), **arrays)
    rec = TrafficRecording.load(tmp_path / "v1.npz")
    for k, a in arrays.items():
        np.testing.assert_array_equal(getattr(rec, k), a)
    assert rec.heading is None and rec.ego_start is None


def test_shipped_recording_works_without_highway_env():
    code = ("import sys; sys.modules['highway_env'] = None\n"
            "import gymnasium as gym, numpy as np, smpc_gym\n"
            "env = gym.make('smpc_gym/HighwayReplay-v0'); env.reset(seed=0)\n"
            "for _ in range(50): env.step(np.zeros(2, np.float32))\n"
            "print('ok', env.unwrapped.stream.rec.n_episodes)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")


def test_bad_input_is_refused_with_names(tmp_path):
    with pytest.raises(ValueError, match="unknown traffic option.*'lanes'"):
        HighwayScene.from_options({"lanes": 3})
    with pytest.raises(ValueError, match="vehicles_count"):
        HighwayScene(vehicles_count=-1)
    good = default_recording_path()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match="trunc.npz.*corrupt or truncated"):
        TrafficRecording.load(trunc)
    pickled = tmp_path / "pickled.npz"  # an .npy with pickled data, not an archive
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    (tmp_path / "pickled.npz.npy").rename(pickled)
    with pytest.raises(ValueError, match="pickled.npz is not an .npz archive"):
        TrafficRecording.load(pickled)
    rec = TrafficRecording.load(good)
    old = tmp_path / "old.npz"
    rec.save(old)
    with zipfile.ZipFile(old) as z:
        parts = {n: z.read(n) for n in z.namelist()}
    np.save(tmp_path / "v.npy", np.int64(99))
    parts["format_version.npy"] = (tmp_path / "v.npy").read_bytes()
    with zipfile.ZipFile(old, "w") as z:
        for n, b in parts.items():
            z.writestr(n, b)
    with pytest.raises(ValueError, match=r"format version 99.*reads versions \(1, 2\)"):
        TrafficRecording.load(old)
    with pytest.raises(ValueError, match="recording episode must be in"):
        gym.make(REPLAY).reset(seed=0, options={"episode": 10_000})
    with pytest.raises(ValueError, match="lanes"):
        make_highway_replay_env(road={"n_lanes": 2, "lane_width": 4.0})


def test_smpc_drives_replay_without_an_at_fault_collision():
    """Thesis planner in recorded highway-env traffic (3 lanes, 20 vehicles around the ego,
    gusty crosswind): 40 s per episode on fixed episodes, no collision it causes, no road
    departure. The replay's followers do not react: one that followed the recording's
    stand-in may rear-end the SMPC after an overtaking (not at fault; episodes 0 and 1)."""
    from smpc_gym.agents import SMPCAgent

    env = gym.make(REPLAY)
    agent = SMPCAgent(env)
    for e in range(3):
        obs, _ = env.reset(seed=e, options={"episode": e})
        agent.reset()
        steps, min_clear = 0, np.inf
        while True:
            a, _ = agent.predict(obs)
            obs, _, te, tr, info = env.step(a)
            steps += 1
            min_clear = min(min_clear, info["clearance"])
            if te or tr:
                break
        assert not info["collision_at_fault"], f"episode {e}: at fault after {steps} steps"
        if info["reason"] != "":
            assert info["reason"] == "collision", (e, info["reason"], steps)
        else:
            assert steps == 800 and min_clear > 0


def test_smpc_drives_live_traffic_without_collision():
    """Reactive highway-env traffic, including MOBIL vehicles that cut in during the ego's own
    lane change (seeds 1 and 2 went off road before the follow gap was made recoverable and
    the braking fallback steered by lane keeping)."""
    pytest.importorskip("highway_env")
    from smpc_gym.agents import SMPCAgent

    env = gym.make(LIVE)
    agent = SMPCAgent(env)
    for seed in (1, 2):
        obs, _ = env.reset(seed=seed)
        agent.reset()
        steps = 0
        while True:
            a, _ = agent.predict(obs)
            obs, _, te, tr, info = env.step(a)
            steps += 1
            if te or tr:
                break
        assert info["reason"] == "" and steps == 800, (seed, info["reason"], steps)
    env.close()


def test_unknown_lane_choice_option_is_refused_by_name():
    from smpc_gym.agents import SMPCAgent

    with pytest.raises(ValueError, match="unknown lane_choice option.*'gap'.*allowed"):
        SMPCAgent(gym.make(REPLAY), lane_choice={"gap": 3.0})


def test_train_and_heldout_scenes_partition_the_recording_and_seeds_cover_each_split():
    n = TrafficRecording.load(default_recording_path()).n_episodes
    played = {}
    for split in ("train", "heldout", "all"):
        env = gym.make(REPLAY, episodes=split)
        k = env.unwrapped.stream.episodes.size
        # any k consecutive seeds play each scene of the split once (the evaluation seeds)
        played[split] = [(env.reset(seed=10000 + i), env.unwrapped.stream.episode)[1]
                         for i in range(k)]
        assert sorted(played[split]) == sorted(set(played[split]))
        # seedless resets draw inside the split too
        env.reset()
        draws = {(env.reset(), env.unwrapped.stream.episode)[1] for _ in range(30)}
        assert draws <= set(played[split])
    assert not set(played["train"]) & set(played["heldout"])
    assert sorted(played["train"] + played["heldout"]) == list(range(n)) == sorted(played["all"])
    assert len(played["heldout"]) == n // 5
    with pytest.raises(ValueError, match=r"episodes must be one of \('all', 'train', "
                                         r"'heldout'\).*'test'"):
        gym.make(REPLAY, episodes="test")
    with pytest.raises(ValueError, match=rf"indices in \[0, {n - 1}\].*not allowed: \[{n}\]"):
        gym.make(REPLAY, episodes=[3, n])
    env = gym.make(REPLAY, episodes=[5, 2])  # an explicit list plays in its order
    assert [(env.reset(seed=k), env.unwrapped.stream.episode)[1] for k in range(4)] == [5, 2, 5, 2]


def test_split_sizes_for_small_recordings_and_refused_index_lists():
    from smpc_gym.obstacles.replay import split_episodes

    for n in range(2, 12):
        train, held = split_episodes(n, "train"), split_episodes(n, "heldout")
        assert held.size == max(1, n // 5) and train.size + held.size == n
        assert train.max() < held.min()  # the held-out scenes come last, no overlap
    assert split_episodes(1, "all").tolist() == [0]
    with pytest.raises(ValueError, match="at least 2 episodes.*has 1"):
        split_episodes(1, "heldout")
    for bad, says in (([1.7], r"not allowed: \[1.7\]"), ([True], "not allowed: \\[True"),
                      (3, "got 3"), ([], "empty"), ([1, 1, 2], r"repeated: \[1\]")):
        with pytest.raises(ValueError, match=says):
            split_episodes(10, bad)
