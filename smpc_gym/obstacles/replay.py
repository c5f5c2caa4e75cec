"""Playback of recorded highway-env traffic (non-reactive, as a log replay): identical
for every agent, so comparisons use common random numbers; needs no highway-env."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .highway_scene import HighwayScene
from .recording import TrafficRecording
from .streams import ObstacleFrame, ObstacleStream

SCENE_SPLITS = ("all", "train", "heldout")
"""Named subsets of a recording's episodes: ``heldout`` is the last fifth (at least one),
``train`` the rest (recordings of 2 episodes or more). The RL baselines on HighwayReplay-v0
train on ``train`` (preset ``HighwayReplay_train``); the shift suite evaluates on ``heldout``."""


def split_episodes(n_episodes: int, episodes: str | Sequence[int] = "all") -> np.ndarray:
    """The recording episodes (indices in ``[0, n_episodes)``) a replay env plays.

    ``episodes``: one of :data:`SCENE_SPLITS` or an explicit list of distinct episode indices
    (played in the given order: seed k plays ``episodes[k mod len(episodes)]``).
    """
    allowed = (f"one of {SCENE_SPLITS} or a list of distinct episode indices in "
               f"[0, {n_episodes - 1}]")
    if isinstance(episodes, str):
        if episodes not in SCENE_SPLITS:
            raise ValueError(f"episodes must be {allowed}, got {episodes!r}")
        if episodes == "all":
            return np.arange(n_episodes)
        if n_episodes < 2:
            raise ValueError(f"episodes={episodes!r} needs a recording of at least 2 episodes "
                             f"(train and held-out must not overlap); this one has "
                             f"{n_episodes}: use 'all' or a list of indices")
        cut = n_episodes - max(1, n_episodes // 5)
        return np.arange(cut) if episodes == "train" else np.arange(cut, n_episodes)
    try:
        values = list(episodes)
    except TypeError:
        raise ValueError(f"episodes must be {allowed}, got {episodes!r}") from None
    bad = [v for v in values if isinstance(v, bool) or not isinstance(v, int | np.integer)
           or not 0 <= v < n_episodes]
    if not values or bad:
        raise ValueError(f"episodes must be {allowed}, got {values!r}"
                         + (f" (not allowed: {bad!r})" if bad else " (empty)"))
    repeated = sorted({int(v) for v in values if values.count(v) > 1})
    if repeated:
        raise ValueError(f"episodes must be {allowed}; repeated: {repeated}")
    return np.asarray(values, dtype=int)


class ReplayStream(ObstacleStream):
    """Recorded highway-env traffic, played back (non-reactive).

    ``reset(rng)`` draws the episode (among ``episodes``, see :func:`split_episodes`) from
    ``rng`` unless :meth:`select` fixed it (the env fixes it from the reset seed:
    :meth:`episode_for_seed`). Past the recorded end the
    vehicles continue at their last velocity. Recordings with ``ego_start`` (imported
    CommonRoad traffic) also give the ego's start per episode (:meth:`episode_start`).
    """

    def __init__(self, recording: TrafficRecording, dt: float,
                 sigma_rate: float = HighwayScene.sigma_rate, end_with_recording: bool = False,
                 episodes: str | Sequence[int] = "all"):
        if abs(float(recording.meta["dt"]) - dt) > 1e-12:
            raise ValueError(f"recording was made at dt = {recording.meta['dt']} s; the env "
                             f"steps at dt = {dt} s")
        self.rec = recording
        self.dt = dt
        self.episodes = split_episodes(recording.n_episodes, episodes)
        """Indices of the recording episodes this stream plays (seeds and draws map to them)."""
        self.end_with_recording = bool(end_with_recording)
        """True: the episode ends (truncation) at its recorded end (:attr:`horizon`)."""
        self.max_obstacles = recording.pos.shape[2]
        self._rate = np.full(self.max_obstacles, float(sigma_rate))
        self._pos = np.zeros((self.max_obstacles, 2))
        self._vel = np.zeros((self.max_obstacles, 2))
        self._head = np.zeros(self.max_obstacles)
        self.episode = 0
        self._fixed: int | None = None
        self._half = self.rec.half[0].astype(float)

    def episode_for_seed(self, seed: int) -> int:
        """The episode a reset with ``seed`` plays: ``episodes[seed mod N]`` (N episodes in
        the split), so any N consecutive seeds (the evaluation seeds 10000.. among them) play
        N distinct episodes."""
        return int(self.episodes[int(seed) % self.episodes.size])

    @property
    def horizon(self) -> float | None:
        """End of the current episode's recording (s) if ``end_with_recording``, else None."""
        if not self.end_with_recording:
            return None
        return float(self.rec.n_steps[self.episode]) * self.dt

    def episode_start(self) -> np.ndarray | None:
        """(s, e_y, speed, reference speed) of the ego in the current episode, or None."""
        es = self.rec.ego_start
        return None if es is None else np.asarray(es[self.episode], float)

    def select(self, episode: int | None) -> None:
        """Fix the episode index used by the next reset (None: draw it from the rng). Any
        recorded episode may be picked, also one outside :attr:`episodes`."""
        if episode is not None and not 0 <= episode < self.rec.n_episodes:
            raise ValueError(f"recording episode must be in [0, {self.rec.n_episodes - 1}], "
                             f"got {episode}")
        self._fixed = episode

    def reset(self, rng: np.random.Generator) -> None:
        draw = int(self.episodes[rng.integers(0, self.episodes.size)])
        self.episode = draw if self._fixed is None else self._fixed
        self._fixed = None
        self._half = self.rec.half[self.episode].astype(float)

    def frame(self, t: float) -> ObstacleFrame:
        e = self.episode
        k = int(round(t / self.dt))
        last = int(self.rec.n_steps[e])
        if k <= last:
            self._pos[:] = self.rec.pos[e, k]
            self._vel[:] = self.rec.vel[e, k]
            active = self.rec.active[e, k]
        else:
            self._vel[:] = self.rec.vel[e, last]
            self._pos[:] = self.rec.pos[e, last] + (k - last) * self.dt * self._vel
            active = self.rec.active[e, last]
        head = None
        if self.rec.heading is not None:
            self._head[:] = self.rec.heading[e, min(k, last)]
            head = self._head
        return ObstacleFrame(self._pos, self._vel, self._half, active, self._rate, head)
