"""Circling: a sustained oscillation in the along-wind / vertical plane (the paper's §II), measured.

The paper's protocol (§IV) sorts runs into converged, diverged and — implicitly — neither. "Neither"
mixes two different things: an aircraft that holds its position but needs throttle (its reference
lies short of updraft) and one that circles around its reference. This module tells them apart from
the last ``analysis_s`` of each run, sampled at ``sample_rate_hz``:

1. the along-wind and vertical offsets from the reference, each with its linear trend removed
   (a slow drift is not an oscillation);
2. the dominant period: the peak of the summed periodogram of both axes between ``min_period_s``
   and half the span (at least two cycles must fit);
3. a least-squares fit of that period's sine and cosine to each axis gives the path's fundamental
   ellipse in the x-z plane: amplitude along and up, semi-axes, the angle of the major axis, the
   sense of rotation and the enclosed area;
4. the same fit on the first and the second half of the span says whether it decays.

A run **circles** when the fundamental carries at least ``min_power_share`` of the (detrended)
motion, its major semi-axis is at least ``min_amplitude_m``, both axes take part (the smaller of
the along and up amplitudes at least ``min_participation`` of the larger: overshooting "in the
perpendicular axis", §II) and it does not decay (second-half amplitude at least
``min_sustain_ratio`` of the first half's). Its **shape** is an ``ellipse`` when the path encloses
an area (minor / major at least ``min_axis_ratio``: the two axes out of phase) and ``diagonal``
otherwise — a back-and-forth along a tilted line, forward and down, back and up: the paper's
second pattern (§II, pitch driving both axes), which a strict "encloses an area" test would miss.

Classes (``CLASSES``), for the non-diverged, non-converged runs of the paper's protocol:
``circling``; ``steady_throttle`` — not circling and the last window's STD below the convergence
threshold, so what failed the convergence test was the throttle; ``unsettled`` — the rest (a
decaying oscillation, a drift, irregular motion). Converged and diverged keep the paper's verdict; a
diverged run that circled over the span before it diverged is flagged ``circled_before``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saos_companion.params import param

CLASSES = ("converged", "steady_throttle", "circling", "unsettled", "diverged")
ORIENTATIONS = ("", "horizontal", "vertical")
SHAPES = ("", "ellipse", "diagonal")


@dataclass(frozen=True)
class CirclingParams:
    analysis_s: float = param(40.0, "the last part of a run the oscillation is measured over (four of the "
                              "protocol's windows: two cycles of a 20 s period)", "s", min=4.0)
    sample_rate_hz: float = param(10.0, "rate the path is sampled at for the analysis", "Hz", min=1.0, max=100.0)
    min_period_s: float = param(1.0, "shortest period counted (faster motion is the attitude loop, not the "
                                "position)", "s", min=0.1)
    min_amplitude_m: float = param(0.05, "a circle's major semi-axis is at least this", "m", min=0.0)
    min_power_share: float = param(0.5, "the dominant period carries at least this share of the detrended "
                                   "along + up variance", min=0.0, max=1.0)
    min_participation: float = param(0.2, "the smaller of the along / up amplitudes at least this share of the "
                                     "larger: both axes oscillate", min=0.0, max=1.0)
    min_axis_ratio: float = param(0.05, "an ellipse (the path encloses an area) when minor / major is at least "
                                  "this, a diagonal back-and-forth below it", min=0.0, max=1.0)
    min_cycles_before_diverging: float = param(1.5, "a diverged run circled before it diverged when at least this "
                                               "many periods fit in its path since the start (a growing circle "
                                               "diverges by the STD test within 20-30 s)", min=1.0)
    min_sustain_ratio: float = param(0.6, "the second half's amplitude at least this share of the first "
                                     "half's (an oscillation decaying with a time constant under ~40 s is "
                                     "not sustained)", min=0.0)


@dataclass
class Oscillation:
    """The fundamental of each run's path over the analysed span (arrays over the runs)."""

    period_s: np.ndarray
    amplitude_along_m: np.ndarray
    amplitude_up_m: np.ndarray
    semi_major_m: np.ndarray
    semi_minor_m: np.ndarray
    tilt_deg: np.ndarray          # major axis from the horizontal, upwind-up positive, in [-90, 90)
    counterclockwise: np.ndarray  # seen with upwind to the right: upwind at the bottom, downwind at the top
    area_m2: np.ndarray
    power_share: np.ndarray
    sustain_ratio: np.ndarray
    circling: np.ndarray          # the criteria above, regardless of the protocol's verdict

    ellipse: np.ndarray = None    # circling with minor / major >= min_axis_ratio

    @property
    def shape(self) -> np.ndarray:
        """'ellipse' or 'diagonal' where circling, '' elsewhere."""
        return np.where(self.circling, np.where(self.ellipse, SHAPES[1], SHAPES[2]), SHAPES[0])

    @property
    def orientation(self) -> np.ndarray:
        """'horizontal' (major axis within 45 deg of the horizontal) or 'vertical'; '' where not circling."""
        horizontal = np.abs(self.tilt_deg) <= 45.0
        return np.where(self.circling, np.where(horizontal, ORIENTATIONS[1], ORIENTATIONS[2]), ORIENTATIONS[0])


def _detrend(t: np.ndarray, x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """x minus its least-squares line over the valid samples (rows of (N, K)); invalid samples -> 0."""
    w = valid.astype(float)
    n = np.maximum(w.sum(axis=1), 1.0)
    tm = (w * t).sum(axis=1) / n
    xm = (w * np.where(valid, x, 0.0)).sum(axis=1) / n
    dt = (t[None, :] - tm[:, None]) * w
    dx = (np.where(valid, x, 0.0) - xm[:, None]) * w
    slope = (dt * dx).sum(axis=1) / np.maximum((dt * dt).sum(axis=1), 1e-12)
    return np.where(valid, dx - slope[:, None] * dt, 0.0)


def _fit(t: np.ndarray, xs: list[np.ndarray], freq: np.ndarray, mask: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per row, the cosine and sine coefficients of ``freq`` fitted to each signal over ``mask``."""
    arg = 2.0 * math.pi * freq[:, None] * t[None, :]
    c, s = np.cos(arg) * mask, np.sin(arg) * mask
    cc, ss, cs = (c * c).sum(axis=1), (s * s).sum(axis=1), (c * s).sum(axis=1)
    det = cc * ss - cs * cs
    det = np.where(np.abs(det) > 1e-12, det, np.inf)
    out = []
    for x in xs:
        xc, xsn = (c * x).sum(axis=1), (s * x).sum(axis=1)
        out.append(((ss * xc - cs * xsn) / det, (cc * xsn - cs * xc) / det))
    return out


def _ellipse(fit_along, fit_up) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Semi-axes, tilt of the major axis [deg] and signed determinant of the 2x2 fundamental."""
    (a, b), (c, d) = fit_along, fit_up
    # singular values of [[a, b], [c, d]] in closed form
    s1 = a * a + b * b + c * c + d * d
    det = a * d - b * c
    root = np.sqrt(np.maximum(s1 * s1 - 4.0 * det * det, 0.0))
    major = np.sqrt(np.maximum(0.5 * (s1 + root), 0.0))
    minor = np.sqrt(np.maximum(0.5 * (s1 - root), 0.0))
    # direction of the major axis: the eigenvector of M M^T with the larger eigenvalue
    m11, m12, m22 = a * a + b * b, a * c + b * d, c * c + d * d
    tilt = 0.5 * np.degrees(np.arctan2(2.0 * m12, m11 - m22))
    return major, minor, tilt, det


def analyse(t: np.ndarray, along_m: np.ndarray, up_m: np.ndarray, valid: np.ndarray,
            p: CirclingParams = CirclingParams(), min_cycles: float = 2.0) -> Oscillation:
    """The fundamental of each row's path; ``t`` (K,), the offsets and ``valid`` (N, K).

    Rows with fewer than ``min_cycles`` periods of valid samples get NaN and are not circling.
    """
    t = np.asarray(t, dtype=float)
    valid = np.asarray(valid, dtype=bool) & np.isfinite(along_m) & np.isfinite(up_m)
    n, k = valid.shape
    span = float(t[-1] - t[0]) if k > 1 else 0.0
    x = _detrend(t, along_m, valid)
    z = _detrend(t, up_m, valid)
    nan = np.full(n, np.nan)
    if span <= min_cycles * p.min_period_s or k < 8:
        return Oscillation(nan, nan, nan, nan, nan, nan, np.zeros(n, bool), nan, nan, nan, np.zeros(n, bool),
                           np.zeros(n, bool))
    # periodogram on a 4x oversampled grid between two cycles per span and the shortest period
    f_lo, f_hi = min_cycles / span, 1.0 / p.min_period_s
    freqs = np.arange(f_lo, f_hi + 1e-12, 0.25 / span)
    basis = np.exp(-2j * math.pi * freqs[None, :] * t[:, None])       # (K, F)
    power = np.abs(x @ basis) ** 2 + np.abs(z @ basis) ** 2
    f0 = freqs[np.argmax(power, axis=1)]
    mask = valid.astype(float)
    (fa, fu) = _fit(t, [x, z], f0, mask)
    major, minor, tilt, det = _ellipse(fa, fu)
    arg = 2.0 * math.pi * f0[:, None] * t[None, :]
    model_x = (fa[0][:, None] * np.cos(arg) + fa[1][:, None] * np.sin(arg)) * mask
    model_z = (fu[0][:, None] * np.cos(arg) + fu[1][:, None] * np.sin(arg)) * mask
    total = (x * x + z * z).sum(axis=1)
    share = ((model_x * model_x + model_z * model_z).sum(axis=1)) / np.maximum(total, 1e-18)
    share = np.minimum(share, 1.0)
    half = t[0] + 0.5 * span
    first = mask * (t[None, :] < half)
    second = mask * (t[None, :] >= half)
    amp = []
    for part in (first, second):
        pa, pu = _fit(t, [x, z], f0, part)
        amp.append(_ellipse(pa, pu)[0])
    sustain = amp[1] / np.maximum(amp[0], 1e-12)
    enough = valid.sum(axis=1) * (span / max(k - 1, 1)) >= min_cycles / f0 - 1e-9
    amp_along = np.hypot(*fa)
    amp_up = np.hypot(*fu)
    both = np.minimum(amp_along, amp_up) >= p.min_participation * np.maximum(amp_along, amp_up)
    circling = (enough & (share >= p.min_power_share) & (major >= p.min_amplitude_m) & both
                & (sustain >= p.min_sustain_ratio))
    out = Oscillation(1.0 / f0, amp_along, amp_up, major, minor, tilt, det > 0.0, math.pi * np.abs(det), share,
                      sustain, circling, circling & (minor >= p.min_axis_ratio * major))
    for name in ("period_s", "amplitude_along_m", "amplitude_up_m", "semi_major_m", "semi_minor_m", "tilt_deg",
                 "area_m2", "power_share", "sustain_ratio"):
        setattr(out, name, np.where(enough, getattr(out, name), np.nan))
    return out


def classify(converged: np.ndarray, diverged: np.ndarray, last_std_m: np.ndarray, oscillation: Oscillation,
             converge_std_m: float) -> np.ndarray:
    """One class name per run (``CLASSES``): the paper's verdict first, then circling, steady, unsettled."""
    holds = np.nan_to_num(last_std_m, nan=np.inf) < converge_std_m
    return np.select([diverged, converged, oscillation.circling, holds],
                     ["diverged", "converged", "circling", "steady_throttle"], "unsettled")
