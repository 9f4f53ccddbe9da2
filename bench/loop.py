"""Benchmark: the companion's loop timing and telemetry-to-setpoint latency against `saos sitl` on loopback.

The simulated autopilot runs in its own process (as on a real link); the companion, engaged, flies it:
- period error (tick lateness against its deadline, and tick-to-tick interval error) at 100, 200 and
  500 Hz, next to the baseline measured in the same run: the same tick in a naive `time.sleep(period)`
  loop;
- the age of the IMU sample at the moment the setpoint is sent, with the deadline schedule and with
  the telemetry-triggered loop (`loop.trigger: telemetry`);
- the live view's cost: one flight per case, logging as ``saos run`` does, one Foxglove client in its own
  process subscribed to every channel (reading; and one that stops reading), the live view switched on and
  off every 0.5 s (interleaved at that grain, so that this shared machine's noise hits both alike), at 100
  and 500 Hz: the tick's duration, the loop thread's CPU time per tick, the period error, each on phase
  against the off phase that follows it.
Targets: p99 period error <= 0.5 ms at 500 Hz; latency p99 <= 1 ms; the live view within 10 % of without.

    python bench/loop.py [--seconds 8] [--live-only] [--live-seconds 30]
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


def cpu_timed(c: Companion) -> list:
    """The loop thread's own CPU time per tick (the wall-clock tick also counts what the OS gave others)."""
    cpu, raw = [], c.tick

    def tick(now_ns=None):
        t0 = time.thread_time_ns()
        out = raw(now_ns)
        cpu.append(time.thread_time_ns() - t0)
        return out
    c.tick = tick
    return cpu


def live_alternating(port: int, rate: float, seconds: float, client: str, phase_s: float = 0.5) -> dict:
    """One flight, logging as ``saos run`` does, a client in its own process connected throughout (``reading``
    or ``stalled``), the live view subscribed and unsubscribed every ``phase_s``: so that the machine's state
    (other processes, CPU frequency) is the same for both, phase by phase. Per phase: the tick's duration, the
    loop thread's CPU time per tick, the period error and the time handing the tick to the subscribers."""
    from saos_companion.flightlog.writer import FlightLog
    from saos_companion.live.server import LiveServer
    with tempfile.TemporaryDirectory() as d:
        log = FlightLog(Path(d) / "flight.mcap")
        c = companion(port, rate, log=log)
        live = LiveServer(port=0, post=c.post, configured=c.cfg.reference_ned_m, rate_hz=c.cfg.live.rate_hz)
        c.subscribe(live)
        proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name("live_client.py")), str(live.port)]
                                + (["--stall"] if client == "stalled" else []))
        end = time.monotonic() + 30
        while not any(ch.has_sinks() for ch in live.channels.values()) and time.monotonic() < end:
            c.run(0.2)                        # flying while the client connects and subscribes
        c.run(1.0)
        bounds: list[tuple[bool, int, int]] = []   # (live view on, first tick, end): measured after the flight
        cpu = cpu_timed(c)
        state = {"on": True, "next": time.monotonic() + phase_s, "start": 0}

        def toggle(comp: Companion) -> None:  # on the loop thread, between ticks: no more work than a switch
            if time.monotonic() < state["next"]:
                return
            n = len(comp.stats.tick_us)
            bounds.append((state["on"], state["start"], n))
            state["start"], state["next"], state["on"] = n, time.monotonic() + phase_s, not state["on"]
            if state["on"]:
                comp.subscribe(live)
            else:
                comp.unsubscribe(live)
        for q in (c.stats.period_error_us, c.stats.tick_us, c.stats.log_us):
            q.clear()
        cpu.clear()
        c.run(seconds, on_tick=toggle)
        engaged = c.supervisor.state == State.ENGAGED
        st = c.stats
        tick, err, hand, cpu_us = (np.asarray(st.tick_us), np.abs(np.asarray(st.period_error_us)),
                                   np.asarray(st.log_us), np.asarray(cpu) / 1e3)
        phases = [{"on": on, "tick": np.median(tick[a:b]), "cpu": np.median(cpu_us[a:b]),
                   "hand": np.median(hand[a:b])} for on, a, b in bounds]
        # the period error's p99 over every tick of a kind's phases (a phase at 100 Hz has 50: its p99 a maximum)
        p99 = {w: float(np.percentile(np.concatenate([err[a:b] for on, a, b in bounds[2:] if on == (w == "on")]), 99))
               for w in ("on", "off")}
        c.close()
        if client == "stalled":               # else closing would wait for it (LiveServer.close)
            proc.kill()
        live.close()
        proc.kill()
        proc.wait()
        log.close()
    on = [p for p in phases[2:] if p["on"]]   # the first two: settling
    off = [p for p in phases[2:] if not p["on"]]
    n = min(len(on), len(off))
    ratio = {m: sorted(100 * (a[m] / b[m] - 1) for a, b in zip(on[:n], off[:n])) for m in ("tick", "cpu")}
    med = {w: {**{m: float(np.median([p[m] for p in ps])) for m in ("tick", "cpu", "hand")}, "p99": p99[w]}
           for w, ps in (("on", on), ("off", off))}
    ratio["p99"] = 100 * (p99["on"] / p99["off"] - 1)
    return {"med": med, "ratio": ratio, "phases": n, "published": live.published, "engaged": engaged}


def live_tables(port: int, seconds: float, console: Console) -> None:
    t = Table(title=f"the live view's cost, engaged, logging (as saos run), SITL and one Foxglove client in their own "
                    f"processes; one {seconds:g} s flight per row, the live view on and off every 0.5 s")
    for col in ("rate", "client", "live view", "tick median", "tick CPU time", "period error p99",
                "handing to subscribers", "tick: on/off - 1", "CPU: on/off - 1", "p99: on/off - 1", "published"):
        t.add_column(col, justify="left" if col in ("client", "live view") else "right")
    for rate in (100.0, 500.0):
        for client in ("reading", "stalled"):
            r = live_alternating(port, rate, seconds, client)

            def q(m: str) -> str:
                d = r["ratio"][m]
                return f"{float(np.median(d)):+.1f} % ({np.percentile(d, 25):+.0f} .. {np.percentile(d, 75):+.0f})"
            for w in ("off", "on"):
                m = r["med"][w]
                t.add_row(f"{rate:g} Hz" if w == "off" else "", client if w == "off" else "", w,
                          f"{m['tick']:.0f} us", f"{m['cpu']:.0f} us", f"{m['p99']:.0f} us", f"{m['hand']:.1f} us",
                          *((q("tick"), q("cpu"), f"{r['ratio']['p99']:+.1f} %", str(r["published"])) if w == "on"
                            else ("",) * 4),
                          end_section=w == "on")
            if not r["engaged"]:
                console.print(f"[yellow]{rate:g} Hz, {client}: the flight was not engaged to the end (a failsafe)[/]")
    console.print(t)
    console.print("target: tick and period error with the live view and one client within 10 % of without (tick, CPU: "
                  "medians over the phase pairs of on / off - 1, and their quartiles; the period error's p99 over "
                  "all ticks of a kind; 'handing to subscribers' is the loop thread's own work for the log and, "
                  "when on, the live view)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--live-only", action="store_true", help="only the live view's table")
    ap.add_argument("--live-seconds", type=float, default=30.0, help="flight per row of the live view's table")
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
            live_tables(port, args.live_seconds, console)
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
        live_tables(port, args.live_seconds, console)
    finally:
        sitl.terminate()
        sitl.wait(timeout=5)


if __name__ == "__main__":
    main()
