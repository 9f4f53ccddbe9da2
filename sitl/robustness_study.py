"""The robustness table (docs/robustness.md): is a configuration better than BASE outside the bundled
conditions, and by how much?

Every condition changes one thing against the default — the wind speed, the ramp angle,
turbulence, the tunnel axis — or is the circling scenario; every condition is flown by both
airframes on both plants, and within one (condition, airframe, plant) every configuration meets the
same references, starts and noise (paired). References are drawn per setting, from that setting's
own zero-throttle region.

    saos study robustness --refs 100 --out robustness          # the table, ~30 min on this machine
    saos study robustness --held-out                           # the conditions outside the table
    saos study robustness --tables robustness/rows.csv         # the tables again, and the targets

writes ``rows.csv`` (one row per condition x airframe x plant x configuration) and prints, per
configuration, converged / circling / diverged, the mean |offset| per axis and the stalls, and how a
candidate configuration fares against BASE: the targets of docs/robustness.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from saos_companion.params import ConfigError

from . import circling_study
from .circling_study import Case, _num, run_case

NOMINAL_SPEED_MPS = 10.5        # configs/wind/ojf_ramp.yaml (the paper's Eclipson tunnel speed)
AIRFRAMES = ("eclipson_c", "seal_g1500")
PLANTS = ("point_mass", "sixdof")


def _speed(factor: float) -> dict[str, Any]:
    return {"wind.ojf_ramp.speed_mps": round(NOMINAL_SPEED_MPS * factor, 3)}


CONDITIONS: list[Case] = [
    Case("nominal", {}, "the bundled field at 10.5 m/s"),
    Case("wind -20 %", _speed(0.8), "8.4 m/s"),
    Case("wind -10 %", _speed(0.9), "9.45 m/s"),
    Case("wind +10 %", _speed(1.1), "11.55 m/s"),
    Case("wind +20 %", _speed(1.2), "12.6 m/s"),
    Case("ramp 28 deg", {"wind.ojf_ramp.ramp_angle_deg": 28.0}, "the paper's ramp is 32 deg"),
    Case("ramp 36 deg", {"wind.ojf_ramp.ramp_angle_deg": 36.0}, "the paper's ramp is 32 deg"),
    Case("turbulence 1 %", {"wind.turbulence.intensity": 0.01}, "Dryden, intensity x local speed"),
    Case("turbulence 2 %", {"wind.turbulence.intensity": 0.02}, "Dryden, intensity x local speed"),
    Case("tunnel rotated 3 deg", {"wind.ojf_ramp.axis_heading_deg": 3.0}, "the jet from 3 deg east of north"),
    Case("circling scenario", {}, "configs/scenarios/circling.yaml (Eclipson only)", scenario="circling"),
]
# Outside the table's ranges, for judging a configuration on conditions it was not designed on.
HELD_OUT: list[Case] = [
    Case("wind -15 %", _speed(0.85), "8.9 m/s"),
    Case("wind +30 %", _speed(1.3), "13.65 m/s"),
    Case("ramp 30 deg", {"wind.ojf_ramp.ramp_angle_deg": 30.0}, ""),
    Case("ramp 40 deg", {"wind.ojf_ramp.ramp_angle_deg": 40.0}, ""),
    Case("turbulence 3 %", {"wind.turbulence.intensity": 0.03}, ""),
    Case("tunnel rotated 6 deg", {"wind.ojf_ramp.axis_heading_deg": 6.0}, ""),
    Case("heading disturbance 2 deg", {"plant.inner_loop.heading_disturbance_deg": 2.0}, ""),
    Case("sensor latency +20 ms", {"plant.sensors.mocap_latency_s": 0.03, "plant.sensors.imu_latency_s": 0.024,
                                   "plant.sensors.air_data_latency_s": 0.03}, ""),
    Case("ramp foot 1.5 m", {"wind.ojf_ramp.ramp_foot_m": 1.5}, ""),
]
SCENARIO_AIRFRAMES = {"circling": ("eclipson_c",)}     # scenarios written for one airframe

COLUMNS = ("condition", "airframe", "plant", "preset", "variant", "runs", "converged_pct", "circling_pct",
           "diverged_pct", "diverged_stall", "offset_along_cm", "offset_across_cm", "offset_up_cm",
           "mean_throttle_pct", "circled_pct", "wall_s")


@dataclass(frozen=True)
class Setting:
    condition: Case
    airframe: str
    plant: str

    @property
    def label(self) -> str:
        return f"{self.condition.name} | {self.airframe} | {self.plant}"


def plan(conditions: list[Case], airframes=AIRFRAMES, plants=PLANTS) -> list[Setting]:
    out = []
    for c in conditions:
        for a in SCENARIO_AIRFRAMES.get(c.scenario, airframes) if c.scenario else airframes:
            if a not in airframes:
                continue
            for p in plants:
                out.append(Setting(c, a, p))
    return out


def case_of(setting: Setting) -> Case:
    """The setting as a circling-study case (its condition on its airframe and plant)."""
    c = setting.condition
    return Case(c.name, c.changes, c.source, {**c.sweep, "aircraft": setting.airframe,
                                              "sim.plant_model": setting.plant}, c.scenario)


def label_rows(setting: Setting, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{**r, "condition": setting.condition.name, "airframe": setting.airframe, "plant": setting.plant}
            for r in rows]


def run_one(setting: Setting, sweep_values: dict[str, Any],
            progress: Callable[[float], None] | None = None) -> list[dict[str, Any]]:
    return label_rows(setting, run_case(case_of(setting), sweep_values, progress))


def run_plan(plan: list[Setting], sweep_values: dict[str, Any], options=None, progress=None,
             on_rows: Callable[[list[dict[str, Any]]], None] | None = None):
    """Every setting of the plan through the runner (``sitl.runner``), side by side; ``on_rows(rows so
    far)`` as each setting's last chunk is in. Returns (rows in plan order, the runner's outcome)."""
    from .circling_study import run_cases
    done: dict[int, list[dict[str, Any]]] = {}

    def case_in(i: int, rows: list[dict[str, Any]]) -> None:
        done[i] = label_rows(plan[i], rows)
        if on_rows is not None:
            on_rows([r for k in sorted(done) for r in done[k]])

    _, outcome = run_cases([case_of(s) for s in plan], sweep_values, options, progress, on_case=case_in)
    return [r for k in sorted(done) for r in done[k]], outcome


def write_rows(rows: list[dict[str, Any]], path: Path) -> None:
    circling_study.write_rows(rows, path, COLUMNS)


def read_rows(path: Path) -> list[dict[str, Any]]:
    return circling_study.read_rows(path, COLUMNS, "robustness")


def label(r: dict[str, Any]) -> str:
    return r["preset"] if r["variant"] == "-" else f"{r['preset']} ({r['variant']})"


def table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown: one line per setting, one cell per configuration: conv / circ / div [%], stalls."""
    configs = list(dict.fromkeys(label(r) for r in rows))
    settings = list(dict.fromkeys((r["condition"], r["airframe"], r["plant"]) for r in rows))
    by = {(r["condition"], r["airframe"], r["plant"], label(r)): r for r in rows}
    head = "| condition | airframe | plant | " + " | ".join(configs) + " |"
    lines = [head, "|---|---|---|" + "---|" * len(configs)]
    for s in settings:
        cells = []
        for c in configs:
            r = by.get((*s, c))
            cells.append("-" if r is None else
                         f"{_num(r['converged_pct']):.0f}/{_num(r['circling_pct']):.0f}/{_num(r['diverged_pct']):.0f}"
                         + (f" ({r['diverged_stall']} st.)" if int(_num(r['diverged_stall']) or 0) else ""))
        lines.append(f"| {s[0]} | {s[1]} | {s[2].replace('point_mass', 'point mass').replace('sixdof', '6-DOF')} | "
                     + " | ".join(cells) + " |")
    return lines


def offsets_table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown: the largest mean |offset| (along / across / up) over the settings, per configuration."""
    lines = ["| configuration | along | across | up | where (up) |", "|---|---|---|---|---|"]
    for c in dict.fromkeys(label(r) for r in rows):
        mine = [r for r in rows if label(r) == c]
        worst = {}
        for axis in ("along", "across", "up"):
            vals = [(_num(r[f"offset_{axis}_cm"]), r) for r in mine if math.isfinite(_num(r[f"offset_{axis}_cm"]))]
            worst[axis] = max(vals, key=lambda v: v[0]) if vals else (math.nan, None)
        w = worst["up"][1]
        lines.append(f"| {c} | {worst['along'][0]:.1f} cm | {worst['across'][0]:.1f} cm | {worst['up'][0]:.1f} cm | "
                     + (f"{w['condition']}, {w['airframe']}, {w['plant']}" if w else "-") + " |")
    return lines


def labels_of(rows: list[dict[str, Any]], preset: str) -> list[str]:
    """The configurations a preset name stands for in the rows (SAOS: both variants; SAOS-F: its own)."""
    return [c for c in dict.fromkeys(label(r) for r in rows) if c == preset or c.startswith(preset + " (")]


def targets(rows: list[dict[str, Any]], candidate: str, base: str = "BASE") -> list[str]:
    """The targets for a candidate configuration (a row label) against BASE, setting by setting, and
    overall."""
    by = {}
    for r in rows:
        by.setdefault((r["condition"], r["airframe"], r["plant"]), {})[label(r)] = r
    worse_conv, worse_div, over_offset = [], [], []
    conv_c = conv_b = 0.0
    for s, cfgs in by.items():
        if candidate not in cfgs or base not in cfgs:
            continue
        c, b = cfgs[candidate], cfgs[base]
        conv_c += _num(c["converged_pct"])
        conv_b += _num(b["converged_pct"])
        if _num(c["converged_pct"]) < _num(b["converged_pct"]):
            worse_conv.append(f"{' / '.join(s)} ({_num(c['converged_pct']):.0f} < {_num(b['converged_pct']):.0f})")
        if _num(c["diverged_pct"]) > _num(b["diverged_pct"]):
            worse_div.append(f"{' / '.join(s)} ({_num(c['diverged_pct']):.0f} > {_num(b['diverged_pct']):.0f})")
        for axis in ("along", "across", "up"):
            if _num(c[f"offset_{axis}_cm"]) > 20.0:
                over_offset.append(f"{' / '.join(s)} ({axis} {_num(c[f'offset_{axis}_cm']):.0f} cm)")
    ratio = conv_c / conv_b if conv_b > 0 else math.inf
    return [
        f"{candidate} against {base} over {len(by)} settings:",
        f"- converges at least as often in every setting: {'yes' if not worse_conv else 'no, ' + '; '.join(worse_conv)}",
        f"- diverges no more often in every setting: {'yes' if not worse_div else 'no, ' + '; '.join(worse_div)}",
        f"- converges >= 2x as often over all settings: {'yes' if ratio >= 2.0 else 'no'} ({ratio:.2f}x)",
        f"- mean |offset| <= 20 cm per axis in every setting: "
        f"{'yes' if not over_offset else 'no, ' + '; '.join(over_offset)}",
    ]
