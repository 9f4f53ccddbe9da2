"""What happened in a companion run: per preset interval hover error and throttle, modes, failsafes, timing."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .companion import Companion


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


def summarise(comp: Companion, settle_s: float = 5.0) -> dict:
    """Engaged samples grouped by preset (the first ``settle_s`` after each switch left out)."""
    samples = list(comp.samples)
    period = 1.0 / comp.aircraft.controller.rate_hz
    groups: dict[str, list] = {}
    switch_t = -math.inf
    last_preset = None
    for s in samples:
        if s.preset != last_preset:
            switch_t, last_preset = s.t_s, s.preset
        if (s.state != "ENGAGED" or not s.sent or s.position is None or s.reference is None
                or s.t_s - switch_t < settle_s):
            continue
        groups.setdefault(s.preset, []).append(s)
    presets = []
    for name, rows in groups.items():
        pos = np.array([r.position for r in rows])
        ref = np.array([r.reference for r in rows])
        modes: dict[str, float] = {}
        for r in rows:
            modes[r.mode] = modes.get(r.mode, 0) + 1
        presets.append(PresetStats(name, len(rows) * period, float(np.sqrt(pos.var(axis=0).sum())),
                                   float(np.linalg.norm(pos - ref, axis=1).mean()),
                                   float(np.mean([r.throttle for r in rows])),
                                   {k: v / len(rows) for k, v in modes.items()}))
    states: dict[str, float] = {}
    for s in samples:
        states[s.state] = states.get(s.state, 0.0) + period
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
