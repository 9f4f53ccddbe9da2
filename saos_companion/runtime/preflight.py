"""``saos preflight``: is everything the controller needs arriving from this autopilot, fast enough?

Connects like ``saos run`` (same file, same link code), identifies the autopilot, requests the input
streams, measures for a few seconds the rate and age of every input, reads the parameters that
decide how the autopilot treats our setpoints, checks the serial bandwidth, and — interactively —
that the mocap frame is NED. Each check says PASS, WARN, FAIL or SKIP and what to change; only a FAIL
makes the exit code non-zero.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control.presets import preset_flags
from ..config import load_aircraft_config
from .config import CompanionConfig
from .flavours import flavour_of_autopilot
from .ground import param_name
from .inputs import CONTROL_RATE, INPUT_GROUPS, stream_requests
from .link import MavLink, mav
from .telemetry import TelemetryStore

PASS, WARN, FAIL, SKIP = "PASS", "WARN", "FAIL", "SKIP"
RATE_MARGIN = 0.8           # an input must arrive at >= 80 % of the rate the controller runs at
BANDWIDTH_WARN = 0.8        # of the serial line's capacity
PX4_LOSS_ACTIONS = {0: "Position", 1: "Altitude", 2: "Stabilized", 3: "Return", 4: "Land", 5: "Hold", 6: "Terminate",
                    7: "Disarm"}


@dataclass
class Check:
    name: str
    status: str
    measured: str
    needed: str
    fix: str = ""


def _serial_baud(connection: str, default: int) -> int | None:
    if connection.startswith(("udp", "tcp")) or ":" in connection.split(",")[0]:
        return None
    parts = connection.split(",")
    return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else default


class Preflight:
    def __init__(self, cfg: CompanionConfig, link: MavLink | None = None, say: Callable[[str], None] = print):
        self.cfg = cfg
        self.link = link if link is not None else MavLink(cfg.link)
        self.say = say
        self.aircraft = load_aircraft_config(cfg.aircraft, {"controller.rate_hz": cfg.rate_hz} if cfg.rate_hz else None)
        self.telemetry = TelemetryStore(cfg.safety, self.aircraft.controller.gravity_mps2)
        self.arrivals: dict[str, list[int]] = {}
        self.heartbeat = None
        self.version = None
        self.params: dict[str, float] = {}
        self.checks: list[Check] = []

    # --- listening ------------------------------------------------------------------------

    def _pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        next_hb = 0.0
        while time.monotonic() < end:
            if time.monotonic() >= next_hb:
                self.link.heartbeat()
                next_hb = time.monotonic() + 1.0
            for rx in self.link.drain():
                m = rx.msg
                kind = m.get_type()
                if not rx.from_autopilot:
                    continue
                if kind == "HEARTBEAT":
                    if flavour_of_autopilot(m.autopilot) is not None:
                        self.heartbeat = m
                elif kind == "AUTOPILOT_VERSION":
                    self.version = m.flight_sw_version
                elif kind == "PARAM_VALUE":
                    self.params[param_name(m.param_id)] = m.param_value
                self.telemetry.update(m, rx.t_ns)
                if kind == "NAMED_VALUE_FLOAT" and param_name(m.name) != "AOA":
                    continue
                self.arrivals.setdefault(kind, []).append(rx.t_ns)
            time.sleep(0.002)

    # --- the checks -----------------------------------------------------------------------

    def run(self, seconds: float = 4.0, frame_check: Callable[["Preflight"], list[Check]] | None = None) -> list[Check]:
        c = self.cfg
        self.say(f"listening on {c.link.connection} for the autopilot (system {c.link.autopilot_system}) ...")
        t_end = time.monotonic() + 5.0
        while self.heartbeat is None and time.monotonic() < t_end:
            self._pump(0.2)
        if self.heartbeat is None:
            self.checks.append(Check("autopilot", FAIL, "no heartbeat in 5 s", f"system {c.link.autopilot_system}, "
                                     f"component {c.link.autopilot_component}",
                                     "check wiring and baud rate; MAVLink 2 on that port (ArduPilot SERIALn_PROTOCOL 2, "
                                     "PX4 MAV_n_CONFIG); link.autopilot_system/component"))
            return self.checks
        flavour = flavour_of_autopilot(self.heartbeat.autopilot)
        self.link.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        for mid, interval_us in stream_requests(c.link.request_rate_hz):      # as `saos run` asks for them
            self.link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mid, interval_us)
        for name in flavour.preflight_params:
            self.link._send(self.link.mav.param_request_read_encode, c.link.autopilot_system,
                            c.link.autopilot_component, name.encode(), -1)
        self._pump(1.0)                      # let the requested rates take effect
        self.arrivals.clear()
        bytes0 = self.link.stats.bytes_received + self.link.stats.bytes_sent
        t0 = time.monotonic_ns()
        self.say(f"{flavour.name} autopilot heard; measuring the inputs for {seconds:g} s ...")
        self._pump(seconds)
        t1 = time.monotonic_ns()
        span = (t1 - t0) / 1e9
        version = ""
        if self.version:
            v = self.version
            version = f", firmware {(v >> 24) & 0xFF}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}"
        self.checks.append(Check("autopilot", PASS, f"{flavour.name}, system {self.heartbeat.get_srcSystem()}, mode "
                                 f"{flavour.mode_name(self.heartbeat.custom_mode)}{version}", "a PX4 or ArduPilot vehicle"))
        self._input_checks(span, t1, flavour)
        self._validity_check()
        self._param_checks(flavour)
        self._bandwidth_check(span, bytes0)
        if frame_check is not None:
            self.checks.extend(frame_check(self))
        else:
            self.checks.append(Check("mocap frame", SKIP, "not interactive", "pose moves north/east when the aircraft "
                                     "does", "run saos preflight in a terminal to do the move-the-aircraft step"))
        return self.checks

    def _input_checks(self, span: float, t_end: int, flavour) -> None:
        rate = min(self.aircraft.controller.rate_hz, self.cfg.link.request_rate_hz)
        needs_aoa = any(getattr(preset_flags(p), f) for p in (self.cfg.preset or self.aircraft.controller.preset,
                                                              "SAOS") for f in ("aoa_effectiveness", "aoa_limit"))
        sw = self.cfg.switch
        rc_used = any(ch > 0 for ch in (sw.rc_channel, sw.rc_search_channel, sw.rc_reference_channel))
        for g in INPUT_GROUPS:
            if g.name == "rc" and not rc_used:
                continue
            need = RATE_MARGIN * rate if g.preflight_hz is CONTROL_RATE else g.preflight_hz
            # what the controller cannot fly without fails; the AoA only when the presets flown use it
            severity = FAIL if g.required or g.name == "mode" or (g.name == "aoa" and needs_aoa) else WARN
            group, fix = g.name, g.preflight_fix
            best_kind, best = None, []
            for kind in g.messages:
                if len(self.arrivals.get(kind, [])) > len(best):
                    best_kind, best = kind, self.arrivals[kind]
            hz = len(best) / span
            if not best:
                self.checks.append(Check(group, severity, "no messages", f">= {need:g} Hz", fix))
                continue
            t = np.array(best)
            gap_ms = float(np.max(np.diff(t)) / 1e6) if len(t) > 1 else math.inf
            age_ms = (t_end - t[-1]) / 1e6
            status = PASS if hz >= need else severity
            self.checks.append(Check(group, status, f"{best_kind} {hz:.1f} Hz, age {age_ms:.0f} ms, longest gap "
                                     f"{gap_ms:.0f} ms", f">= {need:g} Hz", "" if status == PASS else fix))

    def _validity_check(self) -> None:
        rejected = sum(self.telemetry.rejected.values())
        total = rejected + sum(self.telemetry.accepted.values())
        share = rejected / total if total else 0.0
        status = PASS if share <= 0.01 else (WARN if share <= 0.05 else FAIL)
        self.checks.append(Check("input values", status, f"{rejected} of {total} rejected"
                                 + (f" (last: {self.telemetry.last_rejection})" if rejected else ""),
                                 "finite, in range, unit quaternions", "" if status == PASS else
                                 "see which field: NaN or out-of-range values from the autopilot"))

    def _param_checks(self, flavour) -> None:
        """The flavour's parameters that decide how it treats our setpoints, each by its rule."""
        c = self.cfg
        for name in flavour.preflight_params:
            if name not in self.params:
                self.checks.append(Check(f"param {name}", WARN, "could not be read", "readable", "check by hand"))
                continue
            ok, measured, needed, fix, severity = _param_rule(name, self.params[name], c,
                                                              self.aircraft.controller.rate_hz)
            self.checks.append(Check(f"param {name}", PASS if ok else severity, measured, needed, "" if ok else fix))

    def _bandwidth_check(self, span: float, bytes0: int) -> None:
        baud = _serial_baud(self.cfg.link.connection, self.cfg.link.baud)
        used = (self.link.stats.bytes_received + self.link.stats.bytes_sent - bytes0) / span
        if baud is None:
            self.checks.append(Check("bandwidth", SKIP, f"{used / 1000:.1f} kB/s (network link)", "-"))
            return
        capacity = baud / 10.0       # 8N1: ten bits a byte
        share = used / capacity
        setpoints = self.aircraft.controller.rate_hz * 51    # SET_ATTITUDE_TARGET on the wire, MAVLink 2
        status = PASS if (used + setpoints) / capacity <= BANDWIDTH_WARN else (WARN if share <= 1.0 else FAIL)
        self.checks.append(Check("bandwidth", status, f"{used / 1000:.1f} kB/s in+out + {setpoints / 1000:.1f} kB/s "
                                 f"setpoints of {capacity / 1000:.1f} kB/s at {baud} baud ({100 * (used + setpoints) / capacity:.0f} %)",
                                 f"<= {100 * BANDWIDTH_WARN:.0f} %", "" if status == PASS else
                                 "raise the baud rate or lower stream rates (the streams do not fit the line)"))


def _param_rule(name: str, v: float, c: CompanionConfig, rate_hz: float) -> tuple[bool, str, str, str, str]:
    """(ok, measured, needed, what to change, severity if not ok) for one autopilot parameter."""
    if name == "COM_OF_LOSS_T":
        return (0 < v <= 1.0, f"{v:g} s", "0 < t <= 1 s",
                "the time PX4 keeps flying a stale setpoint: set COM_OF_LOSS_T 0.5..1", WARN if v > 0 else FAIL)
    if name == "COM_OBL_RC_ACT":
        return (int(v) not in (6, 7), f"{int(v)} ({PX4_LOSS_ACTIONS.get(int(v), '?')})", "not Terminate/Disarm",
                "on setpoint loss PX4 would cut the motor or the aircraft: choose Hold (5) or Position (0)", WARN)
    if name == "MAV_FWDEXTSP":
        return (v >= 1, f"{v:g}", "1", "PX4 ignores SET_ATTITUDE_TARGET on this link unless MAV_FWDEXTSP is 1", FAIL)
    if name == "SYSID_THISMAV":
        return (int(v) == c.link.autopilot_system, f"{v:g}", f"{c.link.autopilot_system} (link.autopilot_system)",
                "make link.autopilot_system match", FAIL)
    if name == "TRIM_THROTTLE":
        return (v > 1, f"{v:g} %", "> 1", "ArduPlane ignores the setpoint's thrust unless TRIM_THROTTLE > 1", FAIL)
    if name == "SERIAL2_PROTOCOL":
        return (int(v) == 2, f"{v:g}", "2 (MAVLink 2) on the companion's port",
                "set SERIALn_PROTOCOL 2 on the port the companion uses", WARN)
    if name == "SCHED_LOOP_RATE":
        need = rate_hz / 0.8
        return (v >= need, f"{v:g} Hz", f">= {need:g} Hz", "streams are capped at 0.8 x SCHED_LOOP_RATE: raise it",
                WARN)
    return (True, f"{v:g}", "-", "", WARN)


def interactive_frame_check(pre: Preflight, ask: Callable[[str], str] = input) -> list[Check]:
    """Move the aircraft north, then east, by hand: the pose must follow in NED."""
    out = []
    for axis, name in ((0, "NORTH"), (1, "EAST")):
        pre._pump(0.3)
        if pre.telemetry.pose is None:
            return [Check("mocap frame", FAIL, "no pose", "a pose", "see the pose check")]
        before = np.array(pre.telemetry.pose.value[0])
        ask(f"move the aircraft about 0.5 m {name} and hold it there, then press Enter ")
        pre._pump(0.5)
        d = np.array(pre.telemetry.pose.value[0]) - before
        others = [i for i in range(3) if i != axis]
        ok = d[axis] > 0.3 and all(abs(d[i]) < 0.5 * d[axis] for i in others)
        out.append(Check(f"mocap frame {name.lower()}", PASS if ok else FAIL,
                         f"moved ({d[0]:+.2f}, {d[1]:+.2f}, {d[2]:+.2f}) m", f"+0.5 m along {'x' if axis == 0 else 'y'}",
                         "" if ok else "the mocap-to-NED conversion is wrong (OptiTrack is Y-up: x north, y east, "
                                       "z down must come out)"))
    return out
