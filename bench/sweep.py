"""Benchmark: the full default ablation of `saos sweep` (6 presets x 300 references x 100 s), on each plant and on 1, 2, 4 workers.

Prints, per plant (point mass, 6-DOF), the wall time and its ratio to real time, the cost per
controller tick (controller, sensors and observers for all rows) and per plant step (wind, plant,
sensors), median and p99; the 6-DOF's cost as a ratio to the point mass's measured in the same run;
and the baseline: the point-mass code flying the runs one at a time (batch of 1) on a sample,
extrapolated to the whole ablation. Target: <= 120 s on this 2-core machine, goal 60 s.

Also the point mass in a gridded copy of the analytic tunnel (sampled every ``--grid-spacing`` m, NaN in
the solid and the wake, as a CFD export of the same flow; the same references and starts): its wall
time against the analytic field's, target within 1.5x, and how many runs end with another verdict.

Then the runner (sitl/runner.py) on the same ablation: flown with 1 worker (in this process, one
batch) and with 2 and 4 worker processes of an embedded Dask LocalCluster (default split: one chunk
per worker), interleaved and repeated (``--repeat``), wall median and p99, the speed-up against 1
worker (target: >= 1.35x with 2 workers on the 2-core machine) and whether every run came out
identical to the one-batch run; Dask's own cost per chunk (median and p99 of the gaps between empty
chunks through the runner; a real chunk's result size and pickling time); what one chunk costs
against its size (CPU time, and the controller tick and plant step median and p99: the batch step's
cost is mostly per tick); and from those costs what a cluster of k cores should give.

    python bench/sweep.py [--refs 300] [--duration 100] [--plants point_mass,sixdof] [--sample 6]
                          [--grid-spacing 0.05 (0: no gridded run)] [--workers 1,2,4] [--repeat 3]
                          [--sizes 300,150,75,38,19,10,5] [--only plants|workers]

Every flight's CPU time (its thread's) is measured beside its wall time: on a machine that other work
loads, the walls say what this machine gave, the CPU times what its cores would give when idle; the
load average is printed with the tables.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import pickle
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from distributed import LocalCluster
from rich.table import Table

from sitl.jobs import fly_setting
from sitl.runner import Block, RunOptions, run
from sitl.sweep import draw_references, draw_starts, load_sweep_params, resolve_settings, run_setting, run_sweep, sweep_jobs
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
    ap.add_argument("--workers", default="1,2,4", help="worker processes for the runner (1: in process, no Dask; "
                                                       "the first is the baseline)")
    ap.add_argument("--repeat", type=int, default=3, help="flights of the ablation per worker count, interleaved")
    ap.add_argument("--sizes", default="300,150,75,38,19,10,5", help="references per chunk, flown alone")
    ap.add_argument("--noop-chunks", type=int, default=40)
    ap.add_argument("--only", choices=("plants", "workers"), help="one part of the benchmark")
    args = ap.parse_args()
    console = Console(width=160)
    if args.only != "workers":
        plants(args, console)
    if args.only != "plants":
        workers(args, console)


def plants(args, console: Console) -> None:
    models = [m.strip() for m in args.plants.split(",") if m.strip()]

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


def _identical(a, b) -> bool:
    for sa, sb in zip(a.settings, b.settings):
        for key, v in sa.metrics.items():
            v, w = np.asarray(v), np.asarray(sb.metrics[key])
            if not (np.array_equal(v, w, equal_nan=True) if v.dtype.kind == "f" else np.array_equal(v, w)):
                return False
    return len(a.settings) == len(b.settings)


def _noop(payload, lo, hi, progress=None):
    return lo


def _s(values) -> tuple[str, str]:
    a = np.asarray(values, dtype=float)
    return f"{np.median(a):.1f} s", f"{np.percentile(a, 99):.1f} s"


def workers(args, console: Console) -> None:
    """The runner on the default ablation: 1, 2, 4 workers; Dask's cost per chunk; a chunk against its size."""
    cores = os.cpu_count() or 1
    load0 = os.getloadavg()
    console.print(f"{cores} cores; load average at the start {load0[0]:.2f} (1 min), {load0[1]:.2f} (5 min)")
    values = {"references": args.refs, "duration_s": args.duration}
    settings = resolve_settings(load_sweep_params(values), [], values)
    runs = len(settings[0].sweep.preset_list()) * args.refs
    run_seconds = runs * args.duration
    counts = [int(v) for v in args.workers.split(",")]
    loads = [load0[0]]

    # 1. the ablation on 1, 2, 4 workers, interleaved (1, 2, 4, 1, 2, 4, ...): a burst of other load
    # falls on every count alike
    flown: dict[int, list[tuple[float, float, object, bool]]] = {w: [] for w in counts}
    reference = None
    for r in range(max(args.repeat, 1)):
        for w in counts:
            t0 = time.perf_counter()
            result = run_sweep(settings, RunOptions(workers=w))
            wall = time.perf_counter() - t0
            if reference is None:
                reference = result
            cpu = sum(sr.cpu_s for sr in result.settings)
            flown[w].append((wall, cpu, result.outcome, _identical(reference, result)))
            loads.append(os.getloadavg()[0])
            console.print(f"[{r + 1}/{args.repeat}] {w} worker(s): {wall:.1f} s wall, chunks' CPU {cpu:.1f} s "
                          f"({result.outcome.chunks} chunks, start-up {result.outcome.startup_s:.2f} s)")

    # 2. Dask's own cost per chunk, on a running two-worker cluster: the gaps between empty chunks
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)
    try:
        options = RunOptions(scheduler=cluster.scheduler_address, chunk=1)
        run([Block(_noop, None, 4)], options)                    # warm: the workers import the package
        job = sweep_jobs(settings)[0]
        block = job.block()
        arrived: list[float] = []
        run([Block(_noop, block.payload, args.noop_chunks)], options,
            on_piece=lambda b, lo, hi, piece: arrived.append(time.perf_counter()))
    finally:
        cluster.close()
    gaps_ms = 1000.0 * np.diff(arrived)
    piece = fly_setting(job, 0, 10)
    t0 = time.perf_counter()
    blob = pickle.dumps(piece, protocol=5)
    pickle_ms = 1000.0 * (time.perf_counter() - t0)
    per_ref_mb = len(blob) / 10 / 1e6

    # 3. one chunk against its size, in this process: CPU time, and the cost per tick
    sizes = sorted({min(int(v), args.refs) for v in args.sizes.split(",")}, reverse=True)
    cost = {}
    for c in sizes:
        timings: dict[str, list[int]] = {"control": [], "plant": []}
        t0 = time.perf_counter()
        sr = run_setting(job.setting, job.refs[:, :c], job.starts[:, :c], timings=timings)
        cost[c] = (sr.cpu_s, time.perf_counter() - t0, timings)
        loads.append(os.getloadavg()[0])
        console.print(f"chunk of {c} references: CPU {sr.cpu_s:.1f} s, wall {cost[c][1]:.1f} s")
    load1 = os.getloadavg()
    loads.append(load1[0])
    loaded = max(loads) > 0.5
    note = (f" - the machine was loaded by other work (1-min load average {min(loads):.1f} .. {max(loads):.1f} over the "
            "phases): the walls are slower than its cores can give; the CPU columns less so" if loaded else "")

    base = counts[0]
    base_wall = float(np.median([f[0] for f in flown[base]]))
    base_cpu = float(np.median([f[1] for f in flown[base]]))
    table = Table(title=f"saos sweep on the runner, default ablation: {runs} runs x {args.duration:g} s, point mass, "
                        f"{args.repeat} flight(s) per row{note}")
    for col in ("workers", "chunks", "wall median", "wall p99", "start-up", "throughput", "speed-up (wall)",
                "chunks' CPU", "wall on idle cores", "speed-up (idle cores)", "identical runs"):
        table.add_column(col, justify="right")
    for w, flights in flown.items():
        wall = float(np.median([f[0] for f in flights]))
        cpu = float(np.median([f[1] for f in flights]))
        start = float(np.median([f[2].startup_s for f in flights]))
        idle = start + cpu / min(w, cores)
        med, p99 = _s([f[0] for f in flights])
        table.add_row(str(w) + (" (in process)" if w == 1 else " (LocalCluster)"), str(flights[0][2].chunks), med, p99,
                      f"{start:.2f} s", f"{run_seconds / wall:.0f} run-s/s", f"{base_wall / wall:.2f}x", f"{cpu:.1f} s",
                      f"{idle:.1f} s", f"{base_cpu / idle:.2f}x", "yes" if all(f[3] for f in flights) else "NO")
    console.print(table)
    console.print("wall on idle cores = start-up + the chunks' CPU time shared by min(workers, cores) cores")
    if 2 in flown and base != 2:
        wall2 = float(np.median([f[0] for f in flown[2]]))
        cpu2 = float(np.median([f[1] for f in flown[2]]))
        start2 = float(np.median([f[2].startup_s for f in flown[2]]))
        console.print(f"2 workers against {base}: {base_wall / wall2:.2f}x measured (wall medians), "
                      f"{base_cpu / (start2 + cpu2 / min(2, cores)):.2f}x on idle cores (target >= 1.35x)"
                      + (f"; load average {min(loads):.1f} .. {max(loads):.1f}" if loaded else ""))

    over = Table(title="Dask's own cost per chunk (a running 2-worker LocalCluster)")
    for col in ("what", "median", "p99"):
        over.add_column(col, justify="right" if col != "what" else "left")
    over.add_row(f"{args.noop_chunks} chunks that do nothing through the runner: the gap between two arriving "
                 "(the payload on the workers)", f"{np.median(gaps_ms):.1f} ms", f"{np.percentile(gaps_ms, 99):.1f} ms")
    over.add_row("a chunk's result per reference (6 runs, trajectories at 10 Hz)", f"{per_ref_mb:.2f} MB", "")
    over.add_row("pickling a 10-reference chunk's result", f"{pickle_ms:.1f} ms", "")
    console.print(over)

    whole = cost[args.refs][0] if args.refs in cost else base_cpu
    sizes_table = Table(title=f"one chunk against its size (6 presets x k references x {args.duration:g} s, "
                              "in process)")
    for col in ("references k", "runs", "CPU", "wall", "CPU per run", "CPU against k/M of the whole batch",
                "controller tick median", "p99", "plant step median", "p99"):
        sizes_table.add_column(col, justify="right")
    for c in sizes:
        cpu, wall, timings = cost[c]
        sizes_table.add_row(str(c), str(6 * c), f"{cpu:.2f} s", f"{wall:.2f} s", f"{1000 * cpu / (6 * c):.1f} ms",
                            f"{cpu / (whole * c / args.refs):.2f}x", *_us(timings["control"]), *_us(timings["plant"]))
    console.print(sizes_table)

    # projection: k idle cores, default split (one chunk per core: M / k references), a chunk's CPU cost
    # interpolated in its size
    ks = np.array(sorted(cost))
    vs = np.array([cost[k][0] for k in ks])
    start = max(float(np.median([f[2].startup_s for f in fl])) for fl in flown.values())
    per_chunk_ms = float(np.median(gaps_ms))
    proj = Table(title="what a cluster of k idle cores should give on this ablation (from the chunks' CPU costs "
                       f"above; +{start:.1f} s start-up, +{per_chunk_ms:.0f} ms per chunk)")
    for col in ("cores k", "references per chunk", "chunks", "wall", "speed-up against 1 core"):
        proj.add_column(col, justify="right")
    for k in (1, 2, 4, 8, 16, 32, 64):
        per = max(math.ceil(args.refs / k), 1)
        chunks = math.ceil(args.refs / per)
        c_cost = float(np.interp(per, ks, vs)) if per >= ks[0] else float(vs[0])
        wall = (start if k > 1 else 0.0) + math.ceil(chunks / k) * (c_cost + per_chunk_ms / 1000.0)
        proj.add_row(str(k), str(per), str(chunks), f"{wall:.1f} s", f"{whole / wall:.1f}x")
    console.print(proj)
    console.print(f"load average at the end {load1[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()
