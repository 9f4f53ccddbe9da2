"""The circling factor study (docs/circling.md): why does our BASE circle so rarely, and what was
the paper's "neither converged nor diverged"?

Every case changes one thing against the default scenario — a factor the paper or the original
implementation names, each value with its source — and flies the chosen presets (BASE by default)
at seeded references drawn from that case's own zero-throttle region (a factor such as the tunnel
speed moves it), displaced starts, the paper's protocol and the circling class (``sitl.circling``).
Within a case every preset meets the same references, starts and noise (paired); across cases the
references differ, because the region does.

    saos study circling --refs 100 --duration 100 --out circling-study     # every case, ~15 min
    saos study circling --cases 0,3 --presets BASE,SAOS --axes both        # a subset
    saos study circling --tables circling-study/rows.csv                   # the table again

writes ``rows.csv`` (one row per case x preset/variant) and prints the factor table.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from saos_companion.params import ConfigError

# The original implementation's airframe files (tudelft/paparazzi, branch never_landing_drone,
# conf/airframes/TUDELFT/): the Eclipson's position / speed gains per setting, as the paper's §II
# describes them (indoor: higher longitudinal gains; outdoor: higher altitude gains).
EARLY_INDOOR_GAINS = {"aircraft.controller.position_gain_per_s": [2.0, 1.0, 0.7],
                      "aircraft.controller.speed_gain_per_s": [3.2, 1.8, 1.2]}
NPS_SIMULATION_GAINS = {"aircraft.controller.position_gain_per_s": [2.5, 1.0, 1.5],
                        "aircraft.controller.speed_gain_per_s": [3.2, 1.8, 1.2]}
OUTDOOR_DUNE_GAINS = {"aircraft.controller.position_gain_per_s": [0.6, 0.8, 0.6],
                      "aircraft.controller.speed_gain_per_s": [0.8, 1.0, 1.2]}
ORIGINAL_BEHAVIOURS = {f"aircraft.controller.research.anchor_{k}": True
                       for k in ("thrust_bounds", "active_set", "thrust_from_pitch", "unit_mass")}
# Static thrust of an 8-inch propeller (the plant file's propeller_diameter_m): T = C_T rho n^2 D^4 with
# C_T ~ 0.10 (UIUC propeller data site, 8-inch APC-class propellers, static) at ~11 700 rpm (a 1400 KV
# motor on 3S, loaded to ~75 % of its no-load speed): 7.9 N, a thrust-to-weight of 1.1 for 0.716 kg.
PROPELLER_THRUST_N = 7.9


@dataclass(frozen=True)
class Case:
    name: str
    changes: dict[str, Any]
    source: str
    sweep: dict[str, Any] = field(default_factory=dict)
    scenario: str = ""            # a bundled scenario whose changes this case flies (beneath its own)


CASES: list[Case] = [
    Case("default", {}, "the bundled scenario: analytic OJF ramp at 10.5 m/s, the original's OJF gains"),
    Case("tunnel speed 9.2 m/s", {"wind.ojf_ramp.speed_mps": 9.2},
         "paper §VI-A, the Eclipson's flight figure: nominal 10.5 m/s, measured 9.2 m/s"),
    Case("tunnel speed 7 m/s", {"wind.ojf_ramp.speed_mps": 7.0}, "paper §IV: the simulation's nominal speed"),
    Case("plant thrust 7.9 N", {"plant.propulsion.thrust_max_n": PROPELLER_THRUST_N},
         "8-inch propeller static thrust (C_T 0.10, 11 700 rpm); the controller keeps 24 m/s^2"),
    Case("plant thrust 7.9 N, controller matched",
         {"plant.propulsion.thrust_max_n": PROPELLER_THRUST_N,
          "aircraft.airframe.thrust_max_specific_mps2": round(PROPELLER_THRUST_N / 0.716, 2)},
         "as above, and the controller's thrust model set to it"),
    Case("references in the feasible band", {}, "paper §V-C: references preset near a feasible soaring region "
         "(here |excess| <= 0.1 m/s, the map's white band)", {"region_excess_mps": 0.1}),
    Case("references in a box", {}, "paper §IV: random reference positions in the wind field (the box "
         "x 0..2 m, |y| < 0.3 m, height 1.5..3.2 m)", {"region": "box"}),
    Case("gains: early indoor airframe", EARLY_INDOOR_GAINS,
         "indoor_without_90_eclipson_soaring_pixhawk4.xml: POS_GAIN 2.0/1.0/0.7, SPEED_GAIN 3.2/1.8/1.2 "
         "(§II indoor: high longitudinal gains)"),
    Case("gains: NPS simulation airframe", NPS_SIMULATION_GAINS,
         "NPS_eclipson.xml (the original's simulation): POS_GAIN 2.5/1.0/1.5, SPEED_GAIN 3.2/1.8/1.2"),
    Case("gains: outdoor dune airframe", OUTDOOR_DUNE_GAINS,
         "eclipson_outdoor_dune.xml: POS_GAIN 0.6/0.8/0.6, SPEED_GAIN 0.8/1.0/1.2 (§II outdoor)"),
    Case("attitude response of the NPS airframe",
         {"plant.inner_loop.natural_frequency_radps": [3.87, 3.16, 3.16],
          "plant.inner_loop.damping_ratio": [0.84, 1.19, 0.79]},
         "NPS_eclipson.xml REF_ERR 15/10/10, REF_RATE 6.5/7.5/5 (the OJF airframe: 85/95/80, 16.5/17.5/15)"),
    Case("controller at 500 Hz", {"aircraft.controller.rate_hz": 500.0},
         "the original's PERIODIC_FREQUENCY (the guidance ran at 500 Hz)", {"sim.plant_rate_hz": 500.0}),
    Case("turbulence 0.5 %", {"wind.turbulence.intensity": 0.005},
         "a low-turbulence open jet's core (TU Delft describes the OJF as low-turbulence)"),
    Case("turbulence 2 %", {"wind.turbulence.intensity": 0.02}, "the shear layers and the ramp's own turbulence"),
    Case("the original's behaviours", ORIGINAL_BEHAVIOURS,
         "the code the paper's BASE ran: thrust bounds in motor units, active-set slack 1.0, T = g sin(theta) "
         "in G, unit mass"),
    Case("heading disturbance 4 deg", {"plant.inner_loop.heading_disturbance_deg": 4.0},
         "the roll oscillations of the paper's flights (docs/fidelity.md)"),
    Case("wing CLmax = the section's", {"plant.aero.cl_max_factor": 1.0},
         "NACA 1410 section CLmax at Re 1.5e5 without the 3-D reduction (the lift the wing can make)"),
    Case("6-DOF plant", {}, "the rigid body with the emulated PX4 loop (docs/fidelity.md)",
         {"sim.plant_model": "sixdof"}),
    Case("ramp foot 2.0 m from the outlet", {"wind.ojf_ramp.ramp_foot_m": 2.0},
         "no source (the facility drawing is not public): room for the jet core ahead of the ramp"),
    Case("the original's polar scales", {"aircraft.aero.aoa_scale": 0.9, "aircraft.aero.aoa_offset_deg": 0.0,
                                         "aircraft.aero.cl_scale": 0.6, "aircraft.aero.cl_offset": 0.1,
                                         "aircraft.aero.cd_scale": 0.6, "aircraft.aero.cd_offset": 0.0,
                                         "aircraft.aero.induced_drag_factor": 0.0},
         "SPLINE_AOA_SCALE 0.9, SPLINE_CL_SCALE 0.6, SPLINE_CL_OFFSET 0.1, SPLINE_CD_SCALE 0.6 of the Eclipson's "
         "OJF airframe, meant for the original's own spline (BASE does not use the polar; the AoA presets do)"),
    Case("starts at the reference", {}, "paper §VI-A: the MAV was positioned at the reference before the "
         "controllers were compared", {"initial": "trim"}),
    Case("the circling scenario", {}, "configs/scenarios/circling.yaml: the measured speed, references in the "
         "feasible band, starts at the reference, the propeller's thrust", scenario="circling"),
]

COLUMNS = ("case", "preset", "variant", "runs", "converged_pct", "diverged_pct", "circling_pct", "circled_pct",
           "steady_throttle_pct", "unsettled_pct", "circled_before_diverging", "diverged_std", "diverged_stall",
           "diverged_left", "mean_throttle_pct", "circle_period_s", "circle_amplitude_along_cm",
           "circle_amplitude_up_cm", "circles_horizontal", "circles_vertical", "circles_ellipse", "circles_diagonal",
           "circles_counterclockwise",
           "circling_throttle_pct", "throttle_spikes_per_min", "throttle_integral_s", "offset_along_cm",
           "offset_up_cm", "rms_roll_deg", "wall_s",
           *(f"{side}_{what}" for side in ("red", "white", "blue")
             for what in ("refs", "converged_pct", "circling_pct", "diverged_pct")))


def parse_cases(text: str | None) -> list[int]:
    if not text:
        return list(range(len(CASES)))
    try:
        picked = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError([f"--cases {text}: expected indices like 0,3"]) from None
    bad = [i for i in picked if not 0 <= i < len(CASES)]
    if bad:
        raise ConfigError([f"--cases: {bad} outside 0..{len(CASES) - 1}"])
    return picked


def case_job(case: Case, sweep_values: dict[str, Any]):
    """The case as one runner job (``sitl.jobs.SettingJob``): its setting at references drawn in its
    own zero-throttle region."""
    from .sweep import load_sweep_params, resolve_settings, sweep_jobs
    fixed = dict(case.changes)
    values = {**sweep_values, **case.sweep}
    if case.scenario:
        from .scenario import load_scenario
        sc = load_scenario(case.scenario)
        fixed = {**sc.fixed, **fixed}
        values = {**sweep_values, **sc.sweep, **case.sweep}
    job = sweep_jobs(resolve_settings(load_sweep_params(values), [], values, fixed=fixed))[0]
    job.record_trajectory = False               # the rows need the metrics only
    return job


def case_rows(case: Case, sr) -> list[dict[str, Any]]:
    """One dict per row of the table: every preset of the case's flown setting."""
    from .report import summarise
    sides = contour_sides(sr)
    return [{**row, **side_outcomes(sr, g, sides), "case": case.name, "wall_s": sr.wall_s}
            for g, row in zip(sr.groups, summarise(sr))]


def run_cases(cases: list[Case], sweep_values: dict[str, Any], options=None, progress=None,
              on_case: Callable[[int, list[dict[str, Any]]], None] | None = None):
    """Every case through the runner (``sitl.runner``), their chunks side by side; ``on_case(i, rows)``
    as each case's last chunk is in. Returns (rows per case in order, None where every run failed;
    the runner's outcome)."""
    from .jobs import join_setting
    from .runner import RunOptions, run
    jobs = [case_job(case, sweep_values) for case in cases]
    rows: list[list[dict[str, Any]] | None] = [None] * len(cases)

    def block_done(b: int, pieces) -> None:
        sr = join_setting(jobs[b], pieces)
        if sr is not None:
            rows[b] = case_rows(cases[b], sr)
            if on_case is not None:
                on_case(b, rows[b])

    outcome = run([job.block(case.name) for case, job in zip(cases, jobs)], options or RunOptions(workers=1),
                  progress=progress, on_block=block_done, keep=False)
    return rows, outcome


def run_case(case: Case, sweep_values: dict[str, Any], progress: Callable[[float], None] | None = None,
             options=None) -> list[dict[str, Any]]:
    """Every chosen preset for one case; one dict per row of the table (``progress``: simulated
    seconds of the case's runs so far; ``options``: the runner's, default in this process)."""
    duration = float({**sweep_values, **case.sweep}.get("duration_s", 100.0))
    bar = (lambda done, total, part: progress(duration * (done + part) / max(total, 1))) if progress else None
    rows, _ = run_cases([case], sweep_values, options, bar)
    return rows[0] or []


def contour_sides(sr) -> Any:
    """Per reference: +1 where zero throttle leaves more updraft than the band (the map's red), -1 where
    it leaves less (blue, hovering needs throttle), 0 in the band (white)."""
    import numpy as np
    from .plant.trim import excess_updraft
    from .wind import steady_wind
    s = sr.setting
    excess = excess_updraft(s.plant, s.aero, steady_wind(s.wind_cfg).components(0.0, *sr.refs))
    band = s.sweep.feasible_band_mps
    return np.where(np.nan_to_num(excess, nan=0.0) > band, 1, np.where(np.nan_to_num(excess, nan=0.0) < -band, -1, 0))


def side_outcomes(sr, g, sides) -> dict[str, Any]:
    """How the outcome follows the side of the zero-throttle contour the reference lies on."""
    cls = sr.metrics["run_class"][g.rows]
    out: dict[str, Any] = {}
    for side, name in ((1, "red"), (0, "white"), (-1, "blue")):
        on = sides == side
        n = int(on.sum())
        out[f"{name}_refs"] = n
        for c in ("converged", "circling", "diverged"):
            out[f"{name}_{c}_pct"] = 100.0 * float((cls[on] == c).sum()) / n if n else math.nan
    return out


def write_rows(rows: list[dict[str, Any]], path: Path, columns: Sequence[str] = COLUMNS) -> None:
    """A study's rows.csv: the given columns, floats to four significant digits."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})


def read_rows(path: Path, columns: Sequence[str] = COLUMNS, study: str = "circling") -> list[dict[str, Any]]:
    """A study's rows.csv back, with a one-line error for a missing file or one of another study."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ConfigError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    if not rows or set(columns) - set(rows[0]):
        raise ConfigError([f"{path}: not a {study}-study rows.csv (expected the columns {', '.join(columns)})"])
    return rows


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def factor_table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown: per case and configuration, the five classes and what the circles look like."""
    def f(v: Any, d: int = 0) -> str:
        x = _num(v)
        return "-" if not math.isfinite(x) else f"{x:.{d}f}"
    lines = ["| case | configuration | conv. | circling | steady thr. | unsettled | div. (std/stall/left) | "
             "circled, then div. | circled at all | mean throttle | circles: period, along x up, h/v | spikes/min |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        label = r["preset"] if r["variant"] == "-" else f"{r['preset']} ({r['variant']})"
        circles = (f"{f(r['circle_period_s'], 1)} s, {f(r['circle_amplitude_along_cm'])} x "
                   f"{f(r['circle_amplitude_up_cm'])} cm, {r['circles_horizontal']}/{r['circles_vertical']}, "
                   f"{r['circles_ellipse']}/{r['circles_diagonal']}"
                   if _num(r["circling_pct"]) > 0 else "-")
        lines.append(f"| {r['case']} | {label} | {f(r['converged_pct'])} % | {f(r['circling_pct'])} % | "
                     f"{f(r['steady_throttle_pct'])} % | {f(r['unsettled_pct'])} % | {f(r['diverged_pct'])} % "
                     f"({r['diverged_std']}/{r['diverged_stall']}/{r['diverged_left']}) | "
                     f"{r['circled_before_diverging']} | {f(r['circled_pct'])} % | {f(r['mean_throttle_pct'], 1)} % | {circles} | {f(r['throttle_spikes_per_min'], 2)} |")
    return lines


def side_table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown: the outcome by the side of the zero-throttle contour the reference lies on."""
    def cell(r: dict[str, Any], side: str) -> str:
        n = int(_num(r[f"{side}_refs"]) or 0)
        if not n:
            return "-"
        return "/".join(f"{_num(r[f'{side}_{c}_pct']):.0f}" for c in ("converged", "circling", "diverged")) + f" ({n})"
    lines = ["| case | configuration | too much updraft (red) | feasible band (white) | too little (blue) |",
             "|---|---|---|---|---|"]
    for r in rows:
        label = r["preset"] if r["variant"] == "-" else f"{r['preset']} ({r['variant']})"
        lines.append(f"| {r['case']} | {label} | {cell(r, 'red')} | {cell(r, 'white')} | {cell(r, 'blue')} |")
    return lines
