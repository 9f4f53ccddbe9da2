"""Seeded random draws shared between the rows of a batch that fly the same reference.

A sweep's batch holds every preset at every reference; row i flies reference i % M. Drawing the
noise per *reference* (M streams) and repeating it over the presets gives every preset the same
sensor noise, turbulence and heading error at the same reference — a paired comparison ("common
random numbers"), and a run's noise no longer depends on which other presets share its batch.
"""

from __future__ import annotations

import numpy as np


class SharedNoise:
    def __init__(self, seed: int, n: int, streams: int | None = None):
        self.streams = n if streams is None else streams
        if self.streams <= 0 or n % self.streams:
            raise ValueError(f"{n} rows cannot share {self.streams} noise streams")
        self.reps = n // self.streams
        self.n = n
        self.rng = np.random.default_rng(seed)

    def _tile(self, a: np.ndarray) -> np.ndarray:
        return a if self.reps == 1 else np.tile(a, (1,) * (a.ndim - 1) + (self.reps,))

    def normal(self, channels: int | None = None) -> np.ndarray:
        shape = (self.streams,) if channels is None else (channels, self.streams)
        return self._tile(self.rng.standard_normal(shape))

    def exponential(self, scale: float) -> np.ndarray:
        return self._tile(self.rng.exponential(scale, self.streams))

    def sign(self) -> np.ndarray:
        return self._tile(self.rng.choice((-1.0, 1.0), self.streams))


class HeadingWander:
    """A slow random heading error per row: a first-order Gauss-Markov process with standard
    deviation ``sigma_rad`` and correlation time ``time_s`` (zero when ``sigma_rad`` is 0), advanced
    by ``update(dt)``; the plants turn it into a held-off yaw or a weathervaning yaw moment."""

    def __init__(self, sigma_rad: float, time_s: float, noise: SharedNoise):
        self.sigma = sigma_rad
        self.time_s = time_s
        self.noise = noise
        self.value = np.zeros(noise.n)

    def update(self, dt: float) -> np.ndarray:
        if self.sigma > 0.0:
            a = np.exp(-dt / self.time_s)
            self.value = a * self.value + self.sigma * np.sqrt(1.0 - a * a) * self.noise.normal()
        return self.value
