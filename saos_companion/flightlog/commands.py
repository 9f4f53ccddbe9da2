"""``saos log summary|plot|export|recover|scene`` (called lazily by the CLI); they print."""

from __future__ import annotations

import math
from pathlib import Path

from rich.console import Console
from rich.table import Table

from . import inspect
from .reader import open_log


def _truncation_note(log, out: Console) -> None:
    if log.truncated:
        out.print(f"{log.path}: truncated (no summary: the writer did not finish); read {len(log.messages)} "
                  "messages up to the last complete chunk — `saos log recover` rewrites it as a complete file")


def run_log_command(args, out: Console) -> int:
    log = open_log(args.file)
    path = Path(args.file)
    if args.log_command == "summary":
        _truncation_note(log, out)
        print_summary(inspect.summarise(log), out)
    elif args.log_command == "plot":
        _truncation_note(log, out)
        png = Path(args.out) if args.out else path.with_suffix(".png")
        traj = png.with_name(png.stem + "_trajectory.png")
        try:
            inspect.plot(log, png, traj)
        except ImportError:
            out.print("matplotlib is not installed (pip install 'saos-companion[plots]')")
            return 1
        out.print(f"wrote {png} and {traj}")
    elif args.log_command == "export":
        _truncation_note(log, out)
        folder = Path(args.out) if args.out else path.with_name(path.stem + "_csv")
        files = inspect.export_csv(log, folder)
        out.print(f"wrote {len(files)} CSV files to {folder}")
    elif args.log_command == "scene":
        _truncation_note(log, out)
        png = Path(args.out) if args.out else path.with_name(path.stem + "_scene.png")
        return draw_scene(log, png, out)
    elif args.log_command == "recover":
        target = Path(args.out) if args.out else path.with_name(path.stem + "_recovered.mcap")
        n = inspect.recover(log, target)
        state = "was truncated" if log.truncated else "was complete"
        out.print(f"{path} {state}: wrote {n} messages, {len(log.metadata)} metadata records and "
                  f"{len(log.attachments)} attachments to {target}")
    return 0


def draw_scene(log, png: Path, out: Console) -> int:
    """The scene entities as the log recorded them (the static scene, the moving parts as they last were) and
    the whole flight's path from ``/pose``, drawn headless (``live.render``)."""
    from ..live.scene import LIVE_TOPIC, SCENE_TOPIC
    updates = [m.data for m in log.messages if m.topic in (SCENE_TOPIC, LIVE_TOPIC)]
    if not updates:
        out.print(f"{log.path}: no 3D scene in this log (written before the live view existed, or not by saos run)")
        return 1
    path = [(m.data["pose"]["position"]["x"], m.data["pose"]["position"]["y"], m.data["pose"]["position"]["z"])
            for m in log.topic("/pose")]
    try:
        from ..live.render import render
        render(updates, png, f"{log.path.name}: the scene it opens with, and the flight's path",
               [("flight path (/pose)", path, "#d4a017")] if path else (), skip=("label", "trail"))
    except ImportError:
        out.print("matplotlib is not installed (pip install 'saos-companion[plots]')")
        return 1
    out.print(f"wrote {png}")
    return 0


def _fmt(v, digits=1, scale=1.0, unit=""):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v * scale:.{digits}f}{unit}"


def print_summary(s: dict, out: Console) -> None:
    flight = s["metadata"].get("flight", {})
    if len(s["parts"]) > 1 or s["missing_parts"]:
        out.print(f"one flight in {len(s['parts'])} parts: {', '.join(s['parts'])}"
                  + (f"; missing: {', '.join(s['missing_parts'])}" if s["missing_parts"] else ""))
    out.print(f"duration {s['duration_s']:.1f} s, {s['messages']} messages"
              + (f"; aircraft {flight.get('aircraft')}, connection {flight.get('connection')}" if flight else "")
              + (f"; attachments: {', '.join(s['attachments'])}" if s["attachments"] else ""))
    t = Table(title="channels")
    for col in ("topic", "schema", "messages", "rate"):
        t.add_column(col, justify="right" if col in ("messages", "rate") else "left")
    for topic, schema, count, rate in s["channels"]:
        t.add_row(topic, schema, str(count), _fmt(rate, 1, unit=" Hz"))
    out.print(t)
    for title, key in (("supervisor states", "states_s"), ("presets", "presets_s"), ("allocation modes", "modes_s")):
        if s[key]:
            out.print(f"{title}: " + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(s[key].items())))
    if s["intervals"]:
        t = Table(title="engaged intervals per preset")
        for col in ("preset", "from", "to", "position STD", "mean error", "mean throttle"):
            t.add_column(col, justify="left" if col == "preset" else "right")
        for iv in s["intervals"]:
            t.add_row(iv.preset, f"{iv.start_s:.1f} s", f"{iv.end_s:.1f} s", _fmt(iv.position_std_m, 1, 100, " cm"),
                      _fmt(iv.mean_error_m, 1, 100, " cm"), _fmt(iv.mean_throttle, 1, 100, " %"))
        out.print(t)
    out.print(f"failsafes: {len(s['failsafes'])}" + "".join(f"\n  {t:.2f} s {m}" for t, m in s["failsafes"]))
    out.print(f"loop: overruns {s['overruns']}, period error p99 {_fmt(s['period_error_p99_us'], 0, unit=' us')}; "
              f"log drops {s['log_dropped']}")
