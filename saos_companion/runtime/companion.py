"""The companion's shell: the link, the schedule, the command queue and the recorder around the core.

One ``tick`` reads what arrived (every message stamped on arrival), passes the autopilot's telemetry
and the queued operator commands to ``core.step`` (``core.py``: no I/O, the whole control logic),
sends what its actions say and hands the tick to the recorder (history, events, flight log and any
other subscriber). ``run`` calls ``tick`` on a monotonic deadline schedule (no drift: deadlines are
start + k * period; a late tick is counted as an overrun and the schedule skips ahead rather than
bursting), draining the link while it waits; or, with ``loop.trigger: telemetry``, as each IMU
sample arrives.

Every command source posts to one queue (``post``, or the helpers below): the ground station's
COMMAND_LONG/PARAM_* and the pilot's RC switches as they arrive here, the terminal's keys and any
timer from their own threads. The queue is drained at the start of a tick, so nothing but the loop
thread ever changes the core's state.
"""

from __future__ import annotations

import select
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..control.indi import Reference
from . import ground
from .config import CompanionConfig
from .core import Actions, CommandAck, CompanionCore, Event, Inbox, TickRecord
from .history import Ring
from .inputs import IMU_MESSAGES
from .link import Link, MavLink
from .operator import CommandQueue, Engage, MoveReference, Search, SetPreset, Command
from .rc import RcSwitches
from .recorder import LogSink, Recorder, TickBundle
from .sdnotify import Notifier
from .watchdog import LoopWatchdog

SPIN_NS = 300_000          # busy-wait the last 0.3 ms before a deadline (sleep is coarser than that)
LOGGING_SWITCH_INTERVAL_S = 0.001
WRITER_MARGIN_NS = 400_000   # the log writer stops this long before the next tick
STATS_KEPT = 200_000        # per-tick timing values kept (33 min at 100 Hz)


def _ring(dtype=float) -> Ring:
    return Ring(STATS_KEPT, dtype)


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0
    period_error_us: Ring = field(default_factory=_ring)
    latency_us: Ring = field(default_factory=_ring)
    step_us: Ring = field(default_factory=_ring)
    sent_ns: Ring = field(default_factory=lambda: _ring(np.int64))
    tick_us: Ring = field(default_factory=_ring)   # the whole tick's duration
    log_us: Ring = field(default_factory=_ring)    # of which: handing the tick to the recorder's subscribers


class Companion:
    def __init__(self, cfg: CompanionConfig, link: Link | None = None,
                 on_event: Callable[[Event], None] | None = None, log=None, notifier: Notifier | None = None,
                 clock: Callable[[], int] = time.monotonic_ns):
        """``notifier``: systemd's notification socket (default: from the environment; a no-op outside
        systemd). ``clock``: stamps the ticks (``run`` keeps its schedule on the real monotonic clock)."""
        self.cfg = cfg
        self.clock = clock
        self.t0_ns = clock()
        self.core = CompanionCore(cfg, self.t0_ns)
        self.aircraft = self.core.aircraft
        self.period_ns = self.core.period_ns
        self.link = link if link is not None else MavLink(cfg.link)
        self.queue = CommandQueue()
        self.rc = RcSwitches(cfg.switch, cfg.reference_ned_m)
        self.recorder = Recorder(on_event)
        self.stats = LoopStats()
        self.status: TickRecord | None = None          # the last tick, for the views
        self.stop_event = threading.Event()
        self.watchdog = LoopWatchdog(notifier if notifier is not None else Notifier.from_env(), self.period_ns,
                                     self._status_line)
        self.log = log                                  # a flightlog.FlightLog, or None
        self.unix_offset_ns = time.time_ns() - time.monotonic_ns()
        self._pending: list = []          # the autopilot's messages since the last tick (the core's inbox)
        self._received: list = []         # everything received since the last tick (the recorder's)
        self._sent: list = []             # everything sent since the last tick: (t_ns, msg)
        self._imu_arrived = False
        self._period_error_us: float | None = None      # the running tick's (the log's, without a ring lookup)
        self._record_messages = False
        self._windows: list = []          # subscribers that work between ticks (pause/resume)
        if log is not None:
            self.subscribe(LogSink(log))

    def subscribe(self, sink) -> None:
        """A consumer of every tick (the flight log; a live view): ``sink.publish(bundle)`` gets each tick's
        ``recorder.TickBundle`` on the loop thread and must return at once (queue it, work elsewhere). A sink
        with ``pause()`` and ``resume(until_ns)`` is told when each tick starts and until when it may work
        after it (``flightlog.window``)."""
        self.recorder.subscribe(sink)
        if hasattr(sink, "pause") and hasattr(sink, "resume"):
            self._windows.append(sink)
        if not self._record_messages:
            self._record_messages = True
            self.link.on_send = lambda msg: self._sent.append((self.clock(), msg))

    def unsubscribe(self, sink) -> None:
        """No more ticks for ``sink`` (call it on the loop thread between ticks, e.g. from ``run``'s
        ``on_tick``). Its window stays as the last tick left it, closed once that window has passed: what its
        worker still holds waits, and goes out between ticks should it be subscribed again."""
        self.recorder.sinks.remove(sink)
        if sink in self._windows:
            self._windows.remove(sink)

    # --- command sources (any thread) -------------------------------------------------------------

    def post(self, command: Command) -> None:
        self.queue.post(command)

    def set_preset(self, name: str, source: str) -> None:
        self.post(SetPreset(name, source))

    def move_reference(self, x: float, y: float, z: float, source: str, relative: bool = False) -> None:
        self.post(MoveReference((x, y, z), source, relative))

    def search_command(self, action: str, source: str) -> None:
        """start | pause | reset | toggle the soaring position search."""
        self.post(Search(action, source))

    def request_engage(self, source: str = "operator") -> None:
        """Engage (engage: request): start the setpoint stream, then ask for the mode."""
        self.post(Engage(source))

    # --- what the views and tests read (the loop thread writes it) ----------------------------------

    @property
    def on_event(self):
        return self.recorder.on_event

    @on_event.setter
    def on_event(self, fn) -> None:
        self.recorder.on_event = fn

    @property
    def events(self) -> list[Event]:
        return self.recorder.events

    @property
    def samples(self):
        return self.recorder.samples

    @property
    def supervisor(self):
        return self.core.supervisor

    @property
    def telemetry(self):
        return self.core.telemetry

    @property
    def search(self):
        return self.core.search

    @property
    def ctrl(self):
        return self.core.ctrl

    @property
    def preset(self) -> str:
        return self.core.preset

    @property
    def flavour(self):
        return self.core.flavour

    @property
    def heartbeat_ns(self) -> int | None:
        return self.core.heartbeat_ns

    @property
    def ref(self) -> Reference:
        return Reference(self.core.reference, self.core.heading_rad)

    # --- incoming -------------------------------------------------------------------------------

    def _drain(self) -> None:
        received = self.link.drain()
        if not received:
            return
        if self._record_messages:
            self._received += received
        for rx in received:
            if rx.from_autopilot:
                self._pending.append(rx)
                kind = rx.msg.get_type()
                if kind in IMU_MESSAGES:
                    self._imu_arrived = True
                elif kind == "RC_CHANNELS":
                    for cmd in self.rc.update(rx.msg):
                        self.queue.post(cmd)
            if rx.to_us:
                cmd = ground.decode(rx.msg)
                if cmd is not None:
                    self.queue.post(cmd)

    # --- the tick -------------------------------------------------------------------------------

    def tick(self, now_ns: int | None = None) -> Actions:
        for w in self._windows:
            w.pause()
        started = time.monotonic_ns()
        try:
            self._drain()
            now_ns = self.clock() if now_ns is None else now_ns
            inbox = Inbox(self._pending, self.queue.drain())
            self._pending = []
            self._imu_arrived = False
            acts = self.core.step(now_ns, inbox)
            sent = self._execute(acts)
            self._record(acts, sent)
            return acts
        finally:
            until = started + self.period_ns - WRITER_MARGIN_NS   # the writers may work until shortly before
            for w in self._windows:                               # the next tick
                w.resume(until)

    def _execute(self, acts: Actions) -> bool:
        """Send what the core decided; whether the setpoint left."""
        link = self.link
        for r in acts.replies:
            if isinstance(r, CommandAck):
                link.ack(r.command, r.result, r.target_system, r.target_component)
            else:
                link.param_value(r.name, r.value, r.index, r.count)
        for c in acts.commands:
            link.command(c.command, *c.params)
        sent = False
        rec = acts.record
        if acts.setpoint is not None and link.setpoint(acts.setpoint.q, acts.setpoint.throttle):
            sent = True   # latency: the age of the IMU sample (the INDI-critical input) at send
            t_sent = self.clock()
            self.stats.sent_ns.append(t_sent)
            self.stats.latency_us.append((t_sent - rec.imu_t_ns) / 1e3)
        if acts.heartbeat is not None:
            link.heartbeat(active=acts.heartbeat)
        if rec.step_ns is not None:
            self.stats.step_us.append(rec.step_ns / 1e3)
        return sent

    def _record(self, acts: Actions, sent: bool) -> None:
        st = self.stats
        st.ticks += 1
        self.status = acts.record
        self.recorder.tick(acts.record, acts.events, sent)
        if self.recorder.sinks:
            t0 = time.perf_counter_ns()
            self.recorder.publish(self._bundle(acts))
            st.log_us.append((time.perf_counter_ns() - t0) / 1e3)

    def _bundle(self, acts: Actions) -> TickBundle:
        st, ls = self.stats, self.link.stats
        timing = (self._period_error_us,
                  acts.record.step_ns / 1e3 if acts.record.step_ns is not None else None, st.ticks - 1, st.overruns,
                  self.log.dropped if self.log is not None else 0, ls.bytes_received, ls.bytes_sent,
                  ls.sequence_gaps, ls.bad_data)
        b = TickBundle(acts.record, timing, self._received, self._sent, acts.events, self.unix_offset_ns)
        self._received, self._sent = [], []
        return b

    # --- the loop -------------------------------------------------------------------------

    def _wait_until(self, deadline_ns: int) -> None:
        fd = self.link.fd
        while True:
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0:
                return
            if remaining > SPIN_NS:
                timeout = (remaining - SPIN_NS) / 1e9
                if fd is not None:
                    readable, _, _ = select.select([fd], [], [], timeout)
                    if readable:
                        self._drain()
                else:
                    time.sleep(timeout)
            # spin the last fraction of a millisecond

    def _wait_for_imu(self, watchdog_ns: int) -> None:
        """Until an IMU message has arrived since the last tick, or the watchdog deadline."""
        fd = self.link.fd
        while not self._imu_arrived:
            remaining = watchdog_ns - time.monotonic_ns()
            if remaining <= 0:
                return
            if fd is not None:
                select.select([fd], [], [], remaining / 1e9)
            else:
                time.sleep(min(remaining / 1e9, 0.0005))
            self._drain()

    def run(self, duration_s: float | None = None, on_tick: Callable[["Companion"], None] | None = None) -> None:
        try:
            self._run(duration_s, on_tick)
        finally:
            self.watchdog.stopping()  # an orderly stop: the pings end on purpose

    def _run(self, duration_s: float | None, on_tick: Callable[["Companion"], None] | None) -> None:
        if self._windows:
            # should a writer (the log's, the live view's) still hold the interpreter lock when the loop wakes
            # up, a short switch interval (default 5 ms) makes it hand over within a millisecond
            sys.setswitchinterval(LOGGING_SWITCH_INTERVAL_S)
        if self.cfg.loop.trigger == "telemetry":
            return self._run_on_telemetry(duration_s, on_tick)
        start = time.monotonic_ns()
        k = 0
        while not self.stop_event.is_set():
            deadline = start + k * self.period_ns
            if duration_s is not None and deadline - start >= duration_s * 1e9:
                break
            self._wait_until(deadline)
            t = time.monotonic_ns()
            self._period_error_us = (t - deadline) / 1e3
            self.stats.period_error_us.append(self._period_error_us)
            self.tick(t)
            done = time.monotonic_ns()
            self.stats.tick_us.append((done - t) / 1e3)
            self.watchdog.tick(done, t - deadline, done - t)
            if on_tick is not None:
                on_tick(self)
            k += 1
            late = (time.monotonic_ns() - start) // self.period_ns
            if late > k:                      # the step took longer than a period: skip, do not burst
                self.stats.overruns += late - k
                k = late

    def _run_on_telemetry(self, duration_s, on_tick) -> None:
        start = last = time.monotonic_ns()
        watchdog = int(1.5 * self.period_ns)
        while not self.stop_event.is_set():
            if duration_s is not None and time.monotonic_ns() - start >= duration_s * 1e9:
                break
            self._wait_for_imu(last + watchdog)
            t = time.monotonic_ns()
            self._period_error_us = (t - last - self.period_ns) / 1e3
            self.stats.period_error_us.append(self._period_error_us)
            if t - last > watchdog:
                self.stats.overruns += 1
            lateness = t - last - self.period_ns
            last = t
            self.tick(t)
            done = time.monotonic_ns()
            self.stats.tick_us.append((done - t) / 1e3)
            self.watchdog.tick(done, lateness, done - t)
            if on_tick is not None:
                on_tick(self)

    def stop(self) -> None:
        self.stop_event.set()         # may be called from a signal handler: nothing else here

    def _status_line(self) -> str:
        """One line for ``systemctl status``."""
        sv = self.core.supervisor
        return (f"{sv.state.value} preset {self.core.preset}, {self.stats.ticks} ticks, {self.stats.overruns} "
                f"overruns, {self.link.stats.sent_setpoints} setpoints" + (f" ({sv.reason})" if sv.reason else ""))

    def close(self) -> None:
        self.link.close()
