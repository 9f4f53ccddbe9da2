"""Benchmark: the full default ablation of `saos sweep` (6 presets x 300 references x 100 s), on each plant.

Prints, per plant (point mass, 6-DOF), the wall time and its ratio to real time, the cost per
controller tick (controller, sensors and observers for all rows) and per plant step (wind, plant,
sensors), median and p99; the 6-DOF's cost as a ratio to the point mass's measured in the same run;
and the baseline: the point-mass code flying the runs one at a time (batch of 1) on a sample,
extrapolated to the whole ablation. Target (issue 3): <= 120 s on this 2-core machine, goal 60 s.

    python bench/sweep.py [--refs 300] [--duration 100] [--plants point_mass,sixdof] [--sample 6]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from sitl.sweep import draw_references, draw_starts, load_sweep_params, resolve_settings, run_setting
from sitl.wind import steady_wind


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
    table.add_row(f"baseline: point mass, one run at a time ({sample_runs} x {args.sample_duration:g} s sampled, "
                  "extrapolated)", f"{baseline_wall:.0f} s", f"{sim_seconds / baseline_wall:.0f}x", "", "", "1.0x", "")
    console.print(table)
    console.print("target: <= 120 s (goal 60 s); measured " + ", ".join(f"{m} {w:.1f} s" for m, (w, _, _) in measured.items()))


if __name__ == "__main__":
    main()
