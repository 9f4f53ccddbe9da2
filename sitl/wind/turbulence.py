"""Seeded turbulence and discrete gusts on top of a steady field, one realisation per aircraft.

Turbulence: per aircraft, velocities along and across the local mean wind with standard deviation
``intensity`` x local wind speed, frozen turbulence convected past the aircraft (time scale
T = ``length_scale_m`` / local wind speed). ``spectrum: dryden`` (default) shapes them like the
Dryden model: along the wind first order, sigma^2 (2L/piV) / (1 + (L w/V)^2); across it and
vertically sigma^2 (L/piV) (1 + 3 (L w/V)^2) / (1 + (L w/V)^2)^2, i.e. white noise through
(1 + sqrt(3) T s) / (1 + T s)^2 (the transverse correlation turns negative beyond 2T).
``spectrum: gauss_markov`` makes all three first order (Ornstein-Uhlenbeck) on the NED axes.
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

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class TurbulenceParams:
    """Off by default: the paper's study uses a steady field."""

    intensity: float = param(0.0, "turbulence intensity: STD per axis / local wind speed", min=0.0, max=0.5)
    spectrum: str = param("dryden", "shape: Dryden (first order along the wind, second order across), or first "
                          "order on every NED axis", choices=("dryden", "gauss_markov"))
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

    def __init__(self, base, params: TurbulenceParams, n: int, seed: int = 0, streams: int | None = None,
                 first: int = 0):
        """``streams`` < n: rows i and i + streams share their random draws (``sitl.noise``); ``first``:
        the global index of the first stream (a chunk of a sweep's references)."""
        self.base = base
        self.p = params
        self.n = n
        self.noise = SharedNoise(seed, n, streams, first)
        self.state = np.zeros((5, n))       # unit-variance first stages (3 axes) + the transverse second stages
        self.t_last: float | None = None
        # gusts per stream (the rows of a stream meet the same gusts), repeated over the rows
        m = self.noise.streams
        self.gust_start = np.full(m, -np.inf)
        self.gust_sign = np.ones(m)
        self.next_gust = self._draw_gap(np.zeros(m), np.arange(m))

    def _draw_gap(self, t0: np.ndarray, streams: np.ndarray) -> np.ndarray:
        if self.p.gust_rate_per_min <= 0.0:
            return np.full(len(streams), np.inf)
        return t0 + self.noise.exponential(60.0 / self.p.gust_rate_per_min, streams)

    def inside(self, x, y, z):
        return self.base.inside(x, y, z)

    def _turbulence(self, dt, un, ue, ud, speed):
        """Unit-variance turbulence (NED components) advanced by ``dt``."""
        tau = self.p.length_scale_m / np.maximum(speed, 0.1)
        decay = np.exp(-dt / tau)
        st = self.state
        st[:3] = decay * st[:3] + np.sqrt(1.0 - decay * decay) * self.noise.normal(3)
        if self.p.spectrum == "gauss_markov":
            return st[0], st[1], st[2]
        st[3:] = decay * st[3:] + (1.0 - decay) * st[1:3]          # second stage 1 / (1 + T s)
        # (1 + sqrt(3) T s) / (1 + T s)^2 = sqrt(3) stage1 + (1 - sqrt(3)) stage2, variance 2 -> scale 1/sqrt(2)
        lateral, vertical = (SQRT3 * st[1:3] + (1.0 - SQRT3) * st[3:]) / math.sqrt(2.0)
        # along the mean wind, horizontally across it, and the third axis completing the frame
        inv = 1.0 / np.maximum(speed, 1e-9)
        e1 = (un * inv, ue * inv, ud * inv)
        horiz = np.sqrt(e1[0] ** 2 + e1[1] ** 2)
        flat = horiz < 1e-6
        e2 = (np.where(flat, 0.0, -e1[1] / np.maximum(horiz, 1e-9)), np.where(flat, 1.0, e1[0] / np.maximum(horiz, 1e-9)),
              np.zeros_like(horiz))
        e3 = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0])
        along = st[0]
        return tuple(along * e1[i] + lateral * e2[i] + vertical * e3[i] for i in range(3))

    def components(self, t, x, y, z):
        return self._disturb(t, *self.base.components(t, x, y, z))

    def inside_and_components(self, t, x, y, z):
        """``inside`` and ``components`` at once where the base field shares their work."""
        both = getattr(self.base, "inside_and_components", None)
        if both is None:
            return self.base.inside(x, y, z), self.components(t, x, y, z)
        inside, base = both(t, x, y, z)
        return inside, self._disturb(t, *base)

    def _disturb(self, t, un, ue, ud):
        p = self.p
        dt = 0.0 if self.t_last is None else max(t - self.t_last, 0.0)
        self.t_last = t
        speed = np.sqrt(un * un + ue * ue + ud * ud)
        if p.intensity > 0.0:
            sigma = p.intensity * speed
            gn, ge, gd = self._turbulence(dt, un, ue, ud, speed)
            un, ue, ud = un + sigma * gn, ue + sigma * ge, ud + sigma * gd
        if p.gust_rate_per_min > 0.0:
            starting = np.nonzero(t >= self.next_gust)[0]
            if starting.size:
                self.gust_start[starting] = t
                self.gust_sign[starting] = self.noise.sign(starting)
                self.next_gust[starting] = self._draw_gap(np.full(starting.size, t), starting) + p.gust_duration_s
            age = t - self.gust_start
            active = (age >= 0.0) & (age <= p.gust_duration_s)
            shape = self.noise.tile(np.where(active, 0.5 * (1.0 - np.cos(2.0 * math.pi * np.clip(age, 0.0, p.gust_duration_s)
                                                                         / p.gust_duration_s)), 0.0) * self.gust_sign)
            horiz = np.maximum(np.sqrt(un * un + ue * ue), 1e-9)
            along = p.gust_along_wind_mps * shape
            un, ue = un + along * un / horiz, ue + along * ue / horiz
            ud = ud - p.gust_vertical_mps * shape
        return un, ue, ud
