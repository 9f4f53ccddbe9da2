"""Seeded turbulence and discrete gusts on top of a steady field, one realisation per aircraft.

Turbulence: per aircraft and NED axis a first-order Gauss-Markov (Ornstein-Uhlenbeck) velocity
with standard deviation ``intensity`` x local wind speed and correlation time
``length_scale_m`` / local wind speed (frozen turbulence convected past the aircraft).
Gusts: "1 - cos" pulses arriving as a Poisson process of ``gust_rate_per_min``, each with a random
sign and amplitudes ``gust_vertical_mps`` (up or down) and ``gust_along_wind_mps``.
Both are stateful, so this wrapper is advanced with increasing ``t`` by the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saos_companion.params import param

from ..noise import SharedNoise


@dataclass(frozen=True)
class TurbulenceParams:
    """Off by default: the paper's study uses a steady field."""

    intensity: float = param(0.0, "turbulence intensity: STD per axis / local wind speed", min=0.0, max=0.5)
    length_scale_m: float = param(0.5, "integral length scale (correlation time = this / wind speed)", "m",
                                  min=0.0, min_exclusive=True)
    gust_rate_per_min: float = param(0.0, "mean number of discrete gusts per minute per aircraft", "1/min",
                                     min=0.0)
    gust_vertical_mps: float = param(0.5, "peak vertical speed of a gust", "m/s", min=0.0)
    gust_along_wind_mps: float = param(0.5, "peak along-wind speed of a gust", "m/s", min=0.0)
    gust_duration_s: float = param(1.0, "duration of one 1-cos gust", "s", min=0.0, min_exclusive=True)

    @property
    def active(self) -> bool:
        return self.intensity > 0.0 or self.gust_rate_per_min > 0.0


class TurbulentWind:
    """``base`` plus turbulence and gusts for ``n`` aircraft (rows of the position arrays)."""

    def __init__(self, base, params: TurbulenceParams, n: int, seed: int = 0, streams: int | None = None):
        """``streams`` < n: rows i and i + streams share their random draws (``sitl.noise``)."""
        self.base = base
        self.p = params
        self.n = n
        self.noise = SharedNoise(seed, n, streams)
        self.state = np.zeros((3, n))       # unit-variance OU state per axis
        self.t_last: float | None = None
        self.gust_start = np.full(n, -np.inf)
        self.gust_sign = np.ones(n)
        self.next_gust = self._draw_gap(np.zeros(n))

    def _draw_gap(self, t0: np.ndarray) -> np.ndarray:
        if self.p.gust_rate_per_min <= 0.0:
            return np.full(self.n, np.inf)
        return t0 + self.noise.exponential(60.0 / self.p.gust_rate_per_min)

    def inside(self, x, y, z):
        return self.base.inside(x, y, z)

    def components(self, t, x, y, z):
        un, ue, ud = self.base.components(t, x, y, z)
        p = self.p
        dt = 0.0 if self.t_last is None else max(t - self.t_last, 0.0)
        self.t_last = t
        speed = np.sqrt(un * un + ue * ue + ud * ud)
        if p.intensity > 0.0:
            tau = p.length_scale_m / np.maximum(speed, 0.1)
            decay = np.exp(-dt / tau)
            self.state = decay * self.state + np.sqrt(1.0 - decay * decay) * self.noise.normal(3)
            sigma = p.intensity * speed
            un, ue, ud = un + sigma * self.state[0], ue + sigma * self.state[1], ud + sigma * self.state[2]
        if p.gust_rate_per_min > 0.0:
            starting = t >= self.next_gust
            if np.any(starting):
                self.gust_start = np.where(starting, t, self.gust_start)
                self.gust_sign = np.where(starting, self.noise.sign(), self.gust_sign)
                self.next_gust = np.where(starting, self._draw_gap(np.full(self.n, t)) + p.gust_duration_s,
                                          self.next_gust)
            age = t - self.gust_start
            active = (age >= 0.0) & (age <= p.gust_duration_s)
            shape = np.where(active, 0.5 * (1.0 - np.cos(2.0 * math.pi * np.clip(age, 0.0, p.gust_duration_s) / p.gust_duration_s)),
                             0.0) * self.gust_sign
            horiz = np.maximum(np.sqrt(un * un + ue * ue), 1e-9)
            along = p.gust_along_wind_mps * shape
            un, ue = un + along * un / horiz, ue + along * ue / horiz
            ud = ud - p.gust_vertical_mps * shape
        return un, ue, ud
