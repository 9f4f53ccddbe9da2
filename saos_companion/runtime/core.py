"""The companion's core: one control tick as a function of the time and of what arrived — no I/O.

``CompanionCore.step(now_ns, inbox) -> Actions``. In: the autopilot's messages since the last tick
(validated into the telemetry store in arrival order, each with its arrival stamp) and the operator
commands drained from the queue. Out: what to send (a setpoint, mode requests, stream requests, a
heartbeat, the replies to commands and parameter requests), the events with the supervisor's typed
transitions, and an immutable record of the tick for the recorder and the views.

The core reads no clock and opens nothing (a step-duration timer can be injected); the shell
(``companion.py``) owns the link, the schedule, the command queue and the recorder. So the same
core runs in ``saos run`` and, on simulated time, in the tests.

The reference is stored once: the soaring position search holds it (``search.ref``), whether the
search runs or not; an operator's move sets where the search starts from.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..config import AircraftConfig, load_aircraft_config
from ..control.indi import ControllerInput, ControllerOutput, Reference, SaosController
from ..control.presets import PRESETS
from ..control.search import RUNNING, STATE_NAMES, PositionSearch
from .config import CompanionConfig
from .flavours import Flavour, MAV_MODE_FLAG_SAFETY_ARMED, flavour_of_autopilot
from .inputs import stream_requests
from .mavparams import PARAM_INDEX, PARAMS
from .operator import (AckReply, Command, Engage, MoveReference, ParamReply, ReadParams, Refuse, Search,
                       SetPreset, Unsupported)
from .supervisor import State, Situation, Supervisor, Transition
from .telemetry import TelemetryStore

HEARTBEAT_TIMEOUT_S = 5.5      # five missed 1 Hz heartbeats (MAVLink's usual link-loss rule)
SILENCE_TIMEOUT_S = 1.0        # ... or nothing at all from the autopilot for this long
MODE_REQUEST_RETRY_S = 1.0
STREAM_REQUESTS = 3            # a few times, a second apart: commands can be lost on the link
STREAM_RETRY_S = 1.0


# --- what goes in ---------------------------------------------------------------------------------

@dataclass
class Received:
    """One message as it arrived (the link stamps it with the monotonic clock)."""

    msg: Any
    t_ns: int
    from_autopilot: bool
    to_us: bool


@dataclass
class Inbox:
    messages: list[Received] = field(default_factory=list)     # from the autopilot, in arrival order
    commands: list[Command] = field(default_factory=list)      # from the queue, in posting order


# --- what comes out -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Event:
    t_s: float
    source: str
    text: str
    level: str = "info"                     # "warning": a failsafe, a refused command
    transition: Transition | None = None    # set for the supervisor's events


@dataclass(slots=True)
class Setpoint:
    q: tuple[float, float, float, float]
    throttle: float


@dataclass(frozen=True)
class AutopilotCommand:
    """A COMMAND_LONG to the autopilot: a mode request, a stream request."""

    command: int
    params: tuple[float, ...]
    mode: str = ""                          # the mode a DO_SET_MODE asks for


@dataclass(frozen=True)
class CommandAck:
    command: int
    result: int
    target_system: int
    target_component: int


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float
    index: int
    count: int


@dataclass(frozen=True)
class SearchStatus:
    state: str
    reference_ned_m: tuple[float, float, float]
    mean_cost: float
    steps: int
    best_cost: float
    best_ned_m: tuple[float, float, float]


@dataclass(slots=True)
class TickRecord:
    """The tick as it happened: what the recorder logs and the views show. A new one every tick, never
    changed afterwards (not frozen only because a frozen dataclass costs ~4 µs more to build, every tick)."""

    t_ns: int
    t_s: float
    tick: int
    state: State
    reason: str
    sending: bool
    flavour: Flavour | None
    autopilot_mode: int
    armed: bool
    preset: str
    reference_ned_m: tuple[float, float, float]
    position_ned_m: tuple[float, float, float] | None     # the latest valid pose, fresh or not
    input: ControllerInput | None
    output: ControllerOutput | None                        # None: the controller did not step
    setpoint: Setpoint | None                              # what goes out (None: nothing)
    imu_t_ns: int | None                                   # arrival of the IMU sample the step used
    step_ns: int | None                                    # the controller step's duration
    search: SearchStatus
    search_updated: bool                                   # the search ran its update this tick


@dataclass
class Actions:
    record: TickRecord
    setpoint: Setpoint | None = None
    commands: list[AutopilotCommand] = field(default_factory=list)
    replies: list[CommandAck | ParamValue] = field(default_factory=list)
    heartbeat: bool | None = None           # send one; True: MAV_STATE_ACTIVE, False: CRITICAL
    events: list[Event] = field(default_factory=list)

    @property
    def transitions(self) -> list[Transition]:
        return [e.transition for e in self.events if e.transition is not None]


# --- the core -------------------------------------------------------------------------------------

class CompanionCore:
    def __init__(self, cfg: CompanionConfig, t0_ns: int = 0, aircraft: AircraftConfig | None = None,
                 timer: Callable[[], int] = time.perf_counter_ns):
        """``t0_ns``: the monotonic time events count from; ``timer`` times the controller step."""
        self.cfg = cfg
        self.aircraft = aircraft if aircraft is not None else load_aircraft_config(
            cfg.aircraft, {"controller.rate_hz": cfg.rate_hz} if cfg.rate_hz else None)
        self.preset = (cfg.preset or self.aircraft.controller.preset).upper()
        if self.preset not in PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}")
        self.rate_hz = self.aircraft.controller.rate_hz
        self.period_ns = int(round(1e9 / self.rate_hz))
        self.ctrl = SaosController(self.aircraft, preset=self.preset)
        self.telemetry = TelemetryStore(cfg.safety, self.aircraft.controller.gravity_mps2)
        self.supervisor = Supervisor(cfg.engage.mode, cfg.engage.lead_s, cfg.engage.reengage)
        self.search = PositionSearch(self.aircraft.controller.search, cfg.reference_ned_m, cfg.heading_rad)
        self.search_every = self.search.ticks_per_update(self.rate_hz)
        self.heading_rad = cfg.heading_rad
        self.t0_ns = t0_ns
        self.timer = timer
        self.ticks = 0
        self.flavour: Flavour | None = None
        self.autopilot_mode = 0
        self.armed = False
        self.heartbeat_ns: int | None = None
        self.autopilot_seen_ns: int | None = None
        self.engage_requested = False
        self.mode_requested = False
        self.mode_requested_s = -math.inf
        self.streams_requested = 0
        self.streams_requested_s = -math.inf
        self.next_heartbeat_ns: int | None = None
        self.search_autostarted = False
        self.last_output: ControllerOutput | None = None
        self._search_status = self._search_snapshot()
        self._acts: Actions | None = None
        self._now_s = 0.0

    # --- the state in force ---------------------------------------------------------------------

    @property
    def reference(self) -> tuple[float, float, float]:
        """The reference in force (NED, m): the search's, which an operator's move also sets."""
        r = self.search.ref[:, 0]
        return float(r[0]), float(r[1]), float(r[2])

    def accepting_mode(self) -> bool:
        return self.flavour is not None and self.autopilot_mode == self.flavour.modes[self.flavour.accepting_mode]

    def alive(self, now_ns: int) -> bool:
        return (self.heartbeat_ns is not None and now_ns - self.heartbeat_ns < HEARTBEAT_TIMEOUT_S * 1e9
                and self.autopilot_seen_ns is not None and now_ns - self.autopilot_seen_ns < SILENCE_TIMEOUT_S * 1e9)

    def param_value(self, name: str) -> float:
        return PARAMS[PARAM_INDEX[name]].read(self.preset, self.reference)

    # --- one tick -------------------------------------------------------------------------------

    def step(self, now_ns: int, inbox: Inbox) -> Actions:
        self._now_s = now_s = (now_ns - self.t0_ns) / 1e9
        acts = self._acts = Actions(record=None)       # type: ignore[arg-type]  (set at the end)
        for rx in inbox.messages:
            self._receive(rx)
        for cmd in inbox.commands:
            self._apply(cmd)
        alive = self.alive(now_ns)
        if alive and self.cfg.link.request_streams and self.streams_requested < STREAM_REQUESTS and \
                now_s - self.streams_requested_s >= STREAM_RETRY_S:
            acts.commands += [AutopilotCommand(mav.MAV_CMD_SET_MESSAGE_INTERVAL, (mid, interval))
                              for mid, interval in stream_requests(self.cfg.link.request_rate_hz)]
            self.streams_requested += 1
            self.streams_requested_s = now_s
        tel, sv = self.telemetry, self.supervisor
        inp = tel.controller_input(now_ns)
        was_sending, was_engaged = sv.sending, sv.state == State.ENGAGED
        situation = Situation(now_s, alive, inp is not None, [] if inp is not None else tel.problems(now_ns),
                              self._in_box(), self.accepting_mode(), self.armed, self.engage_requested,
                              self.flavour is not None and self.flavour.streams_before_mode)
        for tr in sv.update(situation):
            self._transition(tr)
        if (self.aircraft.controller.search.enabled and sv.state == State.ENGAGED
                and self.search.state[0] == 0 and not self.search_autostarted):
            self.search_autostarted = True
            self._search("start", "config")
        search_updated = self._search_step()
        out = setpoint = step_ns = None
        if inp is not None:
            throttle = tel.throttle.value if tel.throttle else 0.0
            if sv.sending:
                if not was_sending or (sv.state == State.ENGAGED and not was_engaged):
                    # start from the current state; until ENGAGED the autopilot flew its own commands
                    self.ctrl.reset(inp, throttle=throttle)
                t = self.timer()
                out = self.ctrl.step(inp, Reference(self.reference, self.heading_rad))
                step_ns = self.timer() - t
                if out.valid:
                    setpoint = Setpoint(out.q, out.throttle)
                else:
                    tr = sv.fault(now_s, "controller output not finite")
                    if tr is not None:
                        self._transition(tr)
            else:
                self.ctrl.reset(inp, throttle=throttle)
        acts.setpoint = setpoint
        self._mode_requests(now_s, was_sending)
        if self.next_heartbeat_ns is None or now_ns >= self.next_heartbeat_ns:
            acts.heartbeat = sv.state != State.FAILSAFE
            self.next_heartbeat_ns = now_ns + int(1e9 / self.cfg.link.heartbeat_hz)
        self.last_output = out
        pose = tel.pose
        acts.record = TickRecord(now_ns, now_s, self.ticks, sv.state, sv.reason, sv.sending, self.flavour,
                                 self.autopilot_mode, self.armed, self.preset, self.reference,
                                 pose.value[0] if pose is not None else None, inp, out, setpoint,
                                 tel.imu.t_ns if out is not None else None, step_ns, self._search_status,
                                 search_updated)
        self.ticks += 1
        self._acts = None
        return acts

    # --- inputs ---------------------------------------------------------------------------------

    def _receive(self, rx: Received) -> None:
        if self.autopilot_seen_ns is None or rx.t_ns > self.autopilot_seen_ns:
            self.autopilot_seen_ns = rx.t_ns
        if rx.msg.get_type() == "HEARTBEAT":
            self._on_heartbeat(rx.msg, rx.t_ns)
        else:
            self.telemetry.update(rx.msg, rx.t_ns)

    def _on_heartbeat(self, m: Any, t_ns: int) -> None:
        f = flavour_of_autopilot(m.autopilot)
        if f is None:
            return
        if self.flavour is None:
            self._event("link", f"autopilot {f.name} (system {self.cfg.link.autopilot_system})")
        self.flavour = f
        if m.custom_mode != self.autopilot_mode and self.heartbeat_ns is not None:
            self._event("autopilot", f"mode {f.mode_name(self.autopilot_mode)} -> {f.mode_name(m.custom_mode)}")
        self.autopilot_mode = m.custom_mode
        self.armed = bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        self.heartbeat_ns = t_ns

    def _in_box(self) -> bool:
        if self.telemetry.pose is None:
            return True
        b = self.cfg.safety.flight_box_ned_m
        x, y, z = self.telemetry.pose.value[0]
        return b[0] <= x <= b[1] and b[2] <= y <= b[3] and b[4] <= z <= b[5]

    # --- events ---------------------------------------------------------------------------------

    def _event(self, source: str, text: str, level: str = "info", transition: Transition | None = None) -> None:
        self._acts.events.append(Event(self._now_s, source, text, level, transition))

    def _transition(self, tr: Transition) -> None:
        self._event("supervisor", str(tr), "warning" if tr.failsafe else "info", tr)

    # --- operator commands ----------------------------------------------------------------------

    def _apply(self, cmd: Command) -> None:
        result = mav.MAV_RESULT_ACCEPTED
        if isinstance(cmd, SetPreset):
            ok = self._set_preset(cmd.name, cmd.source)
        elif isinstance(cmd, MoveReference):
            ok = self._move_reference(cmd)
        elif isinstance(cmd, Search):
            ok = self._search(cmd.action, cmd.source)
        elif isinstance(cmd, Engage):
            self.engage_requested = True
            self._event(cmd.source, "engage requested")
            ok = True
        elif isinstance(cmd, Refuse):
            self._event(cmd.source, cmd.text, "warning")
            ok = False
        elif isinstance(cmd, Unsupported):
            ok, result = False, mav.MAV_RESULT_UNSUPPORTED
        elif isinstance(cmd, ReadParams):
            ok = True
        else:
            raise TypeError(f"not an operator command: {cmd!r}")
        reply = cmd.reply
        if isinstance(reply, AckReply):
            if not ok and result == mav.MAV_RESULT_ACCEPTED:
                result = mav.MAV_RESULT_DENIED
            self._acts.replies.append(CommandAck(reply.command, result, reply.target_system,
                                                 reply.target_component))
        elif isinstance(reply, ParamReply):
            for name in reply.names:
                self._acts.replies.append(ParamValue(name, self.param_value(name), PARAM_INDEX[name], len(PARAMS)))

    def _set_preset(self, name: str, source: str) -> bool:
        name = name.upper()
        if name not in PRESETS:
            self._event(source, f"refused unknown preset {name!r}", "warning")
            return False
        if name != self.preset:
            self.ctrl.set_preset(name)
            self._event(source, f"preset {self.preset} -> {name}")
            self.preset = name
        return True

    def _move_reference(self, cmd: MoveReference) -> bool:
        old = self.reference
        if cmd.relative:
            if not all(math.isfinite(v) for v in cmd.ned_m):
                self._event(cmd.source, f"refused reference step {cmd.ned_m}: not finite", "warning")
                return False
            new = tuple(o + float(d) for o, d in zip(old, cmd.ned_m))
        else:
            new = tuple(o if not math.isfinite(v) else float(v) for v, o in zip(cmd.ned_m, old))
        b = self.cfg.safety.flight_box_ned_m
        if not (b[0] <= new[0] <= b[1] and b[2] <= new[1] <= b[3] and b[4] <= new[2] <= b[5]):
            self._event(cmd.source, f"refused reference {new}: outside the flight box", "warning")
            return False
        s = self.search
        running = s.state[0] == RUNNING
        s.initial[:, 0] = new             # a hand-set reference is where the search starts again
        s.reset()
        if running:
            s.start()
        self._search_status = self._search_snapshot()
        self._event(cmd.source, f"reference -> ({new[0]:.2f}, {new[1]:.2f}, {new[2]:.2f}) m")
        return True

    def _search(self, action: str, source: str) -> bool:
        s = self.search
        if action == "toggle":
            action = "pause" if s.state[0] == RUNNING else "start"
        if action == "start":
            s.start()
        elif action == "pause":
            s.pause()
        elif action == "reset":
            s.reset()                     # back to the last hand-set reference
        else:
            self._event(source, f"refused search action {action!r}", "warning")
            return False
        self._search_status = self._search_snapshot()
        self._event(source, f"search {action}: {STATE_NAMES[int(s.state[0])]}")
        return True

    # --- the soaring position search ------------------------------------------------------------

    def _search_snapshot(self) -> SearchStatus:
        s = self.search
        return SearchStatus(STATE_NAMES[int(s.state[0])], self.reference, float(s.mean[0]), int(s.steps[0]),
                            float(s.best_cost[0]), tuple(float(v) for v in s.best_ref[:, 0]))

    def _search_step(self) -> bool:
        """At the search's rate while engaged: update (it moves the reference when it decides to)."""
        if self.search.state[0] != RUNNING or self.supervisor.state != State.ENGAGED or self.ticks % self.search_every:
            return False
        tel = self.telemetry
        pose, rates, thr = tel.pose, tel.rates, tel.throttle
        if pose is None:
            return False
        q = rates.value[1] if rates is not None else 0.0
        throttle = self.last_output.throttle if self.last_output is not None else (thr.value if thr else 0.0)
        moved = self.search.update(pose.value[0], pose.value[1], throttle, q)
        self._search_status = self._search_snapshot()
        if moved[0]:
            new = self.reference
            self._event("search", f"reference -> ({new[0]:.2f}, {new[1]:.2f}, {new[2]:.2f}) m, "
                                  f"step {int(self.search.steps[0])}")
        return True

    # --- mode requests --------------------------------------------------------------------------

    def _mode_request(self, mode: str) -> None:
        command, params = self.flavour.set_mode_command(mode)
        self._acts.commands.append(AutopilotCommand(command, params, mode))

    def _mode_requests(self, now_s: float, was_sending: bool) -> None:
        sv, f = self.supervisor, self.flavour
        if f is None:
            return
        if sv.state == State.ENGAGING and sv.wants_mode_request(now_s) and (
                not self.mode_requested or now_s - self.mode_requested_s >= MODE_REQUEST_RETRY_S):
            self._mode_request(f.accepting_mode)          # repeated: a lossy link may drop it
            if not self.mode_requested:
                self._event("companion", f"requested {f.accepting_mode}")
            self.mode_requested, self.mode_requested_s = True, now_s
        if sv.state != State.ENGAGING:
            self.mode_requested = False
        if sv.state == State.FAILSAFE and was_sending:
            self.engage_requested = False
            if self.cfg.safety.failsafe_action == "hold":
                self._mode_request(f.fallback_mode)
                self._event("companion", f"failsafe: requested {f.fallback_mode}", "warning")
            else:
                self._event("companion", "failsafe: setpoints stopped, the autopilot's own failsafe takes over",
                            "warning")
