"""Benchmark: the runner (sitl/runner.py) on the full default ablation of `saos sweep`, in process and on Dask.

Prints, in one run on this machine:
1. the full default ablation (6 presets x 300 references x 100 s, 1800 runs, point mass) flown with 1
   worker (in this process, one batch) and with 2 and 4 worker processes of an embedded LocalCluster
   (default split: one chunk per worker), wall time (with the cluster's start-up), throughput in
   simulated run-seconds per wall second, the speed-up against 1 worker (target: >= 1.35x with 2
   workers on the 2-core machine), and whether every run came out identical to the one-batch run;
2. the Dask overhead per chunk: the round trip of chunks that do nothing (scheduling, the payload
   already on the worker), and the size and pickling time of a real chunk's result;
3. what one chunk costs against its size (references per chunk, flown alone in this process): the
   batch step has a fixed cost per tick, so a chunk of k references costs more than k/M of the whole;
   and from those costs what a cluster of k cores should give on this ablation.

Every flight's CPU time (its thread's) is measured beside its wall time: on a machine that other work
loads, the walls say what this machine gave, the CPU times what its cores would give when idle.

    python bench/runner.py [--refs 300] [--duration 100] [--workers 1,2,4] [--sizes 300,150,75,38,19,10]

The load average is printed at the start and the end: numbers taken while other work loads the
machine are slower than its cores can give, and the table says so.
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from sitl.jobs import fly_setting
from sitl.runner import Block, RunOptions, run
from sitl.sweep import load_sweep_params, resolve_settings, run_sweep, sweep_jobs


def _noop(payload, lo, hi, progress=None):
    return lo


def _identical(a, b) -> bool:
    for sa, sb in zip(a.settings, b.settings):
        for key, v in sa.metrics.items():
            v, w = np.asarray(v), np.asarray(sb.metrics[key])
            if not (np.array_equal(v, w, equal_nan=True) if v.dtype.kind == "f" else np.array_equal(v, w)):
                return False
    return len(a.settings) == len(b.settings)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refs", type=int, default=300)
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--workers", default="1,2,4", help="worker processes to time (1: in process, no Dask)")
    ap.add_argument("--sizes", default="300,150,75,38,19,10,5", help="references per chunk to time alone")
    ap.add_argument("--noop-chunks", type=int, default=40)
    args = ap.parse_args()
    console = Console(width=160)
    load0 = os.getloadavg()
    console.print(f"{os.cpu_count()} cores; load average at the start {load0[0]:.2f} (1 min), {load0[1]:.2f} (5 min)")
    values = {"references": args.refs, "duration_s": args.duration}
    settings = resolve_settings(load_sweep_params(values), [], values)
    runs = len(settings[0].sweep.preset_list()) * args.refs
    run_seconds = runs * args.duration

    # 1. the ablation on 1, 2, 4 workers
    loads = [load0[0]]                  # the 1-min load average after every phase
    flown = {}
    reference = None
    for w in (int(v) for v in args.workers.split(",")):
        t0 = time.perf_counter()
        result = run_sweep(settings, RunOptions(workers=w))
        wall = time.perf_counter() - t0
        if reference is None:
            reference = result
        cpu = sum(sr.cpu_s for sr in result.settings)
        flown[w] = (wall, result.outcome, _identical(reference, result), cpu)
        loads.append(os.getloadavg()[0])
        console.print(f"{w} worker(s): {wall:.1f} s wall, chunks' CPU {cpu:.1f} s ({result.outcome.chunks} chunks, "
                      f"start-up {result.outcome.startup_s:.1f} s)")
    base_wall, _, _, base_cpu = next(iter(flown.values()))

    # 2. Dask's own cost per chunk, on a running two-worker cluster
    import logging

    from distributed import LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)
    try:
        options = RunOptions(scheduler=cluster.scheduler_address, chunk=1)
        run([Block(_noop, None, 4)], options)                    # warm: the workers import the package
        job = sweep_jobs(settings)[0]
        block = job.block()
        t0 = time.perf_counter()
        noop = run([Block(_noop, block.payload, args.noop_chunks)], options)
        noop_wall = time.perf_counter() - t0 - noop.startup_s
    finally:
        cluster.close()
    per_chunk_ms = 1000.0 * noop_wall / args.noop_chunks         # the pipeline's pace: one empty chunk per this
    piece = fly_setting(job, 0, 10)
    t0 = time.perf_counter()
    blob = pickle.dumps(piece, protocol=5)
    pickle_ms = 1000.0 * (time.perf_counter() - t0)
    per_ref_mb = len(blob) / 10 / 1e6

    # 3. one chunk against its size, in this process (CPU time of the flight: what a free core needs)
    sizes = [min(int(v), args.refs) for v in args.sizes.split(",")]
    cost = {}
    for c in sizes:
        if c == args.refs and 1 in flown:            # the whole batch: flown above
            cost[c] = (flown[1][3], flown[1][0])
            continue
        t0 = time.perf_counter()
        sr = fly_setting(job, 0, c)
        cost[c] = (sr.cpu_s, time.perf_counter() - t0)
        loads.append(os.getloadavg()[0])
        console.print(f"chunk of {c} references: CPU {cost[c][0]:.1f} s, wall {cost[c][1]:.1f} s")
    load1 = os.getloadavg()
    cores = os.cpu_count() or 1

    loads.append(load1[0])
    loaded = max(loads) > 0.5
    note = (f" - the machine was loaded by other work (1-min load average {min(loads):.1f} .. {max(loads):.1f} over the "
            "phases): the walls are slower than its cores can give; the CPU columns less so" if loaded else "")
    table = Table(title=f"saos sweep, default ablation: {runs} runs x {args.duration:g} s, point mass{note}")
    for col in ("workers", "chunks", "wall", "of which start-up", "throughput", "speed-up (wall)", "chunks' CPU",
                "wall on idle cores", "speed-up (idle cores)", "identical runs"):
        table.add_column(col, justify="right")
    for w, (wall, outcome, same, cpu) in flown.items():
        idle = outcome.startup_s + cpu / min(w, cores)
        table.add_row(str(w) + (" (in process)" if w == 1 else " (LocalCluster)"), str(outcome.chunks), f"{wall:.1f} s",
                      f"{outcome.startup_s:.1f} s", f"{run_seconds / wall:.0f} run-s/s", f"{base_wall / wall:.2f}x",
                      f"{cpu:.1f} s", f"{idle:.1f} s", f"{base_cpu / idle:.2f}x", "yes" if same else "NO")
    console.print(table)
    console.print("wall on idle cores = start-up + the chunks' CPU time shared by min(workers, cores) cores")
    if 2 in flown:
        wall2, outcome2, _, cpu2 = flown[2]
        console.print(f"2 workers against 1: {base_wall / wall2:.2f}x measured, "
                      f"{base_cpu / (outcome2.startup_s + cpu2 / min(2, cores)):.2f}x on idle cores (target >= 1.35x)"
                      + (f"; load average {min(loads):.1f} .. {max(loads):.1f}" if loaded else ""))

    over = Table(title="Dask's own cost per chunk (a running 2-worker LocalCluster)")
    over.add_column("what")
    over.add_column("cost", justify="right")
    over.add_row(f"{args.noop_chunks} chunks that do nothing, one after another through the runner (wall / chunks; "
                 "the payload on the workers)", f"{per_chunk_ms:.1f} ms")
    over.add_row("a chunk's result per reference (6 runs, trajectories at 10 Hz)", f"{per_ref_mb:.2f} MB")
    over.add_row("pickling a 10-reference chunk's result", f"{pickle_ms:.1f} ms")
    console.print(over)

    sizes_table = Table(title=f"one chunk against its size (6 presets x k references x {args.duration:g} s, "
                              "in process)")
    for col in ("references k", "runs", "CPU", "wall", "CPU per run", "CPU against k/M of the whole batch"):
        sizes_table.add_column(col, justify="right")
    whole = cost[args.refs][0] if args.refs in cost else base_cpu
    for c in sizes:
        sizes_table.add_row(str(c), str(6 * c), f"{cost[c][0]:.2f} s", f"{cost[c][1]:.2f} s",
                            f"{1000 * cost[c][0] / (6 * c):.1f} ms", f"{cost[c][0] / (whole * c / args.refs):.2f}x")
    console.print(sizes_table)

    # projection: k idle cores, default split (one chunk per core: M / k references), a chunk's CPU
    # cost interpolated in its size
    ks = np.array(sorted(cost))
    vs = np.array([cost[k][0] for k in ks])
    start = max(o.startup_s for _, o, _, _ in flown.values())
    proj = Table(title="what a cluster of k idle cores should give on this ablation (from the chunks' CPU costs "
                       f"above; +{start:.0f} s start-up, +{per_chunk_ms:.0f} ms per chunk)")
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
