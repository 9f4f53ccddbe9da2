"""``saos log``: summary tables, the paper's figure, CSV export and crash recovery of flight logs."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control.presets import PRESETS
from .reader import LogFile

SWITCHING = {name for name, f in PRESETS.items() if f.switching}


def _t(log: LogFile, msgs) -> np.ndarray:
    return np.array([m.log_time_ns for m in msgs], dtype=float) / 1e9


def _durations(times: np.ndarray, labels: list[str]) -> dict[str, float]:
    """Time spent per label, each sample lasting until the next one."""
    out: dict[str, float] = {}
    if len(times) < 2:
        return out
    dt = np.diff(times)
    for label, d in zip(labels[:-1], dt):
        out[label] = out.get(label, 0.0) + float(d)
    return out


@dataclass
class Interval:
    preset: str
    start_s: float
    end_s: float
    position_std_m: float
    mean_error_m: float
    mean_throttle: float
    samples: int


def preset_intervals(log: LogFile, t0: float) -> list[Interval]:
    """Stretches of ENGAGED flight with one preset, with the hover error and throttle in each."""
    steps = log.topic("/control/step")
    engaged = {m.log_time_ns for m in log.topic("/supervisor") if m.data["state"] == "ENGAGED"}
    setpoints = {m.log_time_ns: m.data for m in log.topic("/control/setpoint") if m.log_time_ns in engaged}
    inputs = {m.log_time_ns: m.data for m in log.topic("/state/input")}
    out: list[Interval] = []
    current: list = []

    def close():
        if not current:
            return
        err = np.array([c[2] for c in current], dtype=float)
        pos = np.array([c[3] for c in current if c[3] is not None], dtype=float)
        thr = np.array([c[4] for c in current if c[4] is not None], dtype=float)
        std = float(np.sqrt(np.nanvar(pos, axis=0).sum())) if len(pos) > 1 else math.nan
        out.append(Interval(current[0][1], current[0][0] - t0, current[-1][0] - t0, std,
                            float(np.nanmean(np.linalg.norm(err, axis=1))), float(np.nanmean(thr)) if len(thr)
                            else math.nan, len(current)))
        current.clear()

    for m in steps:
        d = m.data
        sp = setpoints.get(m.log_time_ns)
        if sp is None:             # not sent, or not yet flown by the autopilot (ENGAGING)
            close()
            continue
        if current and current[-1][1] != d["preset"]:
            close()
        inp = inputs.get(m.log_time_ns)
        current.append((m.log_time_ns / 1e9, d["preset"], [v if v is not None else math.nan for v in d["position_error_m"]],
                        inp["position_ned_m"] if inp else None, sp["throttle"]))
    close()
    return out


def summarise(log: LogFile) -> dict[str, Any]:
    times = [m.log_time_ns for m in log.messages]
    t0, t1 = (min(times) / 1e9, max(times) / 1e9) if times else (0.0, 0.0)
    duration = t1 - t0
    channels = []
    for topic, count in sorted(log.topics().items()):
        schema = next(m.schema for m in log.messages if m.topic == topic)
        channels.append((topic, schema, count, count / duration if duration > 0 else math.nan))
    sup = log.topic("/supervisor")
    st = _t(log, sup)
    states = _durations(st, [m.data["state"] for m in sup])
    presets = _durations(st, [m.data["preset"] for m in sup])
    steps = log.topic("/control/step")
    modes = _durations(_t(log, steps), [m.data["mode"] for m in steps])
    events = [(m.log_time_ns / 1e9 - t0, m.data.get("message", "")) for m in log.topic("/log")]
    failsafes = [(m.log_time_ns / 1e9 - t0, f"{before['state']} -> FAILSAFE: {m.data['reason']}")
                 for before, m in zip((p.data for p in sup), sup[1:])
                 if m.data["state"] == "FAILSAFE" and before["state"] != "FAILSAFE"]
    timing = log.topic("/loop/timing")
    period = np.array([m.data["period_error_us"] for m in timing if m.data["period_error_us"] is not None], float)
    return {
        "duration_s": duration, "truncated": log.truncated, "messages": len(log.messages), "channels": channels,
        "states_s": states, "presets_s": presets, "modes_s": modes, "intervals": preset_intervals(log, t0),
        "failsafes": failsafes, "events": events,
        "overruns": timing[-1].data["overruns"] if timing else None,
        "log_dropped": timing[-1].data.get("log_dropped") if timing else None,
        "period_error_p99_us": float(np.percentile(np.abs(period), 99)) if period.size else math.nan,
        "metadata": log.metadata, "attachments": {k: len(v[1]) for k, v in log.attachments.items()},
        "parts": [p.name for p in log.parts], "missing_parts": list(log.missing_parts),
    }


# --- export -----------------------------------------------------------------------------------

def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(_flatten(v, f"{prefix}{k}."))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.update(_flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = obj
    return out


def export_csv(log: LogFile, out_dir: Path) -> list[Path]:
    """One CSV per channel: log_time_s, then the flattened payload fields."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for topic in sorted(log.topics()):
        rows = [(m.log_time_ns, _flatten(m.data)) for m in log.topic(topic)]
        columns: list[str] = []
        seen = set()
        for _, r in rows:
            for k in r:
                if k not in seen:
                    seen.add(k)
                    columns.append(k)
        path = out_dir / (topic.strip("/").replace("/", "__") + ".csv")
        with path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["log_time_s", *columns])
            for t, r in rows:
                w.writerow([f"{t / 1e9:.6f}", *("" if r.get(c) is None else r.get(c) for c in columns)])
        written.append(path)
    return written


# --- recovery ---------------------------------------------------------------------------------

def recover(log: LogFile, out_path: Path) -> int:
    """Rewrite what was readable as a complete, indexed file; returns the number of messages."""
    from mcap.writer import CompressionType, Writer

    from .writer import PROFILE, encode
    with out_path.open("wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(PROFILE, "saos-companion/recover")
        for name, data in log.metadata.items():
            w.add_metadata(name, data)
        for name, (media, data) in log.attachments.items():
            w.add_attachment(0, 0, name, media, data)
        schema_ids: dict[str, int] = {}
        channel_ids: dict[str, int] = {}
        for m in log.messages:
            cid = channel_ids.get(m.topic)
            if cid is None:
                sid = schema_ids.get(m.schema)
                if sid is None:
                    sid = w.register_schema(m.schema, "jsonschema", log.schemas.get(m.schema, '{"type":"object"}').encode())
                    schema_ids[m.schema] = sid
                cid = channel_ids[m.topic] = w.register_channel(m.topic, "json", sid)
            w.add_message(cid, m.log_time_ns, encode(m.data), m.log_time_ns)
        w.finish()
    return len(log.messages)


# --- plots ------------------------------------------------------------------------------------

def _euler_zyx(q):
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch


def plot(log: LogFile, out_png: Path, trajectory_png: Path | None = None) -> None:
    """The paper's figure: throttle, AoA, attitude and position error over time, switching presets shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t_all = [m.log_time_ns for m in log.messages]
    t0 = min(t_all) / 1e9 if t_all else 0.0
    inputs = log.topic("/state/input")
    steps = log.topic("/control/step")
    sps = log.topic("/control/setpoint")
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True, dpi=100)
    ti = _t(log, inputs) - t0
    ts = _t(log, sps) - t0
    tk = _t(log, steps) - t0
    axes[0].plot(ts, [100 * (m.data["throttle"] or 0.0) for m in sps], lw=0.8)
    axes[0].set_ylabel("throttle [%]")
    aoa = [math.degrees(m.data["aoa_rad"]) if m.data["aoa_rad"] is not None else math.nan for m in inputs]
    axes[1].plot(ti, aoa, lw=0.8)
    axes[1].set_ylabel("AoA [deg]")
    eul = np.array([_euler_zyx(m.data["attitude_q"]) for m in inputs]) if inputs else np.zeros((0, 2))
    if len(eul):
        axes[2].plot(ti, np.degrees(eul[:, 0]), lw=0.8, label="roll")
        axes[2].plot(ti, np.degrees(eul[:, 1]), lw=0.8, label="pitch")
        axes[2].legend(fontsize=8, loc="upper right")
    axes[2].set_ylabel("attitude [deg]")
    err = np.array([[v if v is not None else math.nan for v in m.data["position_error_m"]] for m in steps]) \
        if steps else np.zeros((0, 3))
    for i, name in enumerate(("x (north)", "y (east)", "z (down)")):
        if len(err):
            axes[3].plot(tk, -err[:, i], lw=0.8, label=name)     # position - reference
    axes[3].set_ylabel("position - reference [m]")
    axes[3].legend(fontsize=8, loc="upper right")
    axes[3].set_xlabel("time [s]")
    # shade the intervals flown with a switching preset (SAOS, AOS-SW)
    start = None
    for m in steps + [None]:
        on = m is not None and m.data["preset"] in SWITCHING
        t = (m.log_time_ns / 1e9 - t0) if m is not None else (tk[-1] if len(tk) else 0.0)
        if on and start is None:
            start = t
        elif not on and start is not None:
            for ax in axes:
                ax.axvspan(start, t, color="tab:green", alpha=0.12, lw=0)
            start = None
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{log.path.name}{' (truncated)' if log.truncated else ''}: shaded = switching preset")
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    if trajectory_png is None:
        return
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.5), dpi=100)
    by_preset: dict[str, list] = {}
    for m in inputs:
        by_preset.setdefault("all", []).append(m.data["position_ned_m"])
    pos = np.array(by_preset.get("all", []), dtype=float)
    if len(pos):
        a1.plot(pos[:, 0], -pos[:, 2], lw=0.7)
        a2.plot(pos[:, 1], pos[:, 0], lw=0.7)
    a1.set_xlabel("north [m]")
    a1.set_ylabel("height [m]")
    a1.set_title("side view")
    a2.set_xlabel("east [m]")
    a2.set_ylabel("north [m]")
    a2.set_title("top view")
    for ax in (a1, a2):
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(trajectory_png)
    plt.close(fig)
