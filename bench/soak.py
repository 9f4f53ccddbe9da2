"""Soak: `saos run` flies `saos sitl` for a long time with faults, both in their own processes.

The SITL drops, delays and corrupts packets (loss, jitter, NaN fields) and loses the pose and the AoA
for a while at set times; a scripted pilot puts the vehicle back into OFFBOARD whenever it falls
back to HOLD (the failsafe a pose loss causes), as a pilot would. Sampled every 10 s: the
companion's resident memory, while it flies (the growth projected to two hours is that of the flight's
second half) and after (the run's summary and the log's close, reported apart). At the end, from the companion's own MCAP log: every control tick is
in the log (no lost log data), the writer reported no drops, the overruns over time (a storm = more
than STORM_OVERRUNS in any 10 s beyond what a bare sleep loop on the same schedule, run beside it
as the baseline, suffers from the machine alone), and no SET_ATTITUDE_TARGET carried a non-finite or
out-of-range value. Prints the tables; exit 1 if a bound does not hold.

    python bench/soak.py [--minutes 30] [--rate 100]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader
from rich.console import Console
from rich.table import Table

from saos_companion.runtime.commands import free_udp_port
from sitl.autopilot.gcs import ScriptedGcs

SAOS = [sys.executable, "-m", "saos_companion.cli"]
RSS_BOUND_MB = 400.0        # the companion's resident memory must stay below this
PROJECTION_MIN = 120.0      # the growth over the second half, projected to a flight this long ...
GROWTH_BOUND_MB = 20.0      # ... must stay below this
STORM_OVERRUNS = 10         # more overruns than this in any 10 s window is a storm
SAMPLE_S = 10.0


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def faults(minutes: float) -> list[str]:
    total = minutes * 60.0
    return ["--loss", "2", "--jitter", "5", "--nan", "0.5",
            "--pose-dropout", f"{0.4 * total:.0f}:1.5", "--aoa-dropout", f"{0.6 * total:.0f}:5"]


def bare_loop(seconds: float, rate_hz: float) -> None:
    """The baseline, in its own process beside the companion: a loop that only sleeps to each deadline
    of the same schedule and counts what the machine alone costs it (its overruns, the same rule as the
    companion's: a deadline more than a period late)."""
    period = 1.0 / rate_hz
    start = time.monotonic()
    k, overruns, times, worst_late = 0, 0, [], 0.0
    while True:
        deadline = start + k * period
        if deadline - start >= seconds:
            break
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late = time.monotonic() - deadline
        worst_late = max(worst_late, late)
        k += 1
        behind = int((time.monotonic() - start) / period)
        if behind > k:
            overruns += behind - k
            times.extend([time.monotonic() - start] * (behind - k))
            k = behind
    worst = max((sum(1 for u in times if t - 10.0 <= u <= t) for t in times), default=0)
    print(json.dumps({"overruns": overruns, "worst_10s": worst, "worst_late_ms": 1e3 * worst_late}))


def flight_parts(folder: Path) -> list[Path]:
    """The one flight's files in order: ``x.mcap``, then ``x.part2.mcap``, ``x.part3.mcap``, ..."""
    def index(p: Path) -> int:
        m = re.search(r"\.part(\d+)$", p.stem)
        return int(m.group(1)) if m else 1
    return sorted(folder.glob("*.mcap"), key=index)


def _messages(paths: list[Path], topics: list[str]):
    for path in paths:
        with path.open("rb") as fh:
            yield from make_reader(fh).iter_messages(topics=topics)


def read_log(paths: list[Path]) -> dict:
    ticks, overruns_t, setpoints, bad_setpoints, drops, timing_gaps = [], [], 0, 0, [], 0
    last_t = None
    for _schema, channel, message in _messages(paths, ["/loop/timing", "/log",
                                                      "/mavlink/out/SET_ATTITUDE_TARGET"]):
        data = json.loads(message.data)
        t = message.log_time / 1e9
        if channel.topic == "/loop/timing":
            ticks.append(data["ticks"])
            overruns_t.append((t, data["overruns"]))
            if last_t is not None and t - last_t > 1.0:
                timing_gaps += 1
            last_t = t
        elif channel.topic == "/log":
            if "dropped" in data.get("message", ""):
                drops.append(data["message"])
        else:
            setpoints += 1
            q = data.get("q", [])
            thrust = data.get("thrust")
            finite = all(isinstance(c, (int, float)) and math.isfinite(c) for c in q) and \
                isinstance(thrust, (int, float)) and math.isfinite(thrust)
            if not finite or not 0.0 <= thrust <= 1.0 or abs(math.sqrt(sum(c * c for c in q)) - 1.0) > 1e-3:
                bad_setpoints += 1
    worst = 0
    j = 0
    for i, (t, n) in enumerate(overruns_t):          # most overruns in any 10 s window
        while overruns_t[j][0] < t - 10.0:
            j += 1
        worst = max(worst, n - overruns_t[j][1])
    return {"timing_messages": len(ticks), "last_tick": ticks[-1] if ticks else 0, "first_tick": ticks[0] if ticks
            else 0, "overruns": overruns_t[-1][1] if overruns_t else 0, "worst_10s": worst, "setpoints": setpoints,
            "bad_setpoints": bad_setpoints, "drops": drops, "timing_gaps": timing_gaps}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--rate", type=float, default=100.0, help="control rate [Hz]")
    ap.add_argument("--part-mb", type=float, default=None, help="log.part_mb of the companion (default: its own)")
    ap.add_argument("--bare-loop", action="store_true", help=argparse.SUPPRESS)   # the baseline's own process
    args = ap.parse_args()
    if args.bare_loop:
        bare_loop(args.minutes * 60.0, args.rate)
        return 0
    out = Console()
    seconds = args.minutes * 60.0
    port, gcs_port = free_udp_port(), free_udp_port()
    work = Path(tempfile.mkdtemp(prefix="saos-soak-"))
    cfg = work / "companion.yaml"
    cfg.write_text(f"link:\n  connection: udpin:127.0.0.1:{port}\nrate_hz: {args.rate}\nengage:\n  mode: auto\n"
                   "  reengage: true\nsafety:\n  telemetry_timeout_s: 0.25\n  pose_timeout_s: 0.25\n"
                   + (f"log:\n  part_mb: {args.part_mb}\n" if args.part_mb else ""))
    sitl = subprocess.Popen(SAOS + ["sitl", "--port", str(port), "--local-port", "0", "--gcs-port", str(gcs_port),
                                    "--gcs-local-port", "0", "--quiet",
                                    "--duration", str(seconds + 60)] + faults(args.minutes))
    comp = subprocess.Popen(SAOS + ["run", "--config", str(cfg), "--no-view", "--log-dir", str(work),
                                    "--duration", str(seconds)], stdout=(work / "companion.txt").open("w"),
                            stderr=subprocess.STDOUT)
    baseline = subprocess.Popen([sys.executable, __file__, "--bare-loop", "--minutes", str(args.minutes), "--rate",
                                 str(args.rate)], stdout=subprocess.PIPE, text=True)
    pilot = ScriptedGcs(gcs_port)
    samples: list[tuple[float, float]] = []     # while it flies (until --duration)
    closing: list[float] = []                   # after: the run's summary and the log's close
    mode_changes = 0
    t0 = time.monotonic()
    next_sample = t0 + 5.0
    try:
        while comp.poll() is None:
            pilot.poll(0.5)
            if pilot.mode != "OFFBOARD":
                pilot.select("OFFBOARD")
                mode_changes += 1
            now = time.monotonic()
            if now >= next_sample:
                r = rss_mb(comp.pid)
                if now - t0 > seconds:          # the flight is over: it summarises and closes its log
                    closing.append(r)
                else:
                    samples.append((now - t0, r))
                next_sample += SAMPLE_S
                done = (now - t0) / seconds
                out.print(f"\r{100 * done:5.1f} %  rss {r:.0f} MB", end="")
        out.print()
    finally:
        if comp.poll() is None:
            comp.terminate()
        comp.wait(timeout=30)
        pilot.close()
        sitl.terminate()
        sitl.wait(timeout=10)
    bare = json.loads(baseline.communicate(timeout=seconds + 60)[0])
    text = (work / "companion.txt").read_text()
    parts = flight_parts(work)
    res = read_log(parts)
    rss = [r for _, r in samples]
    half = [r for t, r in samples if t >= 0.5 * seconds]
    growth = (half[-1] - half[0]) / max((len(half) - 1) * SAMPLE_S / 60.0, 1e-9) if len(half) > 1 else math.nan

    table = Table(title=f"soak: {args.minutes:g} min at {args.rate:g} Hz, faults {' '.join(faults(args.minutes))}")
    table.add_column("what")
    table.add_column("value", justify="right")
    table.add_column("bound", justify="right")
    ticks_logged = res["timing_messages"]
    ticks_run = res["last_tick"] - res["first_tick"] + 1
    rows = [
        ("companion RSS after 1 min / max / end", f"{rss[min(5, len(rss) - 1)]:.0f} / {max(rss):.0f} / {rss[-1]:.0f} MB",
         f"< {RSS_BOUND_MB:.0f} MB", max(rss) < RSS_BOUND_MB),
        ("companion RSS after the flight (its summary, the log's close), max",
         f"{max(closing):.0f} MB" if closing else "not sampled", f"< {RSS_BOUND_MB:.0f} MB",
         not closing or max(closing) < RSS_BOUND_MB),
        ("RSS growth over the second half", f"{growth:+.2f} MB/min", "", True),
        (f"... projected to a {PROJECTION_MIN:.0f}-minute flight", f"{growth * PROJECTION_MIN:+.1f} MB",
         f"< {GROWTH_BOUND_MB:.0f} MB", growth * PROJECTION_MIN < GROWTH_BOUND_MB),
        ("log parts (linked files of the one flight)", str(len(parts)), "", True),
        ("control ticks in the log / ticks run", f"{ticks_logged} / {ticks_run}", "equal", ticks_logged == ticks_run),
        ("log writer drop reports", str(len(res["drops"])), "0", not res["drops"]),
        ("gaps > 1 s in /loop/timing", str(res["timing_gaps"]), "0", res["timing_gaps"] == 0),
        ("overruns total / worst 10 s", f"{res['overruns']} / {res['worst_10s']}",
         f"worst <= {STORM_OVERRUNS} + baseline's", res["worst_10s"] <= STORM_OVERRUNS + bare["worst_10s"]),
        ("baseline (bare sleep loop, same schedule, same time): overruns total / worst 10 s / latest",
         f"{bare['overruns']} / {bare['worst_10s']} / {bare['worst_late_ms']:.0f} ms", "", True),
        ("setpoints sent / non-finite or out of range", f"{res['setpoints']} / {res['bad_setpoints']}", "0 bad",
         res["bad_setpoints"] == 0 and res["setpoints"] > 0),
        ("pilot mode selections (failsafe recoveries)", str(mode_changes), "", True),
        ("failsafes (the companion's summary)", (re.findall(r"failsafes: (\d+)", text) or ["?"])[-1], "", True),
        ("companion exit code", str(comp.returncode), "0", comp.returncode == 0),
    ]
    ok = True
    for what, value, bound, holds in rows:
        table.add_row(what, value, bound + ("" if holds else "  NOT MET"))
        ok &= holds
    out.print(table)
    size = sum(p.stat().st_size for p in parts) / 1e6
    out.print(f"log {parts[0]} ({len(parts)} parts, {size:.0f} MB); companion output {work / 'companion.txt'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
