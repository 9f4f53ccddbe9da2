"""What happened in a companion run: per preset interval hover error and throttle, modes, failsafes, timing."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .companion import Companion
from .supervisor import State


@dataclass
class PresetStats:
    preset: str
    seconds: float
    position_std_m: float      # 3-D STD of the engaged samples (sqrt of summed variances)
    mean_error_m: float        # mean distance from the reference in force at each tick
    mean_throttle: float
    allocation_share: dict[str, float]


def _pct(values, q):
    return float(np.percentile(values, q)) if len(values) else math.nan


def _in_order(codes: np.ndarray) -> list[int]:
    """The distinct codes in the order they first appear."""
    values, first = np.unique(codes, return_index=True)
    return [int(values[i]) for i in np.argsort(first)]


def summarise(comp: Companion, settle_s: float = 5.0) -> dict:
    """Engaged samples grouped by preset (the first ``settle_s`` after each switch left out)."""
    c = comp.samples.columns()
    names = c.names
    period = 1.0 / comp.aircraft.controller.rate_hz
    n = len(c.t_s)
    index = np.arange(n)
    switched = np.ones(n, dtype=bool)
    switched[1:] = c.preset[1:] != c.preset[:-1]
    since = c.t_s - c.t_s[np.maximum.accumulate(np.where(switched, index, 0))] if n else c.t_s
    engaged = names.index(State.ENGAGED.value) if State.ENGAGED.value in names else -1
    kept = ((c.state == engaged) & c.sent & ~np.isnan(c.position[:, 0]) & ~np.isnan(c.reference[:, 0])
            & (since >= settle_s))
    presets = []
    for code in _in_order(c.preset[kept]):
        rows = kept & (c.preset == code)
        pos, ref, count = c.position[rows], c.reference[rows], int(rows.sum())
        modes = c.mode[rows]
        presets.append(PresetStats(names[code], count * period, float(np.sqrt(pos.var(axis=0).sum())),
                                   float(np.linalg.norm(pos - ref, axis=1).mean()),
                                   float(np.mean(c.throttle[rows])),
                                   {names[m]: int((modes == m).sum()) / count for m in _in_order(modes)}))
    states = {names[code]: int((c.state == code).sum()) * period for code in _in_order(c.state)}
    st = comp.stats
    return {
        "presets": presets, "states_s": states,
        "failsafes": list(comp.recorder.failsafes),
        "ticks": st.ticks, "overruns": st.overruns,
        "period_error_us": (_pct(st.period_error_us, 50), _pct(st.period_error_us, 99),
                            float(np.max(st.period_error_us)) if st.period_error_us else math.nan),
        "latency_us": (_pct(st.latency_us, 50), _pct(st.latency_us, 99)),
        "step_us": (_pct(st.step_us, 50), _pct(st.step_us, 99)),
        "link": comp.link.stats, "rejected": dict(comp.telemetry.rejected),
    }
