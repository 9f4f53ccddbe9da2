"""Benchmark: the companion's loop timing and telemetry-to-setpoint latency against `saos sitl` on loopback.

The simulated autopilot runs in its own process (as on a real link); the companion, engaged, flies it:
- period error (tick lateness against its deadline, and tick-to-tick interval error) at 100, 200 and
  500 Hz, next to the baseline measured in the same run: the same tick in a naive `time.sleep(period)`
  loop;
- the age of the IMU sample at the moment the setpoint is sent, with the deadline schedule and with
  the telemetry-triggered loop (`loop.trigger: telemetry`);
- the live view's cost: interleaved pairs, both logging as ``saos run`` does, without and with the Foxglove
  server and one client in its own process subscribed to every channel (reading; and one that stops
  reading), at 100 and 500 Hz: period error, the tick's duration and the loop thread's CPU time per tick,
  each pair's ratio.
Targets: p99 period error <= 0.5 ms at 500 Hz; latency p99 <= 1 ms; the live view within 10 % of without.

    python bench/loop.py [--seconds 8] [--live-only] [--pairs 8] [--pair-seconds 2]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from saos_companion.runtime.commands import free_udp_port
from saos_companion.runtime.companion import Companion
from saos_companion.runtime.config import load_companion_config
from saos_companion.runtime.supervisor import State


def companion(port: int, rate: float, trigger: str = "deadline", log=None) -> Companion:
    c = Companion(load_companion_config("default", {"link.connection": f"udpin:127.0.0.1:{port}", "rate_hz": rate,
                                                    "engage.mode": "request", "loop.trigger": trigger}), log=log)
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


def _cpu_timed(c: Companion) -> list:
    """The loop thread's own CPU time per tick (the wall-clock tick also counts what the OS gave others)."""
    cpu, raw = [], c.tick

    def tick(now_ns=None):
        t0 = time.thread_time_ns()
        out = raw(now_ns)
        cpu.append(time.thread_time_ns() - t0)
        return out
    c.tick = tick
    return cpu


def live_run(port: int, rate: float, seconds: float, client: str | None) -> dict:
    """One run, logging as ``saos run`` does: engaged, then ``seconds`` measured; ``client``: None (no live
    view), "reading" or "stalled"."""
    from saos_companion.flightlog.writer import FlightLog
    from saos_companion.live.server import LiveServer
    with tempfile.TemporaryDirectory() as d:
        log = FlightLog(Path(d) / "flight.mcap")
        c = companion(port, rate, log=log)
        live = proc = None
        if client is not None:
            live = LiveServer(port=0, post=c.post, configured=c.cfg.reference_ned_m, rate_hz=c.cfg.live.rate_hz)
            c.subscribe(live)
            proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name("live_client.py")), str(live.port)]
                                    + (["--stall"] if client == "stalled" else []))
            end = time.monotonic() + 30
            while not any(ch.has_sinks() for ch in live.channels.values()) and time.monotonic() < end:
                c.run(0.2)                    # flying while the client connects and subscribes
        c.run(1.0)                            # both: the same second before the measurement
        for q in (c.stats.period_error_us, c.stats.tick_us):
            q.clear()
        overruns = c.stats.overruns
        cpu = _cpu_timed(c)
        c.run(seconds)
        c.close()
        published = 0
        if live is not None:
            if client == "stalled":           # else closing would wait for it (LiveServer.close)
                proc.kill()
            live.close()
            proc.kill()
            proc.wait()
            published = live.published
        log.close()
    pe = np.abs(np.array(c.stats.period_error_us))
    return {"p50": np.median(pe), "p99": np.percentile(pe, 99), "max": pe.max(), "tick": np.median(c.stats.tick_us),
            "tick99": np.percentile(c.stats.tick_us, 99), "cpu": np.median(cpu) / 1e3,
            "overruns": c.stats.overruns - overruns, "published": published,
            "engaged": c.supervisor.state == State.ENGAGED}


def live_tables(port: int, pairs: int, seconds: float, console: Console) -> None:
    for rate in (100.0, 500.0):
        t = Table(title=f"the live view's cost at {rate:g} Hz, engaged, logging (as saos run), SITL in its own process; "
                        f"medians of {pairs} interleaved pairs of {seconds:g} s, the client in its own process")
        for col in ("live view", "period error p50", "p99", "max", "tick median", "tick p99", "tick CPU time",
                    "overruns", "published", "tick vs without", "CPU vs without", "p99 vs without"):
            t.add_column(col, justify="right" if col != "live view" else "left")
        for client in ("reading", "stalled"):
            runs = {None: [], client: []}
            for _ in range(pairs):            # interleaved, so that the machine's noise hits both alike
                for k in (None, client):
                    runs[k].append(live_run(port, rate, seconds, k))
            med = {k: {m: float(np.median([r[m] for r in v])) for m in v[0]} for k, v in runs.items()}

            def pair(m: str) -> str:
                d = sorted(100 * (a[m] / b[m] - 1) for a, b in zip(runs[client], runs[None]))
                return f"{float(np.median(d)):+.1f} % ({d[0]:+.0f} .. {d[-1]:+.0f})"
            for k, name in ((None, "without (baseline)"), (client, f"with one client, {client}")):
                r = med[k]
                extra = (pair("tick"), pair("cpu"), pair("p99")) if k is not None else ("", "", "")
                t.add_row(name, f"{r['p50']:.0f} us", f"{r['p99']:.0f} us", f"{r['max']:.0f} us", f"{r['tick']:.0f} us",
                          f"{r['tick99']:.0f} us", f"{r['cpu']:.0f} us", f"{r['overruns']:.0f}",
                          f"{int(sum(x['published'] for x in runs[k]))}", *extra)
            if not all(r["engaged"] for v in runs.values() for r in v):
                console.print("[yellow]a run was not engaged throughout (a failsafe): see the overruns[/]")
        console.print(t)
    console.print("target: tick and period error with the live view and one client within 10 % of without "
                  "(the pair columns: median over the pairs of with / without - 1, and its range)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--live-only", action="store_true", help="only the live view's pairs")
    ap.add_argument("--pairs", type=int, default=8, help="interleaved pairs for the live view")
    ap.add_argument("--pair-seconds", type=float, default=2.0, help="flight measured per run of a pair")
    args = ap.parse_args()
    console = Console(width=170)
    port = free_udp_port()
    sitl = subprocess.Popen([sys.executable, "-m", "saos_companion.cli", "sitl", "--port", str(port), "--local-port", "0", "--gcs-port", "0",
                             "--quiet"])
    try:
        warm = companion(port, 100.0)     # let the SITL process finish starting before anything is measured
        warm.run(2.0)
        warm.close()
        if args.live_only:
            live_tables(port, args.pairs, args.pair_seconds, console)
            return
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
        live_tables(port, args.pairs, args.pair_seconds, console)
    finally:
        sitl.terminate()
        sitl.wait(timeout=5)


if __name__ == "__main__":
    main()
