"""NaN, inf, out-of-range and stale values in every input field, with the companion engaged.

The defined behaviour (docs/runtime.md, telemetry.py): a message with an invalid field is rejected,
counted, and never used; its group keeps the previous valid sample, which goes stale after the
group's timeout. So, per field:

- one bad sample among good ones: rejected, the companion stays engaged (the next good sample keeps
  the input fresh) and no controller step ever sees the bad value;
- bad values from then on, or the stream stopping: for the required inputs (pose, attitude, IMU,
  airspeed) no setpoint later than two loop periods after the group went stale (last valid sample +
  timeout), FAILSAFE naming the group; for the optional AoA no failsafe: within two periods of its
  timeout the controller uses pitch instead (``aoa_valid`` False), and keeps sending;
- ground-station commands and parameters with NaN/inf/huge values change nothing.

Most cases run at unit level on a fake clock: hand-made MAVLink frames are delivered to the companion's
in-memory link at the fake time and ``Companion.tick(now)`` is driven with it; every frame it sends is
parsed back and every SET_ATTITUDE_TARGET checked. A few closed-loop cases fly the SITL on simulated
time (``simflight``) with one field of its telemetry poisoned. The session-wide setpoint guard
(tests/conftest.py) is tested at the end.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

import bench_modules

from pymavlink.dialects.v20 import ardupilotmega as mav

from saos_companion.runtime.companion import Companion
from saos_companion.runtime.config import load_companion_config
from saos_companion.runtime.core import HEARTBEAT_TIMEOUT_S, SILENCE_TIMEOUT_S
from saos_companion.runtime.flavours import PX4
from saos_companion.runtime.link import MemoryLink
from saos_companion.runtime.sdnotify import Notifier
from saos_companion.runtime.supervisor import State
from saos_companion.runtime.telemetry import MG_TO_MPS2, quat_from_euler_zyx

from simflight import FakeClock, GroundStation, SimFlight

fuzz = bench_modules.load("fuzz")          # the oracle of bench/fuzz.py

REF = (1.1, 0.0, -2.8)                 # the default config's reference
PITCH = math.radians(2.0)
AOA_DEG = 8.0                          # differs from the pitch: the fallback is visible
AIRSPEED = 10.0
FAULT_AT = 30                          # tick at which the fault starts (engaged since tick 1)
AFTER = 55                             # ticks run after it (0.55 s at 100 Hz: beyond every timeout)
EVERY = {"LOCAL_POSITION_NED": 1, "ODOMETRY": 1, "ATTITUDE_QUATERNION": 1, "ATTITUDE": 1, "HIGHRES_IMU": 1,
         "SCALED_IMU": 1, "VFR_HUD": 5, "AIRSPEED": 5, "NAMED_VALUE_FLOAT": 2, "AOA_SSA": 2}   # ticks: 100, 20, 50 Hz
SOURCES = {"pose": ("LOCAL_POSITION_NED", "ODOMETRY"), "attitude": ("ATTITUDE_QUATERNION", "ATTITUDE"),
           "imu": ("HIGHRES_IMU", "SCALED_IMU"), "airspeed": ("VFR_HUD", "AIRSPEED"),
           "aoa": ("NAMED_VALUE_FLOAT", "AOA_SSA")}
GROUP = {k: g for g, ks in SOURCES.items() for k in ks}
# per source: the fields that carry an input, and out-of-range values for each (None: no range defined)
DEG = math.pi / 180
FIELDS = {
    "LOCAL_POSITION_NED": {"x": [1000.5], "y": [-1000.5], "z": [1000.5], "vx": [100.5], "vy": [-100.5], "vz": [100.5]},
    "ODOMETRY": {"x": [-1000.5], "y": [1000.5], "z": [-1e30], "vx": [-100.5], "vy": [100.5], "vz": [1e30]},
    "ATTITUDE_QUATERNION": {"q1": [1.2], "q2": [0.4], "q3": [-0.4], "q4": [0.4]},      # the norm leaves 1 ± 0.05
    "ATTITUDE": {"roll": [math.pi + 0.05], "pitch": [-(math.pi / 2 + 0.05)], "yaw": None},
    "HIGHRES_IMU": {"xacc": [160.5], "yacc": [-160.5], "zacc": [-1e30]},
    "SCALED_IMU": {"xacc": [16400], "yacc": [-16400], "zacc": [-32768]},                # mG, int16: no NaN
    "VFR_HUD": {"airspeed": [40.5, -1.0]},
    "AIRSPEED": {"airspeed": [40.5, -0.5], "flags": [1]},                               # flags bit 0: unhealthy
    "NAMED_VALUE_FLOAT": {"value": [30.5, -25.5]},                                      # degrees
    "AOA_SSA": {"AOA": [45.0, -1e30]},
}
INTEGER_FIELDS = {("SCALED_IMU", f) for f in ("xacc", "yacc", "zacc")} | {("AIRSPEED", "flags")}


def _rotate_to_body(q, v):
    w, x, y, z = q
    return tuple(fuzz._f32(c) for c in _rot((w, -x, -y, -z), v))


def _rot(q, v):
    w, x, y, z = q
    vx, vy, vz = v
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    return (vx + 2 * (w * cx + y * cz - z * cy), vy + 2 * (w * cy + z * cx - x * cz), vz + 2 * (w * cz + x * cy - y * cx))


Q = quat_from_euler_zyx(0.0, PITCH, 0.0)
F_BODY = _rotate_to_body(Q, (0.0, 0.0, -9.81))         # a steady aircraft's specific force


def healthy(kind: str) -> dict:
    """The fields of a valid message of ``kind``: hovering at the reference, level, 10 m/s, 8 deg AoA."""
    x, y, z = REF
    if kind == "LOCAL_POSITION_NED":
        return dict(time_boot_ms=0, x=x, y=y, z=z, vx=0.0, vy=0.0, vz=0.0)
    if kind == "ODOMETRY":
        return dict(time_usec=0, frame_id=mav.MAV_FRAME_LOCAL_NED, child_frame_id=mav.MAV_FRAME_BODY_FRD, x=x, y=y,
                    z=z, q=list(Q), vx=0.0, vy=0.0, vz=0.0, rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0,
                    pose_covariance=[math.nan] * 21, velocity_covariance=[math.nan] * 21, reset_counter=0,
                    estimator_type=0, quality=100)
    if kind == "ATTITUDE_QUATERNION":
        return dict(time_boot_ms=0, q1=Q[0], q2=Q[1], q3=Q[2], q4=Q[3], rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0,
                    repr_offset_q=[0.0] * 4)
    if kind == "ATTITUDE":
        return dict(time_boot_ms=0, roll=0.0, pitch=PITCH, yaw=0.0, rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0)
    if kind == "HIGHRES_IMU":
        return dict(time_usec=0, xacc=F_BODY[0], yacc=F_BODY[1], zacc=F_BODY[2], xgyro=0.0, ygyro=0.0, zgyro=0.0,
                    xmag=0.2, ymag=0.0, zmag=0.4, abs_pressure=1013.0, diff_pressure=0.6, pressure_alt=2.8,
                    temperature=20.0, fields_updated=0x1FFF, id=0)
    if kind == "SCALED_IMU":
        mg = [int(round(c / MG_TO_MPS2)) for c in F_BODY]
        return dict(time_boot_ms=0, xacc=mg[0], yacc=mg[1], zacc=mg[2], xgyro=0, ygyro=0, zgyro=0, xmag=0, ymag=0,
                    zmag=0, temperature=2000)
    if kind == "VFR_HUD":
        return dict(airspeed=AIRSPEED, groundspeed=0.5, heading=0, throttle=2, alt=2.8, climb=0.0)
    if kind == "AIRSPEED":
        return dict(id=0, airspeed=AIRSPEED, temperature=2000, raw_press=math.nan, flags=2)
    if kind == "NAMED_VALUE_FLOAT":
        return dict(time_boot_ms=0, name=b"AOA", value=AOA_DEG)
    if kind == "AOA_SSA":
        return dict(time_usec=0, AOA=AOA_DEG, SSA=0.0)
    if kind == "HEARTBEAT":
        return dict(type=mav.MAV_TYPE_FIXED_WING, autopilot=PX4.autopilot_id, base_mode=128 | 1,
                    custom_mode=PX4.modes["OFFBOARD"], system_status=mav.MAV_STATE_ACTIVE, mavlink_version=3)
    raise ValueError(kind)


class Rig:
    """An engaged companion fed hand-made telemetry on a fake clock (see the module docstring)."""

    def __init__(self, sources=None, overrides=None):
        cfg = load_companion_config("default", {"preset": "SAOS", "link.request_streams": False, **(overrides or {})})
        self.clock = FakeClock()
        self.link = MemoryLink(cfg.link, self.clock)
        self.comp = comp = Companion(cfg, link=self.link, clock=self.clock, notifier=Notifier())
        self.sf = cfg.safety
        self.period = comp.period_ns
        self.t = comp.t0_ns
        self.k = 0
        self.sources = {"pose": "LOCAL_POSITION_NED", "attitude": "ATTITUDE_QUATERNION", "imu": "HIGHRES_IMU",
                        "airspeed": "VFR_HUD", "aoa": "NAMED_VALUE_FLOAT", **(sources or {})}
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.wire = mav.MAVLink(None)
        self.wire.robust_parsing = True
        self.faults: dict[str, tuple] = {}        # kind -> (field, value, start tick, once) or (None, "stale", ...)
        self.last_valid: dict[str, int] = {}
        self.bad_sent: dict[str, int] = {}
        self.sent: list[int] = []                 # fake time of every setpoint the core decided to send
        self.steps: list[tuple] = []              # (t, input, output)
        self.states: list[State] = []             # after each tick
        self.wire_setpoints: list = []
        self.wire_acks: list = []
        self.heartbeats = True
        self.silent_from: int | None = None

    def fault(self, kind, field, value, once=False, at=FAULT_AT):
        self.faults[kind] = (field, value, at, once)

    def stop(self, kind, at=FAULT_AT):
        self.faults[kind] = (None, "stale", at, False)

    def _inject(self, kind, fields):
        self.link.deliver(fuzz._cls(kind)(**fields).pack(self.enc))      # as received: float32, MAVLink 2

    def tick(self):
        k = self.k
        self.clock.t_ns = self.t
        if self.silent_from is None or k < self.silent_from:
            if self.heartbeats and k % 50 == 0:
                self._inject("HEARTBEAT", healthy("HEARTBEAT"))
            for kind in self.sources.values():
                if k % EVERY[kind]:
                    continue
                fields = healthy(kind)
                name, value, at, once = self.faults.get(kind, (None, None, 1 << 30, False))
                if k >= at and (not once or k == at):
                    if value == "stale":
                        continue
                    fields[name] = fields[name] | value if name == "flags" else value
                    self.bad_sent[kind] = self.bad_sent.get(kind, 0) + 1
                else:
                    self.last_valid[kind] = self.t
                self._inject(kind, fields)
        acts = self.comp.tick(self.t)
        r = acts.record
        if r.output is not None:
            self.steps.append((self.t, r.input, r.output))
        if acts.setpoint is not None:
            self.sent.append(self.t)
        self.states.append(self.comp.supervisor.state)
        self._read_wire()
        self.t += self.period
        self.k += 1

    def run(self, ticks):
        for _ in range(ticks):
            self.tick()

    def _read_wire(self):
        for data in self.link.take():
            for m in self.wire.parse_buffer(data) or []:
                if m.get_type() == "SET_ATTITUDE_TARGET":
                    self.wire_setpoints.append(m)
                elif m.get_type() == "COMMAND_ACK":
                    self.wire_acks.append(m)

    def close(self):
        self.comp.close()

    # --- what is checked in every case ---------------------------------------------------------

    def check_common(self):
        problems = [(t, p) for t, inp, _ in self.steps if (p := fuzz.input_problems(inp, self.sf))]
        assert problems == [], f"controller stepped with invalid input: {problems[:3]}"
        assert len(self.wire_setpoints) == len(self.sent) == self.comp.link.stats.sent_setpoints
        bad = [p for m in self.wire_setpoints if (p := fuzz.setpoint_problem(m.q, m.thrust))]
        assert bad == []
        assert self.states[FAULT_AT - 1] == State.ENGAGED                   # it was flying when the fault came
        assert all(t in self.sent for t in range(self.comp.t0_ns + 2 * self.period, self.comp.t0_ns + FAULT_AT *
                                                   self.period, self.period)), "gaps in the setpoints before the fault"

    def timeout_ns(self, group):
        sf = self.sf
        return int({"pose": sf.pose_timeout_s, "attitude": sf.telemetry_timeout_s, "imu": sf.telemetry_timeout_s,
                    "airspeed": sf.airspeed_timeout_s, "aoa": sf.aoa_timeout_s}[group] * 1e9)

    def expect_loss_handled(self, kind):
        """A lost input: the AoA falls back to the pitch model, every other input fails safe."""
        if GROUP[kind] == "aoa":
            self.expect_pitch_fallback(kind)
        else:
            self.expect_failsafe(kind)

    def expect_failsafe(self, kind):
        """A required input went stale: no setpoint after stale + 2 periods, FAILSAFE naming it."""
        group = GROUP[kind]
        limit = self.last_valid[kind] + self.timeout_ns(group) + 2 * self.period
        late = [(t - limit) / 1e6 for t in self.sent if t > limit]
        assert late == [], f"setpoints {late[:3]} ms after stale + 2 periods"
        assert self.comp.supervisor.state == State.FAILSAFE, self.comp.events
        assert f"{group} stale" in self.comp.supervisor.reason

    def expect_pitch_fallback(self, kind):
        """The optional AoA went stale: still engaged and sending; within 2 periods the controller uses pitch."""
        assert State.FAILSAFE not in self.states and self.states[-1] == State.ENGAGED
        assert self.sent[-1] == self.t - self.period and len(self.sent) == self.k - 1      # one every tick
        switch = self.last_valid[kind] + self.timeout_ns("aoa") + 2 * self.period
        lo, hi = self.comp.aircraft.controller.aoa_model_min_rad, self.comp.aircraft.controller.aoa_model_max_rad
        for t, inp, out in self.steps:
            r = out.record
            if t < self.comp.t0_ns + FAULT_AT * self.period:           # before: the vane's AoA, not the pitch
                assert inp.aoa_valid and abs(r.aoa_used_rad - r.pitch_filt_rad) > 2 * DEG
            elif t > switch:
                assert not inp.aoa_valid and math.isnan(inp.aoa_rad)
                assert r.aoa_used_rad == pytest.approx(min(max(r.pitch_filt_rad, lo), hi))

    def expect_ride_through(self, kind):
        """One bad sample among good ones: rejected and counted, the companion flies on."""
        assert self.comp.telemetry.rejected.get(kind, 0) == 1
        assert State.FAILSAFE not in self.states and self.states[-1] == State.ENGAGED
        assert len(self.sent) == self.k - 1
        if GROUP[kind] == "aoa":
            assert all(inp.aoa_valid for _, inp, _ in self.steps)


def _persistent_cases():
    out = []
    for kind, fields in FIELDS.items():
        for name, ranges in fields.items():
            values = [] if (kind, name) in INTEGER_FIELDS else [("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf)]
            values += [("unhealthy" if name == "flags" else f"range{i}", v) for i, v in enumerate(ranges or [])]
            for label, value in values:
                out.append(pytest.param(kind, name, value, id=f"{kind}.{name}={label}"))
    return out


CASES = _persistent_cases()


def _rig_for(kind):
    return Rig({GROUP[kind]: kind})


@pytest.mark.parametrize("kind, name, value", CASES)
def test_bad_value_from_then_on_stops_the_setpoints_or_falls_back(kind, name, value):
    rig = _rig_for(kind)
    try:
        rig.fault(kind, name, value)
        rig.run(FAULT_AT + AFTER)
        rig.check_common()
        assert rig.comp.telemetry.rejected.get(kind, 0) == rig.bad_sent[kind] > 0      # each one rejected
        rig.expect_loss_handled(kind)
    finally:
        rig.close()


@pytest.mark.parametrize("kind, name, value", CASES)
def test_one_bad_sample_is_rejected_and_never_used(kind, name, value):
    rig = _rig_for(kind)
    try:
        rig.fault(kind, name, value, once=True)
        rig.run(FAULT_AT + 20)
        rig.check_common()
        rig.expect_ride_through(kind)
    finally:
        rig.close()


@pytest.mark.parametrize("kind", list(EVERY))
def test_a_stream_that_stops_stops_the_setpoints_or_falls_back(kind):
    rig = _rig_for(kind)
    try:
        rig.stop(kind)
        rig.run(FAULT_AT + AFTER)
        rig.check_common()
        rig.expect_loss_handled(kind)
    finally:
        rig.close()


@pytest.mark.parametrize("what, timeout_s", [("silence", SILENCE_TIMEOUT_S), ("heartbeat", HEARTBEAT_TIMEOUT_S)])
def test_autopilot_lost_stops_the_setpoints(what, timeout_s):
    """Everything stops (1 s of silence), or only the heartbeats (five missed): no setpoint two periods later."""
    rig = Rig()
    try:
        rig.run(FAULT_AT)
        last_heartbeat = rig.comp.heartbeat_ns
        if what == "silence":
            rig.silent_from = FAULT_AT
            last = rig.t - rig.period
        else:
            rig.heartbeats = False
            last = last_heartbeat
        rig.run(int(timeout_s * 1e9 / rig.period) + 20)
        rig.check_common()
        limit = last + timeout_s * 1e9 + 2 * rig.period
        assert rig.sent and max(rig.sent) <= limit
        assert rig.comp.supervisor.state == State.FAILSAFE
        if what == "heartbeat":             # (in silence the inputs go stale first: that failsafe comes earlier)
            assert "heartbeat lost" in rig.comp.supervisor.reason
    finally:
        rig.close()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e30, -1e30])
@pytest.mark.parametrize("route", ["USER_1", "USER_2", "USER_3", "SAOS_PRESET", "SAOS_REF_X", "SAOS_REF_Z"])
def test_ground_station_commands_with_bad_values_change_nothing(route, value):
    """Preset index, reference and search commands (MAV_CMD_USER_1/2/3, PARAM_SET) with a non-finite or huge
    value: refused or without effect, the reference stays finite and the companion flies on."""
    rig = Rig()
    try:
        rig.run(FAULT_AT)
        comp = rig.comp
        ref, preset, search = comp.ref.position_ned_m, comp.preset, comp.search.names()
        gcs = GroundStation(rig)
        if route.startswith("USER_"):
            gcs.command(getattr(mav, "MAV_CMD_" + route), value, value, value)
        else:
            gcs.param_set(route, value)
        rig.run(10)
        rig.check_common()
        assert comp.ref.position_ned_m == ref and comp.preset == preset and comp.search.names() == search
        acks = [m.result for m in rig.wire_acks]
        if route in ("USER_1", "USER_3") or (route == "USER_2" and abs(value) == 1e30):
            assert acks == [mav.MAV_RESULT_DENIED]          # (NaN/inf for a reference axis means "keep it")
        assert rig.states[-1] == State.ENGAGED and len(rig.sent) == rig.k - 1
    finally:
        rig.close()


# --- closed loop: the SITL on simulated time with one field poisoned --------------------------------------

def _poison(f, mid, field, value, after_s):
    """From ``after_s`` of simulated time on, the SITL sends ``field`` of message ``mid`` as ``value``."""
    raw = f.sitl._telemetry

    def telemetry(m):
        msg = raw(m)
        if msg is not None and m == mid and f.vehicle.t >= after_s:
            setattr(msg, field, value)
        return msg
    f.sitl._telemetry = telemetry


def _inputs(f):
    return [r.input for r in f.records if r.output is not None]


@pytest.mark.parametrize("flavour, mid, field, value, group", [
    ("ardupilot", mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "x", math.inf, "pose"),   # ArduPlane: no ODOMETRY stream
    ("px4", mav.MAVLINK_MSG_ID_HIGHRES_IMU, "zacc", math.nan, "imu"),
    ("px4", mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, "q1", 1.5, "attitude"),
])
def test_closed_loop_bad_field_stops_the_setpoints_two_periods_after_stale(flavour, mid, field, value, group):
    f = SimFlight(flavour)
    assert f.run(6.0, until=lambda: f.engaged), f.comp.events
    if group == "attitude":      # ATTITUDE would take over from a bad quaternion stream: this case wants none
        f.sitl.intervals[mav.MAVLINK_MSG_ID_ATTITUDE] = 0.0
    _poison(f, mid, field, value, f.vehicle.t + 0.5)
    assert f.run(3.0, until=lambda: f.comp.supervisor.state == State.FAILSAFE), f.comp.events
    f.run(0.3)
    comp = f.comp
    last_valid = getattr(comp.telemetry, group).t_ns        # the group's last valid sample (its only source here)
    sent = [r.t_ns for r in f.records if r.setpoint is not None]
    timeout = comp.cfg.safety.pose_timeout_s if group == "pose" else comp.cfg.safety.telemetry_timeout_s
    assert sent and max(sent) - last_valid <= timeout * 1e9 + 2 * comp.period_ns
    assert max(sent) - last_valid >= timeout * 1e9 - comp.period_ns      # ... and flew on until it was stale
    assert f"{group} stale" in comp.supervisor.reason
    assert comp.telemetry.rejected.get(mav.mavlink_map[mid].msgname, 0) > 10
    assert [p for inp in _inputs(f) if (p := fuzz.input_problems(inp, comp.cfg.safety))] == []


def test_closed_loop_aoa_out_of_range_falls_back_to_pitch_and_holds():
    f = SimFlight("px4")
    assert f.run(6.0, until=lambda: f.engaged), f.comp.events
    assert _inputs(f)[-1].aoa_valid                             # the vane was read until now
    _poison(f, mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, "value", 45.0, f.vehicle.t + 0.3)
    assert f.run(2.0, until=lambda: not _inputs(f)[-1].aoa_valid)
    n = len(_inputs(f))
    f.run(2.0)
    comp = f.comp
    steps = _inputs(f)
    assert f.engaged and not comp.recorder.failsafes
    assert all(not inp.aoa_valid and math.isnan(inp.aoa_rad) for inp in steps[n:]) and len(steps) - n == 200
    assert comp.telemetry.rejected.get("NAMED_VALUE_FLOAT", 0) > 50
    assert f.error_m() < 0.15
    assert [p for inp in steps if (p := fuzz.input_problems(inp, comp.cfg.safety))] == []


# --- the session guard (tests/conftest.py) ---------------------------------------------------------------

def test_the_guard_sees_a_nan_setpoint_packed_in_this_process(setpoint_guard):
    from saos_companion.runtime.link import MavLink
    link = MavLink(load_companion_config("default", {"link.connection": "udpout:127.0.0.1:9"}).link)
    try:
        link.setpoint((1.0, 0.0, 0.0, 0.0), 0.5)
        assert setpoint_guard.take() == []
        link.setpoint((math.nan, 0.0, 0.0, 0.0), 0.5)
        link.setpoint((1.0, 0.0, 0.0, 0.0), 1.5)
        link.setpoint((0.5, 0.0, 0.0, 0.0), 0.5)
        taken = setpoint_guard.take()
        assert len(taken) == 3 and "non-finite" in taken[0] and "thrust" in taken[1] and "norm" in taken[2]
    finally:
        link.close()


INNER = '''
import math
from saos_companion.flightlog.writer import FlightLog
from saos_companion.runtime.config import load_companion_config
from saos_companion.runtime.link import MavLink


def _link():
    return MavLink(load_companion_config("default", {"link.connection": "udpout:127.0.0.1:9"}).link)


def test_good_setpoint():
    _link().setpoint((1.0, 0.0, 0.0, 0.0), 0.5)


def test_nan_setpoint():
    _link().setpoint((1.0, 0.0, math.nan, 0.0), 0.5)


def test_inf_thrust():
    _link().setpoint((1.0, 0.0, 0.0, 0.0), math.inf)


def test_logged_nan_setpoint(tmp_path):
    log = FlightLog(tmp_path / "x.mcap")
    log.log("/control/setpoint", {"q": [1.0, 0.0, math.nan, 0.0], "throttle": 0.2})
    log.close()


def test_subprocess_log_in_tmp_path(tmp_path):
    import subprocess, sys        # written by another process: only the scan of tmp_path can see it
    code = ("import sys; from pymavlink.dialects.v20 import ardupilotmega as mav; "
            "from saos_companion.flightlog.writer import FlightLog; log = FlightLog(sys.argv[1]); "
            "log.log('/mavlink/out/SET_ATTITUDE_TARGET', mav.MAVLink_set_attitude_target_message("
            "0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, -0.1)); log.close()")
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "saos-flight-x-1.mcap")], check=True)
'''


def test_the_guard_fails_the_tests_that_send_or_log_a_bad_setpoint(tmp_path):
    """The conftest in a pytest session of its own: the bad tests fail (in teardown), the good one passes."""
    (tmp_path / "conftest.py").write_text((Path(__file__).parent / "conftest.py").read_text())
    (tmp_path / "test_inner.py").write_text(INNER)
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA", str(tmp_path)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    out = done.stdout
    assert done.returncode == 1, out
    assert "PASSED test_inner.py::test_good_setpoint" in out
    for name in ("test_nan_setpoint", "test_inf_thrust", "test_logged_nan_setpoint", "test_subprocess_log_in_tmp_path"):
        assert f"ERROR test_inner.py::{name}" in out, out
    assert "non-finite quaternion" in out and "thrust inf" in out and "thrust -0.1" in out
    assert "4 errors" in out
