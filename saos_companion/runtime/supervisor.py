"""The safety supervisor: explicit states, and the only place that decides whether setpoints go out.

    WAITING  -> READY      inputs complete and fresh, autopilot heard
    READY    -> ENGAGED    the autopilot is armed and in the accepting mode (engage: auto), or
    READY    -> ENGAGING   PX4 with engage: auto — setpoints must already flow before the pilot can
                           select OFFBOARD, so they stream (PX4 ignores them outside OFFBOARD); or the
                           operator asked to engage (engage: request): setpoints flow for lead_s, then
                           the companion requests the mode. ENGAGED once the autopilot reports the mode
    ENGAGED  -> FAILSAFE   stale or invalid input, pose lost, outside the flight box, controller output
                           not finite
    ENGAGED  -> READY      the autopilot left the accepting mode (the pilot or its own failsafe took over)
    FAILSAFE -> READY      once the autopilot is out of the accepting mode (or, with reengage, inputs are
                           good again: -> ENGAGED)
    any      -> WAITING    the autopilot is lost (five heartbeats missed, or 1 s of silence)

Setpoints are sent only in ENGAGING and ENGAGED. ``update`` looks at the situation once per tick,
before the controller steps; a controller output that is not finite is the one thing known only
after the step, and ``fault`` is its transition (ENGAGING/ENGAGED -> FAILSAFE). Both return typed
``Transition`` records: the caller logs them, counts failsafes and picks severities from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class State(str, Enum):
    WAITING = "WAITING"
    READY = "READY"
    ENGAGING = "ENGAGING"
    ENGAGED = "ENGAGED"
    FAILSAFE = "FAILSAFE"


SENDING = frozenset((State.ENGAGING, State.ENGAGED))


@dataclass(frozen=True)
class Transition:
    t_s: float
    before: State
    after: State
    reason: str

    @property
    def failsafe(self) -> bool:
        return self.after == State.FAILSAFE

    def __str__(self) -> str:
        return f"{self.before.value} -> {self.after.value}: {self.reason}"


@dataclass
class Situation:
    """What the supervisor looks at, each tick."""

    now_s: float
    autopilot_alive: bool
    inputs_ok: bool
    problems: list[str]
    in_box: bool
    accepting_mode: bool
    armed: bool
    engage_requested: bool
    stream_before_mode: bool = False   # the autopilot needs setpoints before it enters the mode (PX4)


@dataclass
class Supervisor:
    engage_mode: str = "auto"
    lead_s: float = 1.0
    reengage: bool = False
    mode_timeout_s: float = 3.0
    state: State = State.WAITING
    entered_s: float = 0.0
    reason: str = ""

    @property
    def sending(self) -> bool:
        return self.state in SENDING

    def _go(self, state: State, now_s: float, reason: str, events: list[Transition]) -> None:
        if state != self.state:
            events.append(Transition(now_s, self.state, state, reason))
            self.state, self.entered_s, self.reason = state, now_s, reason

    def fault(self, now_s: float, reason: str) -> Transition | None:
        """What the controller produced must not be sent: FAILSAFE (None if not sending anyway)."""
        events: list[Transition] = []
        if self.sending:
            self._go(State.FAILSAFE, now_s, reason, events)
        return events[0] if events else None

    def wants_mode_request(self, now_s: float) -> bool:
        """In ENGAGING (request mode), once setpoints have flowed for lead_s: time to ask for the mode."""
        return self.engage_mode == "request" and self.state == State.ENGAGING and now_s - self.entered_s >= self.lead_s

    def update(self, s: Situation) -> list[Transition]:
        events: list[Transition] = []
        healthy = s.inputs_ok and s.in_box
        why_not = "; ".join(s.problems) if not s.inputs_ok else ("outside the flight box" if not s.in_box else "")
        if not s.autopilot_alive:
            if self.state in (State.ENGAGED, State.ENGAGING):
                self._go(State.FAILSAFE, s.now_s, "autopilot heartbeat lost", events)
            if self.state != State.FAILSAFE:
                self._go(State.WAITING, s.now_s, "autopilot heartbeat lost", events)
            return events
        st = self.state
        if st == State.WAITING:
            if s.inputs_ok:
                self._go(State.READY, s.now_s, "inputs complete and fresh", events)
        elif st == State.READY:
            if not s.inputs_ok:
                self._go(State.WAITING, s.now_s, why_not, events)
            elif s.armed and s.accepting_mode and healthy and self.engage_mode == "auto":
                self._go(State.ENGAGED, s.now_s, "autopilot in the accepting mode", events)
            elif s.armed and healthy and self.engage_mode == "auto" and s.stream_before_mode:
                self._go(State.ENGAGING, s.now_s, "streaming setpoints so that the mode can be selected", events)
            elif s.armed and healthy and self.engage_mode == "request" and s.engage_requested:
                self._go(State.ENGAGING, s.now_s, "engage requested: setpoints flow before the mode request",
                         events)
        elif st == State.ENGAGING:
            if not healthy:
                self._go(State.FAILSAFE, s.now_s, why_not, events)
            elif s.accepting_mode:
                self._go(State.ENGAGED, s.now_s, "autopilot switched to the accepting mode", events)
            elif self.engage_mode == "request" and s.now_s - self.entered_s > self.lead_s + self.mode_timeout_s:
                self._go(State.READY, s.now_s, "the autopilot did not switch mode", events)
            elif not s.armed:
                self._go(State.READY, s.now_s, "autopilot disarmed", events)
        elif st == State.ENGAGED:
            if not healthy:
                self._go(State.FAILSAFE, s.now_s, why_not, events)
            elif not s.accepting_mode:
                self._go(State.READY, s.now_s, "autopilot left the accepting mode", events)
        elif st == State.FAILSAFE:
            if not s.accepting_mode:
                self._go(State.READY if s.inputs_ok else State.WAITING, s.now_s,
                         "autopilot out of the accepting mode", events)
            elif self.reengage and healthy and s.armed:
                self._go(State.ENGAGED, s.now_s, "inputs good again (reengage)", events)
        return events
