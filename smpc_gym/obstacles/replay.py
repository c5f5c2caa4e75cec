"""Playback of recorded highway-env traffic (non-reactive, as a log replay): identical
for every agent, so comparisons use common random numbers; needs no highway-env."""

from __future__ import annotations

import numpy as np

from .highway_scene import HighwayScene
from .recording import TrafficRecording
from .streams import ObstacleFrame, ObstacleStream


class ReplayStream(ObstacleStream):
    """Recorded highway-env traffic, played back (non-reactive).

    ``reset(rng)`` draws the episode from ``rng`` unless :meth:`select` fixed it. Past the
    recorded end the vehicles continue at their last velocity.
    """

    def __init__(self, recording: TrafficRecording, dt: float,
                 sigma_rate: float = HighwayScene.sigma_rate):
        if abs(float(recording.meta["dt"]) - dt) > 1e-12:
            raise ValueError(f"recording was made at dt = {recording.meta['dt']} s; the env "
                             f"steps at dt = {dt} s")
        self.rec = recording
        self.dt = dt
        self.max_obstacles = recording.pos.shape[2]
        self._rate = np.full(self.max_obstacles, float(sigma_rate))
        self._pos = np.zeros((self.max_obstacles, 2))
        self._vel = np.zeros((self.max_obstacles, 2))
        self.episode = 0
        self._fixed: int | None = None
        self._half = self.rec.half[0].astype(float)

    def select(self, episode: int | None) -> None:
        """Fix the episode index used by the next reset (None: draw it from the rng)."""
        if episode is not None and not 0 <= episode < self.rec.n_episodes:
            raise ValueError(f"recording episode must be in [0, {self.rec.n_episodes - 1}], "
                             f"got {episode}")
        self._fixed = episode

    def reset(self, rng: np.random.Generator) -> None:
        draw = int(rng.integers(0, self.rec.n_episodes))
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
        return ObstacleFrame(self._pos, self._vel, self._half, active, self._rate)
