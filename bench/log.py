"""Benchmark: the MCAP flight-log writer's throughput, and what logging costs the 500 Hz control loop.

1. Throughput: typical flight messages (controller step records, inputs, raw MAVLink) pushed through
   ``FlightLog`` as fast as possible, until the file is closed; next to the baseline measured in the
   same run: the same payloads encoded and written with ``mcap`` directly on one thread.
2. The companion flying `saos sitl` (own process) at 500 Hz without and with logging, in interleaved
   off/on pairs (so that the machine's noise hits both alike): period error p50/p99/max and the tick's
   own duration; the loop's cost of logging is the median over the pairs of the on/off tick ratio.
Targets: >= 50 k msg/s; loop overhead <= 10 %.

    python bench/log.py [--messages 200000] [--pairs 10] [--seconds 1.6]
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from rich.console import Console
from rich.table import Table

os.environ.setdefault("MAVLINK20", "1")
from mcap.writer import CompressionType, Writer  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from loop import cpu_timed  # noqa: E402  (bench/loop.py: the loop thread's CPU time per tick)
from saos_companion.flightlog.writer import FlightLog, encode  # noqa: E402
from saos_companion.runtime.commands import free_udp_port  # noqa: E402
from saos_companion.runtime.companion import Companion  # noqa: E402
from saos_companion.runtime.config import load_companion_config  # noqa: E402
from saos_companion.runtime.supervisor import State  # noqa: E402



def payloads():
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    step = {"preset": "SAOS", "mode": "reduced-yz", "position_error_m": [0.01, -0.002, 0.03],
            "speed_sp_mps": [0.01, 0.0, 0.03], "accel_sp_mps2": [0.1, 0.0, -0.2], "accel_filt_mps2": [0.05, 0.0, 0.1],
            "v_mps2": [0.05, 0.0, -0.3], "G": [[0.0, 0.1, 0.99], [-9.8, 0.0, 0.0], [0.0, -60.0, -0.1]],
            "du": [0.0, 0.004, 0.0], "du_full": [0.0, 0.004, -0.1], "du_lo": [-0.5, -0.4, 0.0], "du_hi": [0.5, 0.3, 24.0],
            "thrust_pinned": True, "aoa_limit_active": False, "roll_filt_rad": 0.001, "pitch_filt_rad": -0.05,
            "thrust_filt_mps2": 0.0, "aoa_used_rad": 0.1, "airspeed_used_mps": 12.3, "lift_mps2": -9.8,
            "lift_slope_mps2": -60.0, "drag_slope_mps2": -4.0, "wls_iterations": 2, "reference_ned_m": [1.1, 0, -2.8]}
    inp = {"position_ned_m": [1.1, 0.0, -2.8], "velocity_ned_mps": [0.0, 0.0, 0.0], "accel_ned_mps2": [0.0, 0.0, 0.1],
           "attitude_q": [0.999, 0.0, -0.03, 0.0], "airspeed_mps": 12.3, "aoa_rad": 0.1, "aoa_valid": True}
    raw = enc.highres_imu_encode(123456, 0.1, 0.0, -9.8, 0.0, 0.01, 0.0, 0.2, 0.0, 0.4, 1013.0, 0.9, 2.8, 20.0, 0x1FFF)
    return [("/control/step", step), ("/state/input", inp), ("/mavlink/in/HIGHRES_IMU", raw)]


def throughput(n: int) -> tuple[float, float, float]:
    items = payloads()
    with tempfile.TemporaryDirectory() as d:
        log = FlightLog(os.path.join(d, "t.mcap"), queue_size=n + 10)
        t0 = time.perf_counter()
        for i in range(n):
            topic, payload = items[i % 3]
            log.log(topic, payload, i)
        enqueue_s = time.perf_counter() - t0
        log.close()
        total = time.perf_counter() - t0
        size = os.path.getsize(os.path.join(d, "t.mcap"))
    return n / total, size / n, enqueue_s / n * 1e6


def baseline(n: int) -> float:
    items = payloads()
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD)
    w.start("", "bench")
    sid = w.register_schema("s", "jsonschema", b'{"type":"object"}')
    cids = [w.register_channel(t, "json", sid) for t, _ in items]
    t0 = time.perf_counter()
    for i in range(n):
        k = i % 3
        payload = items[k][1]
        w.add_message(cids[k], i, encode(payload.to_dict() if k == 2 else payload), i)
    w.finish()
    return n / (time.perf_counter() - t0)


def loop(port: int, seconds: float, with_log: bool) -> dict:
    cfg = load_companion_config("default", {"link.connection": f"udpin:127.0.0.1:{port}", "rate_hz": 500.0,
                                            "engage.mode": "request"})
    with tempfile.TemporaryDirectory() as d:
        log = FlightLog(os.path.join(d, "l.mcap")) if with_log else None
        c = Companion(cfg, log=log)
        c.request_engage()
        end = time.monotonic() + 10
        while c.supervisor.state != State.ENGAGED and time.monotonic() < end:
            c.run(0.5)
        for q in (c.stats.period_error_us, c.stats.tick_us, c.stats.log_us):
            q.clear()
        cpu = cpu_timed(c)
        c.run(seconds)
        c.close()
        written = 0
        if log is not None:
            log.close()
            written = log.written
    pe = np.abs(np.array(c.stats.period_error_us))
    return {"p50": np.median(pe), "p99": np.percentile(pe, 99), "max": pe.max(), "tick": np.median(c.stats.tick_us),
            "tick99": np.percentile(c.stats.tick_us, 99), "written": written, "overruns": c.stats.overruns,
            "cpu": np.median(cpu) / 1e3,
            "log": np.median(c.stats.log_us) if c.stats.log_us else 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=200_000)
    ap.add_argument("--pairs", type=int, default=10, help="interleaved off/on pairs")
    ap.add_argument("--seconds", type=float, default=1.6, help="flight per run")
    args = ap.parse_args()
    console = Console(width=150)
    rate, size, enqueue_us = throughput(args.messages)
    base = baseline(args.messages)
    t = Table(title=f"flight-log writer, {args.messages} messages (step records, inputs, raw HIGHRES_IMU), zstd")
    for col in ("what", "msg/s", "bytes/msg", "per log() call in the loop", "ratio"):
        t.add_column(col, justify="right" if col != "what" else "left")
    t.add_row("FlightLog (queue + background thread + fsync each second)", f"{rate / 1000:.0f} k", f"{size:.0f}",
              f"{enqueue_us:.1f} us", f"{rate / base:.2f}x")
    t.add_row("baseline: encode + mcap add_message on one thread", f"{base / 1000:.0f} k", "", "", "1.00x")
    console.print(t)
    port = free_udp_port()
    sitl = subprocess.Popen([sys.executable, "-m", "saos_companion.cli", "sitl", "--port", str(port), "--local-port", "0", "--gcs-port",
                             "0", "--quiet"])
    try:
        loop(port, 2.0, False)                # warm-up while the SITL finishes starting
        runs = {False: [], True: []}
        for _ in range(args.pairs):           # interleaved, so that machine noise hits both alike
            for with_log in (False, True):
                runs[with_log].append(loop(port, args.seconds, with_log))
        off, on = ({k: float(np.median([r[k] for r in runs[w]])) for k in runs[w][0]} for w in (False, True))
        on["written"] = int(sum(r["written"] for r in runs[True]))
    finally:
        sitl.terminate()
        sitl.wait(timeout=5)
    t = Table(title=f"control loop at 500 Hz, engaged, SITL in its own process (medians of {args.pairs} interleaved "
                    "off/on pairs)")
    for col in ("logging", "period error p50", "p99", "max", "tick median", "tick p99", "tick CPU time",
                "of which logging", "overruns", "logged msgs"):
        t.add_column(col, justify="right" if col != "logging" else "left")
    for name, r in (("off (baseline)", off), ("on", on)):
        t.add_row(name, f"{r['p50']:.0f} us", f"{r['p99']:.0f} us", f"{r['max']:.0f} us", f"{r['tick']:.0f} us",
                  f"{r['tick99']:.0f} us", f"{r['cpu']:.0f} us", f"{r['log']:.1f} us", f"{r['overruns']:.0f}",
                  str(int(r["written"])))
    console.print(t)
    deltas = sorted(100 * (a["tick"] / b["tick"] - 1) for a, b in zip(runs[True], runs[False]))
    cpu = sorted(100 * (a["cpu"] / b["cpu"] - 1) for a, b in zip(runs[True], runs[False]))
    console.print(f"loop overhead of logging: tick median {float(np.median(deltas)):+.1f} % (median over the pairs; "
                  f"per pair {deltas[0]:+.0f} .. {deltas[-1]:+.0f} %, quartiles {np.percentile(deltas, 25):+.0f} / "
                  f"{np.percentile(deltas, 75):+.0f} %; ratio of the medians {100 * (on['tick'] / off['tick'] - 1):+.1f} %), "
                  f"of which handing the tick to the log {100 * on['log'] / off['tick']:.1f} % (the rest: the writer's "
                  "encoding and compression between ticks, on 2 cores shared with the SITL); the loop thread's CPU time "
                  f"per tick {float(np.median(cpu)):+.1f} % (median over the pairs, {cpu[0]:+.0f} .. {cpu[-1]:+.0f} %); "
                  "targets: >= 50 k msg/s, overhead <= 10 %")


if __name__ == "__main__":
    main()
