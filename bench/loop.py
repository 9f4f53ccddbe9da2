"""Benchmark: the companion's loop timing and telemetry-to-setpoint latency against `saos sitl` on loopback.

The simulated autopilot runs in its own process (as on a real link); the companion, engaged, flies it:
- period error (tick lateness against its deadline, and tick-to-tick interval error) at 100, 200 and
  500 Hz, next to the baseline measured in the same run: the same tick in a naive `time.sleep(period)`
  loop;
- the age of the IMU sample at the moment the setpoint is sent, with the deadline schedule and with
  the telemetry-triggered loop (`loop.trigger: telemetry`).
Targets: p99 period error <= 0.5 ms at 500 Hz; latency p99 <= 1 ms.

    python bench/loop.py [--seconds 8]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from saos_companion.runtime.commands import free_udp_port
from saos_companion.runtime.companion import Companion
from saos_companion.runtime.config import load_companion_config
from saos_companion.runtime.supervisor import State


def companion(port: int, rate: float, trigger: str = "deadline") -> Companion:
    c = Companion(load_companion_config("default", {"link.connection": f"udpin:127.0.0.1:{port}", "rate_hz": rate,
                                                    "engage.mode": "request", "loop.trigger": trigger}))
    c.request_engage()
    end = time.monotonic() + 10
    while c.supervisor.state != State.ENGAGED and time.monotonic() < end:
        c.run(0.5)
    return c


def naive_loop(c: Companion, seconds: float) -> np.ndarray:
    """The baseline: tick, then sleep one period (drifts, and its error is the sleep's)."""
    period = c.period_ns / 1e9
    ticks = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ticks.append(time.monotonic_ns())
        c.tick()
        time.sleep(period)
    return np.diff(np.array(ticks)) / 1e3


def stats(us: np.ndarray) -> tuple[str, str, str]:
    a = np.abs(np.asarray(us, dtype=float))
    return f"{np.median(a):.0f} us", f"{np.percentile(a, 99):.0f} us", f"{a.max():.0f} us"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    args = ap.parse_args()
    console = Console(width=150)
    port = free_udp_port()
    sitl = subprocess.Popen([sys.executable, "-m", "saos_companion.cli", "sitl", "--port", str(port), "--local-port", "0", "--gcs-port", "0",
                             "--quiet"])
    try:
        warm = companion(port, 100.0)     # let the SITL process finish starting before anything is measured
        warm.run(2.0)
        warm.close()
        timing = Table(title="loop timing, engaged, SITL in its own process on loopback")
        for col in ("rate", "scheduler", "interval error p50", "p99", "max", "lateness p99", "overruns",
                    "p99 vs baseline"):
            timing.add_column(col, justify="right" if col not in ("scheduler",) else "left")
        for rate in (100.0, 200.0, 500.0):
            c = companion(port, rate)
            c.stats.period_error_us.clear()
            t0 = time.monotonic_ns()
            c.run(args.seconds)
            late = np.array(c.stats.period_error_us)
            ticks = t0 + np.cumsum(np.r_[0, np.full(len(late) - 1, c.period_ns)]) + late * 1e3
            interval = np.diff(ticks) / 1e3 - c.period_ns / 1e3
            base = naive_loop(c, min(args.seconds, 4.0)) - c.period_ns / 1e3
            ours_p99 = np.percentile(np.abs(interval), 99)
            base_p99 = np.percentile(np.abs(base), 99)
            timing.add_row(f"{rate:g} Hz", "deadline (ours)", *stats(interval), f"{np.percentile(late, 99):.0f} us",
                           str(c.stats.overruns), f"{base_p99 / ours_p99:.1f}x better")
            timing.add_row("", "naive sleep (baseline)", *stats(base), "drifts", "", "1.0x")
            c.close()
        console.print(timing)
        lat = Table(title="telemetry-to-setpoint latency (age of the IMU sample at send), 100 Hz")
        for col in ("scheduler", "p50", "p99", "max"):
            lat.add_column(col, justify="right" if col != "scheduler" else "left")
        for trigger in ("deadline", "telemetry"):
            c = companion(port, 100.0, trigger)
            c.stats.latency_us.clear()
            c.run(args.seconds)
            a = np.array(c.stats.latency_us)
            lat.add_row(trigger, f"{np.median(a) / 1000:.2f} ms", f"{np.percentile(a, 99) / 1000:.2f} ms",
                        f"{a.max() / 1000:.2f} ms")
            c.close()
        console.print(lat)
        console.print("targets: period error p99 <= 0.5 ms at 500 Hz; latency p99 <= 1 ms")
    finally:
        sitl.terminate()
        sitl.wait(timeout=5)


if __name__ == "__main__":
    main()
