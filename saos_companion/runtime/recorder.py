"""The flight recorder: each tick, as the core recorded it, to the run's history and to every subscriber.

The shell hands every tick over once (``Recorder.tick``): it goes into the bounded history the run's
summary is computed from, its events into the event list the views show, and — as one ``TickBundle``
with the messages received and sent since the last tick — to every subscribed sink. A sink's
``publish`` must return at once: the flight log queues the bundle and turns it into its channels on
its own thread with ``channels``, and any other consumer (a live view) can do the same on its own, so
both see the same channels and the control loop pays for neither.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import partial
from typing import Any, Callable, Protocol

from ..control.indi import MODE_NAMES
from ..flightlog.writer import LEVEL, stamp
from ..live.scene import LiveScene
from .core import Event, Received, TickRecord
from .history import SampleRing

HISTORY = 360_000          # samples kept for the summary (one hour at 100 Hz)
EVENTS_KEPT = 10_000       # events kept for the views and the summary (all of them go to the log)
TIMING_KEYS = ("period_error_us", "step_us", "ticks", "overruns", "log_dropped", "link_bytes_in", "link_bytes_out",
               "link_lost", "link_bad")


@dataclass(slots=True)
class TickBundle:
    """One tick for a subscriber: the record, the loop's timing (``TIMING_KEYS``), the messages received
    (arrival-stamped) and sent (``(t_ns, msg)``) since the last tick, and the tick's events. Never
    changed once built (not frozen: that costs more to build, every tick)."""

    record: TickRecord
    timing: tuple
    received: list[Received]
    sent: list[tuple[int, Any]]
    events: list[Event]
    unix_offset_ns: int          # monotonic + this = Unix time


class Sink(Protocol):
    def publish(self, bundle: TickBundle) -> None: ...


class LogSink:
    """The MCAP flight log as a subscriber: one queue entry per tick, expanded on the writer thread into the
    tick's channels and the 3D scene's moving parts (``live.scene.LiveScene``: the same entities a live
    view shows), and working between ticks."""

    def __init__(self, log):
        self.log = log
        self.scene = LiveScene()

    def publish(self, bundle: TickBundle) -> None:
        self.log.defer(self._build, bundle)

    def _build(self, bundle: TickBundle) -> list[tuple[str, int, Any]]:
        return channels(bundle) + self.scene.update(bundle)

    def pause(self) -> None:
        self.log.pause()

    def resume(self, until_ns: float) -> None:
        self.log.resume(until_ns)


class Recorder:
    def __init__(self, on_event: Callable[[Event], None] | None = None, history: int = HISTORY):
        self.on_event = on_event
        self.samples = SampleRing(history)
        self.events: list[Event] = []
        self.failsafes: deque[Event] = deque(maxlen=EVENTS_KEPT)
        self.sinks: list[Sink] = []

    def subscribe(self, sink: Sink) -> None:
        self.sinks.append(sink)

    @property
    def wants_messages(self) -> bool:
        """Whether anyone takes the raw messages (else the shell does not collect them)."""
        return bool(self.sinks)

    def tick(self, record: TickRecord, events: list[Event], sent_setpoint: bool) -> None:
        """Into the history and the event list (``sent_setpoint``: the setpoint left the link)."""
        out = record.output
        self.samples.append(record.t_s, record.state.value, record.preset,
                            MODE_NAMES.get(int(out.record.mode), "?") if out is not None else "-",
                            record.position_ned_m, out.throttle if out is not None and sent_setpoint else None,
                            sent_setpoint, record.reference_ned_m)
        for e in events:
            self.events.append(e)
            if e.transition is not None and e.transition.failsafe:
                self.failsafes.append(e)
            if self.on_event is not None:
                self.on_event(e)
        if len(self.events) > EVENTS_KEPT:
            del self.events[:len(self.events) - EVENTS_KEPT // 2]

    def publish(self, bundle: TickBundle) -> None:
        for sink in self.sinks:
            sink.publish(bundle)


# --- the channels (docs/logging.md), built off the control thread ----------------------------------

def channels(b: TickBundle) -> list[tuple[str, int, Any]]:
    """(topic, Unix ns, payload) of one tick: raw MAVLink in and out (pymavlink messages), then the tick's
    channels and events, their payloads as functions that build the dict (so a consumer builds them one by
    one, and can stop between two)."""
    off = b.unix_offset_ns
    r = b.record
    t = r.t_ns + off
    items: list[tuple[str, int, Any]] = [("/mavlink/in/" + rx.msg.get_type(), rx.t_ns + off, rx.msg)
                                         for rx in b.received]
    items += [("/mavlink/out/" + msg.get_type(), t_ns + off, msg) for t_ns, msg in b.sent]
    items.append(("/supervisor", t, partial(_supervisor_dict, r)))
    items.append(("/loop/timing", t, partial(_timing_dict, b.timing)))
    inp, out = r.input, r.output
    if inp is not None:
        items.append(("/state/input", t, partial(_input_dict, inp)))
        items.append(("/pose", t, partial(_pose_dict, inp, t)))
        items.append(("/tf", t, partial(_tf_dict, inp, t)))
    if out is not None:
        items.append(("/control/step", t, partial(_step_dict, out.record, r.preset, list(r.reference_ned_m))))
        if r.setpoint is not None:
            items.append(("/control/setpoint", t, partial(_setpoint_dict, out, r.preset)))
    if r.search_updated:
        items.append(("/search", t, partial(_search_dict, r.search)))
    for e in b.events:
        items.append(("/log", t, partial(_event_dict, e, t)))
    return items


def _timing_dict(timing: tuple) -> dict:
    return dict(zip(TIMING_KEYS, timing))


def _search_dict(s) -> dict:
    return {"state": s.state, "reference_ned_m": list(s.reference_ned_m), "mean_cost": s.mean_cost, "steps": s.steps,
            "best_cost": s.best_cost, "best_ned_m": list(s.best_ned_m)}


def _event_dict(e: Event, t: int) -> dict:
    return {"timestamp": stamp(t), "level": LEVEL[e.level], "message": e.text, "name": e.source, "file": "",
            "line": 0}


def _supervisor_dict(r: TickRecord) -> dict:
    f = r.flavour
    return {"state": r.state.value, "reason": r.reason, "autopilot": f.name if f else "",
            "autopilot_mode": f.mode_name(r.autopilot_mode) if f else "", "armed": r.armed, "preset": r.preset,
            "sending": r.sending}


def _input_dict(inp) -> dict:
    return {"position_ned_m": list(inp.position_ned_m), "velocity_ned_mps": list(inp.velocity_ned_mps),
            "accel_ned_mps2": list(inp.accel_ned_mps2), "attitude_q": list(inp.attitude_q),
            "airspeed_mps": inp.airspeed_mps, "aoa_rad": inp.aoa_rad, "aoa_valid": bool(inp.aoa_valid)}


def _pose_dict(inp, t: int) -> dict:
    w, x, y, z = inp.attitude_q
    p = inp.position_ned_m
    return {"timestamp": stamp(t), "frame_id": "ned", "pose": {"position": {"x": p[0], "y": p[1], "z": p[2]},
                                                               "orientation": {"x": x, "y": y, "z": z, "w": w}}}


def _tf_dict(inp, t: int) -> dict:
    w, x, y, z = inp.attitude_q
    p = inp.position_ned_m
    return {"transforms": [{"timestamp": stamp(t), "parent_frame_id": "ned", "child_frame_id": "aircraft",
                            "translation": {"x": p[0], "y": p[1], "z": p[2]}, "rotation": {"x": x, "y": y, "z": z,
                                                                                           "w": w}}]}


def _step_dict(r, preset: str, ref: list) -> dict:
    return {"preset": preset, "mode": MODE_NAMES.get(int(r.mode), "?"), "position_error_m": r.position_error_m,
            "speed_sp_mps": r.speed_sp_mps, "accel_sp_mps2": r.accel_sp_mps2, "accel_filt_mps2": r.accel_filt_mps2,
            "v_mps2": r.v_mps2, "G": r.G, "du": r.du, "du_full": r.du_full, "du_lo": r.du_lo, "du_hi": r.du_hi,
            "thrust_pinned": bool(r.thrust_pinned), "aoa_limit_active": bool(r.aoa_limit_active),
            "roll_filt_rad": r.roll_filt_rad, "pitch_filt_rad": r.pitch_filt_rad, "thrust_filt_mps2": r.thrust_filt_mps2,
            "aoa_used_rad": r.aoa_used_rad, "airspeed_used_mps": r.airspeed_used_mps, "lift_mps2": r.lift_mps2,
            "lift_slope_mps2": r.lift_slope_mps2, "drag_slope_mps2": r.drag_slope_mps2,
            "wls_iterations": int(r.wls_iterations), "reference_ned_m": ref}


def _setpoint_dict(out, preset: str) -> dict:
    return {"q": list(out.q), "roll_rad": out.roll_rad, "pitch_rad": out.pitch_rad, "yaw_rad": out.yaw_rad,
            "throttle": out.throttle, "preset": preset, "mode": MODE_NAMES.get(int(out.record.mode), "?")}
