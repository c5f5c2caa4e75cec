"""Detection tracking (agents/tracking.py): the fused estimate's error is what its std says,
the jitter no longer moves it from step to step, and the SMPC falls back below p less."""

import numpy as np
import pytest

import smpc_gym
from smpc_gym.agents import SMPCAgent
from smpc_gym.agents.tracking import DetectionTracker, TrackingSettings
from smpc_gym.envs.layout import K_OBSTACLES, OBSTACLE_FIELDS, obstacle_slots

OFFSET, JITTER, DT = (0.5, 0.15), (0.3, 0.1), 0.05


def _slots(ds, dey, vs, vey=0.0):
    slots = np.zeros((K_OBSTACLES, OBSTACLE_FIELDS))
    slots[0, :5] = 1.0, ds, dey, vs, vey
    slots[0, 7:9] = np.hypot(OFFSET, JITTER)
    return slots


def _episode(rng, steps, v_ego=20.0, v_obs=12.0, vey_obs=0.3):
    """A moving obstacle detected with a per-episode offset and per-step jitter; the ego at
    constant speed on a straight road. Returns the tracker's errors and stds, per step."""
    tr = DetectionTracker(OFFSET, JITTER, DT)
    off = rng.standard_normal(2) * OFFSET
    s_ego, s_obs, ey_obs = 0.0, 60.0, 1.0
    x0 = np.array([v_ego, 0.0, 0.0, 0.0, 0.0, 0.0])
    err, std = [], []
    for _ in range(steps):
        det = np.array([s_obs, ey_obs]) + off + rng.standard_normal(2) * JITTER
        out = tr(_slots(det[0] - s_ego, det[1], v_obs, vey_obs), x0, 0.0)
        err.append([out[0, 1] + s_ego - s_obs, out[0, 2] - ey_obs])
        std.append(out[0, 7:9])
        s_ego += v_ego * DT
        s_obs += v_obs * DT
        ey_obs += vey_obs * DT
    return np.array(err), np.array(std)


def test_the_fused_error_has_the_std_the_slot_reports():
    rng = np.random.default_rng(0)
    runs = [_episode(rng, 60) for _ in range(1000)]
    err = np.array([e for e, _ in runs])  # (episodes, steps, 2)
    std = runs[0][1]  # the same in every episode (a function of the step count)
    z = err / std[None]
    # every step of the track: the error's spread over episodes is the reported std
    ratio = z.std(axis=0)
    assert np.all((ratio > 0.9) & (ratio < 1.1)), ratio.min(axis=0)
    assert np.all(np.abs(z.mean(axis=0)) < 0.1)
    # and the std shrinks from the raw detection's toward the offset's as jitter averages out
    raw = np.hypot(OFFSET, JITTER)
    assert np.allclose(std[0], raw)
    assert np.all(std[-1] < raw) and np.all(std[-1] > OFFSET)


def test_the_jitter_no_longer_moves_the_estimate():
    err, _ = _episode(np.random.default_rng(1), 200)
    jump = np.diff(err[50:], axis=0).std(axis=0)
    assert np.all(jump < 0.5 * np.sqrt(2) * np.array(JITTER)), jump  # raw: sqrt(2) jitter


def test_tracks_follow_their_obstacle_and_start_or_end_with_it():
    tr = DetectionTracker((0.0, 0.0), (0.0, 0.0), DT)
    x0 = np.zeros(6)
    two = np.zeros((K_OBSTACLES, OBSTACLE_FIELDS))
    two[0, :3], two[1, :3] = (1, 10.0, 0.0), (1, 30.0, 3.5)
    tr(two, x0, 0.0)
    swapped = two[[1, 0]]  # the slots' order changed (nearest first), not the obstacles
    out = tr(swapped, x0, 0.0)
    assert np.allclose(out[:2, 1:3], swapped[:2, 1:3])
    far = two.copy()
    far[0, 1] = 50.0  # beyond the gate of every track: a new one, taken as detected
    out = tr(far, x0, 0.0)
    assert out[0, 1] == 50.0


def test_bad_tracking_settings_are_refused():
    with pytest.raises(ValueError, match="alpha_min"):
        TrackingSettings(alpha_min=0.0)
    with pytest.raises(ValueError, match="gate"):
        TrackingSettings(gate=-1.0)
    with pytest.raises(ValueError, match="offset_std and jitter_std"):
        DetectionTracker((0.1,), (0.1, 0.1), DT)
    env = smpc_gym.make("StaticObstacle")
    with pytest.raises(ValueError, match="tracking option"):
        SMPCAgent(env, tracking={"alpha": 0.3})


@pytest.mark.slow
def test_tracking_removes_most_fallbacks_below_p_on_static_obstacle():
    # the plans fall back below p at obstacle rows of the first horizon steps, from the
    # detections' per-step jitter (docs/fallback.md); tracked, far fewer episodes do
    def episodes_below_p(tracking):
        count = 0
        for seed in range(96000, 96006):
            env = smpc_gym.make("StaticObstacle")
            agent = SMPCAgent(env, p=0.9, tracking=tracking)
            obs, _ = env.reset(seed=seed)
            done, below = False, False
            while not done:
                action, _ = agent.predict(obs)
                below |= agent.last_plan.status in ("lower_p", "brake")
                obs, _, term, trunc, _ = env.step(action)
                done = term or trunc
            count += below
        return count

    assert episodes_below_p(False) >= 3
    assert episodes_below_p(True) <= 1


def test_in_the_env_the_tracked_error_has_the_reported_std():
    # against the env's true obstacle positions (info["obstacles"]), over many episodes: the
    # per-episode offset is one draw per episode and obstacle, so only many episodes tell
    env = smpc_gym.make("StaticObstacle")
    cfg = env.unwrapped.config
    det = cfg.detection
    z = []
    for seed in range(600):
        tr = DetectionTracker((det.offset_std_s, det.offset_std_ey),
                              (det.jitter_std_s, det.jitter_std_ey), cfg.dt)
        obs, info = env.reset(seed=seed)
        for _ in range(60):  # straight on, well before the obstacle
            slots = tr(obstacle_slots(obs.astype(float)), obs[:6].astype(float), 0.0)
            s_ego, ey = env.unwrapped.state[5], float(obs[4])
            truth = info["obstacles"]
            for sl in slots[slots[:, 0] > 0.5]:
                j = np.argmin(np.hypot(truth[:, 0] - sl[1] - s_ego, truth[:, 1] - sl[2] - ey))
                z.append([(sl[1] + s_ego - truth[j, 0]) / sl[7],
                          (sl[2] + ey - truth[j, 1]) / sl[8]])
            obs, _, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
            if term or trunc:
                break
    z = np.array(z)
    assert len(z) > 20000
    assert np.all((z.std(axis=0) > 0.85) & (z.std(axis=0) < 1.15)), z.std(axis=0)
