"""Benchmark: the companion flies a preset against the simulated autopilot for minutes, both flavours
on both plants, over MAVLink frames on simulated time (tests/simflight.py: the SITL's vehicle, its
autopilot logic and the companion on one fake clock, exchanging real MAVLink bytes).

Prints per case: engaged time, failsafes, setpoints sent and accepted, the hover error's median and
p99 over the last minute, the mean throttle, the share of ticks in the reduced allocation, and the
wall time against the simulated time.

    python bench/hover.py [--preset SAOS-F] [--minutes 5]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from simflight import SimFlight  # noqa: E402

from saos_companion.runtime.supervisor import State  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="SAOS-F")
    ap.add_argument("--minutes", type=float, default=5.0)
    args = ap.parse_args()
    console = Console(width=170)
    table = Table(title=f"{args.preset}: {args.minutes:g} min hover per case against the simulated autopilot")
    for col in ("flavour", "plant", "engaged", "failsafes", "setpoints accepted", "error median (last min)",
                "error p99", "mean throttle", "reduced alloc.", "wall / simulated"):
        table.add_column(col, justify="right")
    for flavour in ("px4", "ardupilot"):
        for plant in ("point_mass", "sixdof"):
            f = SimFlight(flavour, sitl={"plant_model": plant}, companion={"preset": args.preset})
            t0 = time.perf_counter()
            f.run(10.0, until=lambda: f.engaged)
            accepted = f.vehicle.setpoints_accepted
            errors, throttle, reduced, engaged, ticks = [], [], [], 0, 0
            seconds = args.minutes * 60.0
            step = 1.0
            for k in range(int(seconds / step)):
                f.run(step)
                engaged += f.engaged
                if k * step >= seconds - 60.0:
                    errors.append(f.error_m())
            for r in f.records:
                if r.output is not None:
                    throttle.append(float(r.output.throttle))
                    reduced.append(int(r.output.record.mode) != 0)
                    ticks += 1
            wall = time.perf_counter() - t0
            failsafes = sum(e.transition is not None and e.transition.after == State.FAILSAFE for e in f.comp.events)
            e = np.asarray(errors)
            table.add_row(flavour, plant, f"{engaged}/{int(seconds / step)} s", str(failsafes),
                          f"{f.vehicle.setpoints_accepted - accepted}", f"{np.median(e):.3f} m",
                          f"{np.percentile(e, 99):.3f} m", f"{100 * np.mean(throttle):.2f} %",
                          f"{100 * np.mean(reduced):.0f} %", f"{wall:.0f} s / {seconds:.0f} s")
            console.print(f"{flavour} {plant}: done in {wall:.0f} s")
    console.print(table)
    console.print("error: distance from the reference in force; a preset that floats its height (SAOS-F) sits "
                  "up to its float band above or below it")


if __name__ == "__main__":
    main()
