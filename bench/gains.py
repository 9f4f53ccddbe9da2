"""Benchmark: the gain map's wall time (`saos study gains`), all cells in one batch, against flying
its cells one sweep each.

Prints the wall time of the full map (6 x 6 position gains x BASE, SAOS (yz), SAOS (xy) x the
references, one batch with per-group gains), its ratio to real time and the cost per controller
tick and plant step (median, p99); and the baseline measured in the same run: a sample of cells
flown as their own batches (the three configurations at those references, as `saos sweep` would
fly one cell), extrapolated to every cell.

    python bench/gains.py [--scenario circling] [--refs 100] [--duration 100] [--sample-cells 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from sitl import gain_study as gs
from sitl.scenario import load_scenario
from sitl.sweep import draw_references, draw_starts, load_sweep_params, resolve_settings, run_setting
from sitl.wind import steady_wind


def _us(values) -> tuple[str, str]:
    a = np.asarray(values, dtype=float) / 1e3
    return f"{np.median(a):.0f} us", f"{np.percentile(a, 99):.0f} us"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="circling")
    ap.add_argument("--refs", type=int, default=100)
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--sample-cells", type=int, default=2, help="cells flown alone for the baseline")
    args = ap.parse_args()
    console = Console(width=170)
    scenario = load_scenario(args.scenario)
    values = {**scenario.sweep, "references": args.refs, "duration_s": args.duration, "presets": "BASE,SAOS",
              "axes": "both"}
    setting = resolve_settings(load_sweep_params(values), [], values, fixed=scenario.fixed)[0]
    sw = setting.sweep
    rng = np.random.default_rng(sw.seed)
    field = steady_wind(setting.wind_cfg)
    refs = draw_references(setting, field, rng)
    starts = draw_starts(setting, field, refs, rng)
    x_gains = z_gains = gs.DEFAULT_GAINS
    y_gain = setting.aircraft.controller.position_gain_per_s[1]
    groups = gs.plan(sw.preset_list(), sw.variants(setting.aircraft), x_gains, z_gains, args.refs, y_gain)
    runs = len(groups) * args.refs

    timings: dict[str, list[int]] = {"control": [], "plant": []}
    t0 = time.perf_counter()
    run_setting(setting, refs, starts, groups=groups, record_trajectory=False, timings=timings)
    wall = time.perf_counter() - t0
    console.print(f"gain map: {len(groups)} groups, {runs} runs, {wall:.1f} s")

    # baseline: a cell at a time (its configurations in one batch), a sample of cells, extrapolated
    cells = [(kx, kz) for kz in z_gains for kx in x_gains]
    pick = np.linspace(0, len(cells) - 1, args.sample_cells).round().astype(int)
    base_wall = 0.0
    base_timings: dict[str, list[int]] = {"control": [], "plant": []}
    for i in pick:
        kx, kz = cells[i]
        one = [g for g in groups if g.position_gain_per_s[0] == kx and g.position_gain_per_s[2] == kz]
        for k, g in enumerate(one):
            g.rows = slice(k * args.refs, (k + 1) * args.refs)
        t1 = time.perf_counter()
        run_setting(setting, refs, starts, groups=one, record_trajectory=False, timings=base_timings)
        base_wall += time.perf_counter() - t1
    baseline = base_wall / len(pick) * len(cells)

    sim_seconds = runs * args.duration
    table = Table(title=f"saos study gains, scenario {args.scenario}: {len(x_gains)} x {len(z_gains)} gains x "
                        f"{len(groups) // len(cells)} configurations x {args.refs} references x {args.duration:g} s "
                        f"({runs} runs; plant {sw.sim.plant_rate_hz:g} Hz, controller "
                        f"{setting.aircraft.controller.rate_hz:g} Hz)")
    for col in ("what", "wall", "real-time ratio", "tick median", "tick p99", "vs baseline"):
        table.add_column(col, justify="right" if col != "what" else "left")
    table.add_row("gain map: every cell in one batch", f"{wall:.1f} s", f"{sim_seconds / wall:.0f}x", "", "",
                  f"{baseline / wall:.1f}x faster")
    for name, t in (("controller tick", timings["control"]), ("plant step", timings["plant"])):
        table.add_row(f"  {name} (N = {runs})", "", "", *_us(t), "")
    table.add_row(f"baseline: one cell per batch ({len(pick)} of {len(cells)} cells flown, extrapolated)",
                  f"{baseline:.0f} s", f"{sim_seconds / baseline:.0f}x", "", "", "1.0x")
    for name, t in (("controller tick", base_timings["control"]), ("plant step", base_timings["plant"])):
        table.add_row(f"  {name} (N = {len(groups) // len(cells) * args.refs})", "", "", *_us(t), "")
    console.print(table)


if __name__ == "__main__":
    main()
