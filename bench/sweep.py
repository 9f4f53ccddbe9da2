"""Benchmark: the full default ablation of `saos sweep` (6 presets x 300 references x 100 s), on each plant.

Prints, per plant (point mass, 6-DOF), the wall time and its ratio to real time, the cost per
controller tick (controller, sensors and observers for all rows) and per plant step (wind, plant,
sensors), median and p99; the 6-DOF's cost as a ratio to the point mass's measured in the same run;
and the baseline: the point-mass code flying the runs one at a time (batch of 1) on a sample,
extrapolated to the whole ablation. Target: <= 120 s on this 2-core machine, goal 60 s.

Also the point mass in a gridded copy of the analytic tunnel (sampled every ``--grid-spacing`` m, NaN in
the solid and the wake, as a CFD export of the same flow; the same references and starts): its wall
time against the analytic field's, target within 1.5x, and how many runs end with another verdict.

    python bench/sweep.py [--refs 300] [--duration 100] [--plants point_mass,sixdof] [--sample 6]
                          [--grid-spacing 0.05 (0: no gridded run)]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from sitl.sweep import draw_references, draw_starts, load_sweep_params, resolve_settings, run_setting
from sitl.wind import steady_wind
from sitl.wind.gridded import tabulate, write_npz

GRID_EXTENT_NED_M = ((-1.0, 3.0), (-0.8, 0.8), (-4.5, 0.0))    # the bundled tunnel's flyable part, and around it


def _us(values) -> tuple[str, str]:
    a = np.asarray(values, dtype=float) / 1e3
    return f"{np.median(a):.0f} us", f"{np.percentile(a, 99):.0f} us"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refs", type=int, default=300)
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--sample", type=int, default=6, help="runs flown one at a time for the baseline")
    ap.add_argument("--sample-duration", type=float, default=20.0)
    ap.add_argument("--plants", default="point_mass,sixdof", help="plant models to time, the first is the reference")
    ap.add_argument("--grid-spacing", type=float, default=0.05, help="spacing of the gridded copy [m] (0: none)")
    args = ap.parse_args()
    models = [m.strip() for m in args.plants.split(",") if m.strip()]
    console = Console(width=160)

    params = load_sweep_params({"references": args.refs, "duration_s": args.duration})
    setting = resolve_settings(params, [])[0]
    rng = np.random.default_rng(params.seed)
    field = steady_wind(setting.wind_cfg)
    refs = draw_references(setting, field, rng)
    starts = draw_starts(setting, field, refs, rng)
    runs = len(params.preset_list()) * args.refs

    measured = {}
    for model in models:
        values = {"references": args.refs, "duration_s": args.duration, "sim.plant_model": model}
        s_model = resolve_settings(load_sweep_params(values), [], values)[0]
        timings: dict[str, list[int]] = {"control": [], "plant": []}
        t0 = time.perf_counter()
        result = run_setting(s_model, refs, starts, timings=timings)
        measured[model] = (time.perf_counter() - t0, timings, result)
        console.print(f"{model}: {measured[model][0]:.1f} s")

    gridded = None
    if args.grid_spacing > 0:
        h = args.grid_spacing
        with tempfile.TemporaryDirectory() as tmp:
            axes = tuple(np.round(np.arange(lo, hi + h / 2, h), 9) for lo, hi in GRID_EXTENT_NED_M)
            write_npz(tabulate(field, axes), Path(tmp) / "tunnel.npz")
            (Path(tmp) / "tunnel.yaml").write_text("type: grid\ngrid:\n  path: tunnel.npz\n")
            values = {"references": args.refs, "duration_s": args.duration, "wind": str(Path(tmp) / "tunnel.yaml")}
            s_grid = resolve_settings(load_sweep_params(values), [], values)[0]
            timings = {"control": [], "plant": []}
            t0 = time.perf_counter()
            result = run_setting(s_grid, refs, starts, timings=timings)
            gridded = (time.perf_counter() - t0, timings, result)
        console.print(f"point_mass in the {h:g} m gridded copy: {gridded[0]:.1f} s")

    # baseline: one run at a time, same code, a sample of references x presets, shorter flights
    single = load_sweep_params({"references": 1, "duration_s": args.sample_duration, "presets": "BASE"})
    sample_wall, sample_runs = 0.0, 0
    presets = params.preset_list()
    for k in range(args.sample):
        s1 = resolve_settings(single, [])[0]
        s1.sweep = load_sweep_params({"references": 1, "duration_s": args.sample_duration,
                                      "presets": presets[k % len(presets)]})
        j = k % args.refs
        t1 = time.perf_counter()
        run_setting(s1, refs[:, j:j + 1], starts[:, j:j + 1])
        sample_wall += time.perf_counter() - t1
        sample_runs += 1
    per_run_second = sample_wall / (sample_runs * args.sample_duration)
    baseline_wall = per_run_second * runs * args.duration

    table = Table(title=f"saos sweep: {len(presets)} presets x {args.refs} references x {args.duration:g} s "
                        f"({runs} runs, plant {params.sim.plant_rate_hz:g} Hz, controller "
                        f"{setting.aircraft.controller.rate_hz:g} Hz)")
    for col in ("what", "wall", "real-time ratio", "tick median", "tick p99", "vs baseline", f"vs {models[0]}"):
        table.add_column(col, justify="right" if col != "what" else "left")
    sim_seconds = runs * args.duration
    ref_wall, ref_timings, _ = measured[models[0]]
    ref_plant = np.median(ref_timings["plant"])
    for model, (wall, timings, result) in measured.items():
        ctrl_med, ctrl_p99 = _us(timings["control"])
        plant_med, plant_p99 = _us(timings["plant"])
        table.add_row(f"{model}: batched ablation (all runs at once)", f"{wall:.1f} s", f"{sim_seconds / wall:.0f}x",
                      "", "", f"{baseline_wall / wall:.1f}x faster", f"{wall / ref_wall:.2f}x")
        table.add_row("  controller tick (N = %d)" % runs, "", "", ctrl_med, ctrl_p99, "", "")
        table.add_row("  plant step (N = %d)" % runs, "", "", plant_med, plant_p99, "",
                      f"{np.median(timings['plant']) / ref_plant:.2f}x")
        diverged = result.metrics["diverged"].mean()
        console.print(f"{model}: runs diverged {100 * diverged:.0f} % (frozen rows still cost a full step)")
    if gridded is not None and "point_mass" in measured:
        wall, timings, result = gridded
        a_wall, a_timings, a_result = measured["point_mass"]
        table.add_row(f"point_mass in the {args.grid_spacing:g} m gridded copy of the tunnel", f"{wall:.1f} s",
                      f"{sim_seconds / wall:.0f}x", "", "", f"{baseline_wall / wall:.1f}x faster",
                      f"{wall / ref_wall:.2f}x")
        for part in ("control", "plant"):
            med, p99 = _us(timings[part])
            table.add_row(f"  {'controller tick' if part == 'control' else 'plant step'}, gridded", "", "", med, p99,
                          "", f"{np.median(timings[part]) / np.median(a_timings[part]):.2f}x analytic")

        def verdict(r):
            return np.where(r.metrics["converged"], 1, np.where(r.metrics["diverged"], -1, 0))
        differ = int((verdict(result) != verdict(a_result)).sum())
        console.print(f"gridded copy against the analytic field: {wall / a_wall:.2f}x its wall time (target <= 1.5x); "
                      f"{differ} of {runs} runs end with another verdict; converged "
                      f"{100 * result.metrics['converged'].mean():.1f} % vs {100 * a_result.metrics['converged'].mean():.1f}"
                      f" %, diverged {100 * result.metrics['diverged'].mean():.1f} % vs "
                      f"{100 * a_result.metrics['diverged'].mean():.1f} %")
    table.add_row(f"baseline: point mass, one run at a time ({sample_runs} x {args.sample_duration:g} s sampled, "
                  "extrapolated)", f"{baseline_wall:.0f} s", f"{sim_seconds / baseline_wall:.0f}x", "", "", "1.0x", "")
    console.print(table)
    console.print("target: <= 120 s (goal 60 s); measured " + ", ".join(f"{m} {w:.1f} s" for m, (w, _, _) in measured.items()))


if __name__ == "__main__":
    main()
