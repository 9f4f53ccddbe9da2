"""The fidelity study (docs/fidelity.md): does the verdict on the switch hold on the 6-DOF plant?

Every case varies one thing against the default — a realism knob of the simulator or a research
option of the control core — and flies the paper's six presets (both reduced variants of the
switching ones) on both plants, at the same seeded references and starts. References are drawn per
case from that case's own zero-throttle region (a knob such as the propeller's drag moves it), so
within a case every preset and both plants are a paired comparison; across cases they are not.

    python -m sitl.fidelity_study --refs 200 --duration 100 --out fidelity      # on every core (sitl.runner)

writes ``rows.csv`` (one row per case x plant x preset/variant) and prints the tables.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from .plant import PLANT_MODELS

CASES: list[tuple[str, dict[str, Any]]] = [
    ("default", {}),
    ("heading disturbance 4 deg", {"plant.inner_loop.heading_disturbance_deg": 4.0}),
    ("tunnel axis rotated 5 deg", {"wind.ojf_ramp.axis_heading_deg": 5.0}),
    ("turbulence 2 %", {"wind.turbulence.intensity": 0.02}),
    ("sensor latency +30 ms", {"plant.sensors.mocap_latency_s": 0.04, "plant.sensors.imu_latency_s": 0.034,
                               "plant.sensors.air_data_latency_s": 0.04}),
    ("sensor noise x5", {"plant.sensors.mocap_position_noise_m": 0.0025, "plant.sensors.velocity_noise_mps": 0.05,
                         "plant.sensors.attitude_noise_deg": 0.5, "plant.sensors.imu_accel_noise_mps2": 0.25,
                         "plant.sensors.airspeed_noise_mps": 0.5, "plant.sensors.aoa_noise_deg": 3.0}),
    ("no propeller drag", {"plant.propulsion.propeller_drag_coefficient": 0.0}),
    ("allocation frame: heading", {"aircraft.controller.research.allocation_frame": "heading"}),
    ("original's behaviours", {"aircraft.controller.research.anchor_thrust_bounds": True,
                               "aircraft.controller.research.anchor_active_set": True,
                               "aircraft.controller.research.anchor_thrust_from_pitch": True,
                               "aircraft.controller.research.anchor_unit_mass": True}),
    # the 6-DOF's own knobs (the point-mass rows repeat the default, as a check of the pairing)
    ("attitude TC 0.4 s (PX4 default)", {"plant.attitude_loop.roll_time_constant_s": 0.4,
                                         "plant.attitude_loop.pitch_time_constant_s": 0.4}),
    ("heading disturbance 4 deg, heading hold", {"plant.inner_loop.heading_disturbance_deg": 4.0,
                                                 "plant.attitude_loop.yaw_mode": "heading_hold"}),
    # control experiments: the frame the allocation is posed in, where the NED axes are not the wind's
    ("tunnel axis rotated 5 deg, heading frame", {"wind.ojf_ramp.axis_heading_deg": 5.0,
                                                  "aircraft.controller.research.allocation_frame": "heading"}),
    ("heading disturbance 4 deg, heading frame", {"plant.inner_loop.heading_disturbance_deg": 4.0,
                                                  "aircraft.controller.research.allocation_frame": "heading"}),
    # the original's behaviours one at a time (case 8 has all four)
    ("original: thrust bounds in motor units", {"aircraft.controller.research.anchor_thrust_bounds": True}),
    ("original: active-set tolerance 1.0", {"aircraft.controller.research.anchor_active_set": True}),
    ("original: thrust = g sin(theta) in G", {"aircraft.controller.research.anchor_thrust_from_pitch": True}),
    ("original: unit mass in L, L', D'", {"aircraft.controller.research.anchor_unit_mass": True}),
    # a check of the AoA model's larger gain on the 6-DOF: a stiffer pitch loop (smaller tracking error)
    ("pitch-rate integrator 0.5 (FW_PR_I)", {"plant.attitude_loop.pitch_rate_gains": [0.08, 0.5, 0.50]}),
]
PLANTS = PLANT_MODELS
COLUMNS = ("case", "plant", "preset", "variant", "runs", "converged_pct", "diverged_pct", "diverged_std",
           "diverged_stall", "diverged_left", "mean_std_m", "mean_throttle_pct", "rms_roll_deg", "rms_lateral_mm",
           "reduced_pct", "offset_along_cm", "offset_across_cm", "offset_up_cm", "wall_s")


def case_jobs(values: dict[str, Any], sweep_values: dict[str, Any]) -> list[Any]:
    """One runner job (``sitl.jobs.SettingJob``) per plant for one case, at the same references."""
    from .sweep import load_sweep_params, resolve_settings, sweep_jobs
    scoped = [(k, [v]) for k, v in values.items()]
    base = load_sweep_params(sweep_values)
    jobs = sweep_jobs(resolve_settings(base, scoped + [("sweep.sim.plant_model", list(PLANTS))], sweep_values))
    for job in jobs:
        job.record_trajectory = False           # the rows need the metrics only
    return jobs


def setting_rows(name: str, sr) -> list[dict[str, Any]]:
    """One dict per row of the tables: every preset of one case on one plant."""
    from .report import summarise
    return [{**row, "case": name, "plant": sr.setting.sweep.sim.plant_model, "wall_s": sr.wall_s}
            for row in summarise(sr)]


def run_cases(picked: list[int], sweep_values: dict[str, Any], options=None, progress=None,
              on_rows=None):
    """The picked cases x both plants through the runner (``sitl.runner``); ``on_rows(rows so far)``
    after each case x plant is in. Returns (rows in case and plant order, the runner's outcome)."""
    from .jobs import join_setting
    from .runner import RunOptions, run
    jobs, names = [], []
    for i in picked:
        name, values = CASES[i]
        for job in case_jobs(values, sweep_values):
            jobs.append(job)
            names.append(name)
    rows: dict[int, list[dict[str, Any]]] = {}

    def block_done(b: int, pieces) -> None:
        sr = join_setting(jobs[b], pieces)
        if sr is not None:
            rows[b] = setting_rows(names[b], sr)
            if on_rows is not None:
                on_rows([r for k in sorted(rows) for r in rows[k]])

    blocks = [job.block(f"{name} / {job.setting.sweep.sim.plant_model}") for name, job in zip(names, jobs)]
    outcome = run(blocks, options or RunOptions(workers=1), progress=progress, on_block=block_done, keep=False)
    return [r for k in sorted(rows) for r in rows[k]], outcome


MECHANISM_VARIANTS: list[tuple[str, dict[str, Any]]] = [
    ("point mass", {"sim.plant_model": "point_mass"}),
    ("6-DOF", {"sim.plant_model": "sixdof"}),
    ("6-DOF, no dihedral (Cl_beta 0)", {"sim.plant_model": "sixdof", "plant.sixdof.Cl_beta": 0.0}),
    ("6-DOF, heading hold", {"sim.plant_model": "sixdof", "plant.attitude_loop.yaw_mode": "heading_hold"}),
]


def sideslip_mechanism(refs: int, duration_s: float, seed: int = 1, heading_deg: float = 4.0,
                       out: TextIO | None = None) -> list[dict[str, Any]]:
    """How a heading error becomes roll and lateral drift: with the heading disturbance on, BASE and
    AOS-SW (yz) from trim at the same references; per plant the regression over every controller tick
    (after 5 s, active runs) of the across-wind acceleration, the roll and the roll *tracking error*
    (roll - commanded roll) on the sideslip."""
    out = out or sys.stdout          # looked up per call: a default bound at import keeps a stale stream
    import numpy as np

    from .sweep import draw_references, draw_starts, load_sweep_params, resolve_settings, run_setting
    from .wind import steady_wind
    rows = []
    for label, extra in MECHANISM_VARIANTS:
        sweep_values = {"references": refs, "duration_s": duration_s, "seed": seed, "presets": "BASE,AOS-SW",
                        "axes": "yz", "initial": "trim", **{k: v for k, v in extra.items() if k.startswith("sim.")}}
        vary = [("plant.inner_loop.heading_disturbance_deg", [heading_deg])]
        vary += [(k, [v]) for k, v in extra.items() if not k.startswith("sim.")]
        setting = resolve_settings(load_sweep_params(sweep_values), vary, sweep_values)[0]
        rng = np.random.default_rng(seed)
        field_ = steady_wind(setting.wind_cfg)
        r = draw_references(setting, field_, rng)
        samples: list[np.ndarray] = []

        def probe(tick, flight, samples=samples):
            if tick.t < 5.0 or round(tick.t * 100) % 5:
                return
            s, o = tick.state, flight.plant.outputs
            c, sn = np.cos(flight.headings), np.sin(flight.headings)
            across = -(s.x - flight.ref.position_ned_m[0]) * sn + (s.y - flight.ref.position_ned_m[1]) * c
            a_across = -o.ax * sn + o.ay * c
            samples.append(np.stack([o.sideslip_rad, s.roll, s.roll - flight.cmd[0], across, a_across,
                                     tick.active.astype(float)]))

        result = run_setting(setting, r, draw_starts(setting, field_, r, rng), probes=[probe])
        data = np.stack(samples)                        # (ticks, 6, rows)
        for g in result.groups:
            d = data[:, :, g.rows]
            keep = d[:, 5] > 0.5
            beta, roll, roll_err, across, acc = (np.degrees(d[:, 0][keep]), np.degrees(d[:, 1][keep]),
                                                 np.degrees(d[:, 2][keep]), d[:, 3][keep], d[:, 4][keep])
            def slope(y):
                return float(np.polyfit(beta, y, 1)[0])
            rows.append({"plant": label, "preset": g.preset, "rms_beta_deg": float(np.sqrt(np.mean(beta ** 2))),
                         "rms_roll_deg": float(np.sqrt(np.mean(roll ** 2))),
                         "rms_roll_error_deg": float(np.sqrt(np.mean(roll_err ** 2))),
                         "rms_across_mm": 1000.0 * float(np.sqrt(np.mean(across ** 2))),
                         "accel_per_beta": slope(acc), "roll_per_beta": slope(roll),
                         "roll_error_per_beta": slope(roll_err)})
    out.write("\n### From heading error to roll and lateral drift (heading disturbance "
              f"{heading_deg:g} deg, start in trim, {refs} references x {duration_s:g} s)\n\n"
              "| plant | configuration | RMS sideslip | RMS roll | RMS roll - roll cmd | RMS across | "
              "net across accel / sideslip | roll / sideslip | (roll - cmd) / sideslip |\n|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        out.write(f"| {r['plant']} | {r['preset']} | {r['rms_beta_deg']:.2f} deg | {r['rms_roll_deg']:.2f} deg | "
                  f"{r['rms_roll_error_deg']:.2f} deg | {r['rms_across_mm']:.0f} mm | {r['accel_per_beta']:+.3f} m/s^2/deg | "
                  f"{r['roll_per_beta']:+.2f} | {r['roll_error_per_beta']:+.2f} |\n")
    return rows


def _fmt(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def print_tables(rows: list[dict[str, Any]], out: TextIO | None = None) -> None:
    """One markdown table per case: the presets down, both plants side by side."""
    out = out or sys.stdout
    for case in dict.fromkeys(r["case"] for r in rows):
        out.write(f"\n### {case}\n\n| configuration | plant | conv. | div. (std/stall/left) | RMS roll | RMS lateral | "
                  "|offset| along/across/up | reduced alloc. |\n|---|---|---|---|---|---|---|---|\n")
        for r in (r for r in rows if r["case"] == case):
            label = r["preset"] + (f" ({r['variant']})" if r["variant"] != "-" else "")
            out.write(f"| {label} | {r['plant']} | {r['converged_pct']:.0f} % | {r['diverged_pct']:.0f} % "
                      f"({r['diverged_std']}/{r['diverged_stall']}/{r['diverged_left']}) | {r['rms_roll_deg']:.2f} deg | "
                      f"{r['rms_lateral_mm']:.1f} mm | {r['offset_along_cm']:.1f}/{r['offset_across_cm']:.1f}/"
                      f"{r['offset_up_cm']:.1f} cm | {r['reduced_pct']:.0f} % |\n")


KEY_CONFIGS = (("BASE", "-"), ("AOS-E", "-"), ("AOS-SW", "yz"), ("AOS-E-SW", "yz"), ("AOS-SW", "xy"),
               ("AOS-E-SW", "xy"))


def compact_tables(rows: list[dict[str, Any]], out: TextIO | None = None) -> None:
    """Two tables over every case: converged/diverged, then roll, lateral error and altitude offset,
    for the key configurations on both plants (point mass | 6-DOF in each cell)."""
    out = out or sys.stdout
    index = {(r["case"], r["plant"], r["preset"], r["variant"]): r for r in rows}
    cases = list(dict.fromkeys(r["case"] for r in rows))
    names = ["BASE", "AOS-E", "AOS-SW (yz)", "SAOS (yz)", "AOS-SW (xy)", "SAOS (xy)"]

    def cell(case, preset, variant, fmt):
        parts = []
        for plant in PLANTS:
            r = index.get((case, plant, preset, variant))
            parts.append("-" if r is None else fmt(r))
        return " \\| ".join(parts)

    out.write("\nconverged / diverged [%], point mass \\| 6-DOF\n\n| case | " + " | ".join(names) + " |\n|---|"
              + "---|" * len(names) + "\n")
    for case in cases:
        out.write(f"| {case} | " + " | ".join(
            cell(case, p, v, lambda r: f"{float(r['converged_pct']):.0f}/{float(r['diverged_pct']):.0f}")
            for p, v in KEY_CONFIGS) + " |\n")
    out.write("\nRMS roll [deg] / RMS lateral [mm] of the non-diverged runs, point mass \\| 6-DOF; last column: "
              "SAOS (xy)'s |offset| up [cm]\n\n| case | BASE | AOS-SW (yz) | SAOS (yz) | SAOS (xy) | SAOS (xy) offset up |\n"
              "|---|---|---|---|---|---|\n")
    for case in cases:
        out.write(f"| {case} | " + " | ".join(
            cell(case, p, v, lambda r: f"{float(r['rms_roll_deg']):.2f}/{float(r['rms_lateral_mm']):.0f}")
            for p, v in (("BASE", "-"), ("AOS-SW", "yz"), ("AOS-E-SW", "yz"), ("AOS-E-SW", "xy")))
            + " | " + cell(case, "AOS-E-SW", "xy", lambda r: f"{float(r['offset_up_cm']):.0f}") + " |\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl.fidelity_study", description=__doc__.split("\n")[0])
    parser.add_argument("--refs", type=int, default=200, help="references per case (default %(default)s)")
    parser.add_argument("--duration", type=float, default=100.0, help="seconds per run (default %(default)s)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--aircraft", default="eclipson_c")
    parser.add_argument("--cases", default="", help="comma-separated case numbers (default: all); 0 = default")
    parser.add_argument("--workers", type=int, help="worker processes of the embedded Dask cluster (default: one "
                        "per core; 1: in this process)")
    parser.add_argument("--scheduler", metavar="tcp://HOST:8786", help="fly on an existing Dask cluster")
    parser.add_argument("--chunk", type=int, metavar="N", help="references per chunk (default: one chunk per worker)")
    parser.add_argument("--out", default="fidelity", help="output folder (default %(default)s)")
    parser.add_argument("--mechanism", action="store_true", help="instead of the cases: how a heading error turns "
                        "into roll and lateral drift on each plant (regressions on the sideslip)")
    parser.add_argument("--tables", metavar="CSV", nargs="+", help="instead of flying: the compact tables of "
                        "rows.csv files written before")
    args = parser.parse_args(argv)
    if args.tables:
        try:
            rows = [r for path in args.tables for r in csv.DictReader(Path(path).open(encoding="utf-8"))]
        except OSError as exc:
            print(f"--tables: {exc.filename}: {exc.strerror}", file=sys.stderr)
            return 2
        compact_tables(rows)
        return 0
    if args.mechanism:
        sideslip_mechanism(args.refs, args.duration, args.seed)
        return 0
    from saos_companion.params import ConfigError
    try:
        picked = [int(c) for c in args.cases.split(",") if c.strip()] or list(range(len(CASES)))
        if any(not 0 <= i < len(CASES) for i in picked):
            raise ValueError
    except ValueError:
        print(f"--cases {args.cases}: expected numbers 0..{len(CASES) - 1}", file=sys.stderr)
        return 2
    sweep_values = {"references": args.refs, "duration_s": args.duration, "seed": args.seed, "axes": "both",
                    "aircraft": args.aircraft}
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    from rich.console import Console

    from .commands import chunk_progress, report_outcome, run_options
    from .runner import Interrupted

    def write(rows: list[dict[str, Any]]) -> None:        # after every case x plant: an interruption keeps them
        with (out_dir / "rows.csv").open("w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({k: _fmt(r[k]) for k in COLUMNS})

    console = Console(stderr=True)
    try:
        options = run_options(args)
        with chunk_progress(console, f"{len(picked)} case(s) x {len(PLANTS)} plants") as progress:
            rows, outcome = run_cases(picked, sweep_values, options, progress, on_rows=write)
    except ConfigError as exc:
        print("\n".join(exc.messages), file=sys.stderr)
        return 2
    except Interrupted:
        print(f"interrupted: the rows of the cases that were in are in {out_dir / 'rows.csv'}", file=sys.stderr)
        return 130
    missing = report_outcome(outcome, console)
    write(rows)
    print_tables(rows)
    print(f"\nwrote {out_dir / 'rows.csv'} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
