"""Seeded random draws shared between the rows of a batch that fly the same reference.

A sweep's batch holds every preset at every reference; row i flies reference i % M. Drawing the
noise per *reference* (M streams) and repeating it over the presets gives every preset the same
sensor noise, turbulence and heading error at the same reference — a paired comparison ("common
random numbers"), and a run's noise no longer depends on which other presets share its batch.

Each stream is its own generator, keyed on the seed and the reference's *global* index (``first``
+ its place in the batch): a batch that flies references 7..13 of a sweep draws for reference 9
exactly what the whole sweep's batch draws for it, so a sweep split into chunks of references
(``sitl.runner``) flies every run as the unsplit one does. Normal draws come from a per-stream
block refilled every ``BLOCK`` values (one generator call per stream and block, not per tick);
the rare per-stream events (a gust starting) draw from a second generator per stream, so how many
events the other streams have does not shift a stream's values.
"""

from __future__ import annotations

import numpy as np

BLOCK = 512          # normal values drawn per stream at a time


def _generator(*key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(k) for k in key])))


class SharedNoise:
    def __init__(self, seed: int, n: int, streams: int | None = None, first: int = 0):
        """``n`` rows sharing ``streams`` streams (row i draws stream i % streams), whose global
        indices start at ``first``."""
        self.streams = n if streams is None else streams
        if self.streams <= 0 or n % self.streams:
            raise ValueError(f"{n} rows cannot share {self.streams} noise streams")
        if first < 0:
            raise ValueError(f"the first noise stream's index must be >= 0, got {first}")
        self.reps = n // self.streams
        self.n = n
        self.seed = int(seed)
        self.keys = range(first, first + self.streams)
        self._normal_gens: list[np.random.Generator] | None = None
        self._event_gens: list[np.random.Generator] | None = None
        self._buf = np.zeros((0, self.streams))
        self._pos = 0

    def tile(self, a: np.ndarray) -> np.ndarray:
        """A per-stream array (..., streams) repeated over the rows (..., n)."""
        return a if self.reps == 1 else np.tile(a, (1,) * (a.ndim - 1) + (self.reps,))

    def _refill(self, need: int) -> None:
        if self._normal_gens is None:
            self._normal_gens = [_generator(self.seed, k) for k in self.keys]
        size = max(BLOCK, need)
        fresh = np.empty((size, self.streams))
        for j, g in enumerate(self._normal_gens):
            fresh[:, j] = g.standard_normal(size)
        self._buf = np.concatenate([self._buf[self._pos:], fresh])
        self._pos = 0

    def normal(self, channels: int | None = None) -> np.ndarray:
        """Standard normal draws, (n,) or (channels, n)."""
        return self.tile(self.normal_streams(channels))

    def normal_streams(self, channels: int | None = None) -> np.ndarray:
        """``normal``'s draws once per stream, (streams,) or (channels, streams): row i's is stream i % streams."""
        c = 1 if channels is None else channels
        if self._pos + c > self._buf.shape[0]:
            self._refill(c)
        out = self._buf[self._pos:self._pos + c]
        self._pos += c
        return out[0] if channels is None else out

    def _events(self) -> list[np.random.Generator]:
        if self._event_gens is None:
            self._event_gens = [_generator(self.seed, k, 1) for k in self.keys]
        return self._event_gens

    def exponential(self, scale: float, streams: np.ndarray) -> np.ndarray:
        """One exponential draw for each of the given streams (indices into this batch's streams)."""
        gens = self._events()
        return np.array([gens[j].exponential(scale) for j in streams], dtype=float)

    def sign(self, streams: np.ndarray) -> np.ndarray:
        """One random sign (+-1) for each of the given streams."""
        gens = self._events()
        return np.array([1.0 if gens[j].random() < 0.5 else -1.0 for j in streams])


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
