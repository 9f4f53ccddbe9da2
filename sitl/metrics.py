"""The paper's protocol over a batch of runs (§IV), accumulated online at the controller rate.

Drop the first ``drop_s``; split the rest into ``window_s`` windows; per window the 3-D position
STD (square root of the summed per-axis variances) and the mean throttle. A run diverges when a
window's STD exceeds ``diverge_std_m``, when it stalls, or when it leaves the flyable field; it
converges when its last window's STD is below ``converge_std_m`` and its mean throttle below
``converge_throttle``. Beyond the paper, for every run: RMS roll, RMS lateral error, the share of
steps in the reduced allocation and the mean offset from the reference in the last window along,
across and up the jet (the ``xy`` variant converges *somewhere else*, which the STD cannot see);
the run's class (``sitl.circling``: converged, steady with throttle, circling, unsettled, diverged)
from its path over the last ``circling.analysis_s``, with the circle's period, amplitudes and
orientation; throttle spikes (rises through the convergence throttle from below half of it) per
minute and the throttle integral after the transient.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from saos_companion.params import param, section

from .circling import CirclingParams, analyse, classify

REASONS = ("", "std", "stall", "left")


@dataclass(frozen=True)
class ProtocolParams:
    drop_s: float = param(10.0, "transient left out of every statistic", "s", min=0.0)
    window_s: float = param(10.0, "length of one statistics window", "s", min=0.1)
    diverge_std_m: float = param(0.5, "a window's position STD above this is a divergence", "m", min=0.0)
    converge_std_m: float = param(0.04, "the last window's STD must be below this to converge", "m", min=0.0)
    converge_throttle: float = param(0.03, "and its mean throttle below this", min=0.0, max=1.0)
    stall_time_s: float = param(0.2, "AoA above the plant's stall angle this long is a stall", "s", min=0.0)
    circling: CirclingParams = section(CirclingParams)


class Metrics:
    def __init__(self, protocol: ProtocolParams, refs: np.ndarray, axis_heading_rad: float, duration_s: float):
        self.p = protocol
        self.refs = refs                     # (3, N) NED
        self.n = refs.shape[1]
        self.windows = max(int(math.floor((duration_s - protocol.drop_s) / protocol.window_s + 1e-9)), 0)
        shape = (self.n, max(self.windows, 1))
        self.sum = np.zeros((3,) + shape)
        self.sum2 = np.zeros((3,) + shape)
        self.thr = np.zeros(shape)
        self.count = np.zeros(shape)
        self.window_std = np.full(shape, np.nan)
        self.window_throttle = np.full(shape, np.nan)
        self.current = -1
        self.roll2 = np.zeros(self.n)
        self.lat2 = np.zeros(self.n)
        self.reduced = np.zeros(self.n)
        self.samples = np.zeros(self.n)
        self.reason = np.zeros(self.n, dtype=int)
        self.diverged_at = np.full(self.n, np.nan)
        self.across = (-math.sin(axis_heading_rad), math.cos(axis_heading_rad))
        self.along = (math.cos(axis_heading_rad), math.sin(axis_heading_rad))
        # the path over the last analysis span, as a ring of samples (a diverged row keeps the span
        # before it diverged)
        cp = protocol.circling
        self.sample_dt = 1.0 / cp.sample_rate_hz
        self.ring_len = max(int(round(cp.analysis_s * cp.sample_rate_hz)), 2)
        self.ring_along = np.zeros((self.n, self.ring_len))
        self.ring_up = np.zeros((self.n, self.ring_len))
        self.last_sample = np.full(self.n, -1)
        self.next_sample = 0
        self.first_sample = int(math.ceil(protocol.drop_s * cp.sample_rate_hz - 1e-9))
        self.spikes = np.zeros(self.n)
        self.spike_armed = np.ones(self.n, dtype=bool)
        self.throttle_integral = np.zeros(self.n)
        self.t_prev: float | None = None

    @property
    def active(self) -> np.ndarray:
        return self.reason == 0

    def diverge(self, t: float, mask: np.ndarray, reason: str) -> None:
        new = mask & self.active
        self.reason[new] = REASONS.index(reason)
        self.diverged_at[new] = t

    def _close_window(self, w: int, t: float) -> None:
        c = np.maximum(self.count[:, w], 1)
        var = self.sum2[:, :, w] / c - (self.sum[:, :, w] / c) ** 2
        std = np.sqrt(np.maximum(var, 0.0).sum(axis=0))
        live = self.count[:, w] > 0
        self.window_std[:, w] = np.where(live, std, np.nan)
        self.window_throttle[:, w] = np.where(live, self.thr[:, w] / c, np.nan)
        self.diverge(t, live & (std > self.p.diverge_std_m), "std")

    def add(self, t: float, x, y, z, throttle, roll, reduced) -> None:
        self._sample_path(t, x, y, z)
        if t < self.p.drop_s - 1e-9 or self.windows == 0:
            return
        w = int((t - self.p.drop_s + 1e-9) // self.p.window_s)
        if w >= self.windows:
            return
        if w != self.current:
            if self.current >= 0:
                self._close_window(self.current, t)
            self.current = w
        on = self.active
        for i, v in enumerate((x, y, z)):
            self.sum[i, :, w] += np.where(on, v, 0.0)
            self.sum2[i, :, w] += np.where(on, v * v, 0.0)
        self.thr[:, w] += np.where(on, throttle, 0.0)
        self.count[:, w] += on
        lateral = (x - self.refs[0]) * self.across[0] + (y - self.refs[1]) * self.across[1]
        self.roll2 += np.where(on, roll * roll, 0.0)
        self.lat2 += np.where(on, lateral * lateral, 0.0)
        self.reduced += np.where(on, reduced, 0.0)
        self.samples += on
        if self.t_prev is not None:
            self.throttle_integral += np.where(on, throttle, 0.0) * (t - self.t_prev)
        self.t_prev = t
        level = self.p.converge_throttle
        rise = on & self.spike_armed & (throttle >= level)
        self.spikes += rise
        self.spike_armed = np.where(rise, False, self.spike_armed | (throttle < 0.5 * level))

    def _sample_path(self, t: float, x, y, z) -> None:
        if t < self.next_sample * self.sample_dt - 1e-9:
            return
        i = self.next_sample
        self.next_sample += 1
        on = self.active
        dx, dy, dz = x - self.refs[0], y - self.refs[1], z - self.refs[2]
        slot = i % self.ring_len
        self.ring_along[:, slot] = np.where(on, dx * self.along[0] + dy * self.along[1], self.ring_along[:, slot])
        self.ring_up[:, slot] = np.where(on, -dz, self.ring_up[:, slot])
        self.last_sample = np.where(on, i, self.last_sample)

    def path(self, after_transient: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Relative time (K,), along and up offsets (N, K) over each row's last span, and which samples
        are valid (taken after the transient, or since the start)."""
        k = self.ring_len
        idx = self.last_sample[:, None] - k + 1 + np.arange(k)[None, :]
        slot = np.remainder(idx, k)
        rows = np.arange(self.n)[:, None]
        first = self.first_sample if after_transient else 0
        valid = (idx >= first) & (self.last_sample[:, None] >= 0)
        return (np.arange(k) * self.sample_dt, self.ring_along[rows, slot], self.ring_up[rows, slot], valid)

    def finish(self, t: float) -> dict:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # runs without a single window are all-NaN
            return self._finish(t)

    def _finish(self, t: float) -> dict:
        if self.current >= 0:
            self._close_window(self.current, t)
            self.current = -1
        last = self.windows - 1
        c = np.maximum(self.count[:, last], 1) if self.windows else np.ones(self.n)
        mean = self.sum[:, :, last] / c if self.windows else np.full((3, self.n), np.nan)
        d = mean - self.refs
        along = d[0] * self.along[0] + d[1] * self.along[1]
        across = d[0] * self.across[0] + d[1] * self.across[1]
        diverged = self.reason != 0
        converged = (~diverged & (self.window_std[:, last] < self.p.converge_std_m)
                     & (self.window_throttle[:, last] < self.p.converge_throttle)) if self.windows else ~diverged & False
        s = np.maximum(self.samples, 1)
        osc = analyse(*self.path(), self.p.circling)
        cp = self.p.circling
        before = analyse(*self.path(after_transient=False), cp, min_cycles=cp.min_cycles_before_diverging)
        last_std = self.window_std[:, last] if self.windows else np.full(self.n, np.nan)
        run_class = classify(converged, diverged, last_std, osc, self.p.converge_std_m)
        flown_s = np.where(diverged, np.nan_to_num(self.diverged_at, nan=t), t) - self.p.drop_s
        per_min = 60.0 / np.maximum(flown_s, 1e-9)
        return {
            "diverged": diverged, "reason": np.array([REASONS[r] for r in self.reason]),
            "diverged_at_s": self.diverged_at, "converged": converged,
            "mean_std_m": np.nanmean(self.window_std, axis=1) if self.windows else np.full(self.n, np.nan),
            "mean_throttle": np.nanmean(self.window_throttle, axis=1) if self.windows else np.full(self.n, np.nan),
            "last_std_m": self.window_std[:, last], "last_throttle": self.window_throttle[:, last],
            "rms_roll_rad": np.sqrt(self.roll2 / s), "rms_lateral_m": np.sqrt(self.lat2 / s),
            "reduced_share": self.reduced / s,
            "offset_along_m": along, "offset_across_m": across, "offset_up_m": -d[2],
            "window_std_m": self.window_std, "window_throttle": self.window_throttle,
            "run_class": run_class, "circled_before": diverged & before.circling,
            "circle_period_s": osc.period_s, "circle_amplitude_along_m": osc.amplitude_along_m,
            "circle_amplitude_up_m": osc.amplitude_up_m, "circle_tilt_deg": osc.tilt_deg,
            "circle_orientation": osc.orientation, "circle_shape": osc.shape, "circle_counterclockwise": osc.counterclockwise & osc.circling,
            "circle_area_m2": osc.area_m2, "circle_power_share": osc.power_share,
            "throttle_spikes_per_min": np.where(flown_s > 0, self.spikes * per_min, np.nan),
            "throttle_integral_s": self.throttle_integral,
        }
