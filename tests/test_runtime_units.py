"""Supervisor transitions and telemetry validation, without sockets."""

from __future__ import annotations

import math
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from saos_companion.params import ConfigError  # noqa: E402
from saos_companion.runtime.config import SafetyConfig, load_companion_config  # noqa: E402
from saos_companion.runtime.supervisor import Situation, State, Supervisor  # noqa: E402
from saos_companion.runtime.telemetry import TelemetryStore, quat_from_euler_zyx  # noqa: E402
from saos_companion.control.frames import quat_from_zyx  # noqa: E402

ENC = mav.MAVLink(None, srcSystem=1, srcComponent=1)


def situation(**kw):
    base = dict(now_s=0.0, autopilot_alive=True, inputs_ok=True, problems=[], in_box=True,
                accepting_mode=False, armed=True, engage_requested=False)
    base.update(kw)
    return Situation(**base)


def test_supervisor_auto_engage_failsafe_and_release():
    sv = Supervisor("auto")
    sv.update(situation(inputs_ok=False, problems=["no pose yet"]))
    assert sv.state == State.WAITING and not sv.sending
    sv.update(situation())
    assert sv.state == State.READY and not sv.sending
    sv.update(situation(accepting_mode=True))
    assert sv.state == State.ENGAGED and sv.sending
    (tr,) = sv.update(situation(accepting_mode=True, in_box=False))
    assert sv.state == State.FAILSAFE and not sv.sending and "outside the flight box" in tr.reason
    assert (tr.before, tr.after, tr.failsafe) == (State.ENGAGED, State.FAILSAFE, True)
    assert str(tr) == "ENGAGED -> FAILSAFE: outside the flight box"
    sv.update(situation(accepting_mode=True))               # stays latched while the mode accepts
    assert sv.state == State.FAILSAFE
    sv.update(situation(accepting_mode=False))
    assert sv.state == State.READY


def test_supervisor_px4_streams_before_the_mode_and_request_mode_times_out():
    sv = Supervisor("auto")
    sv.update(situation())
    sv.update(situation(stream_before_mode=True))
    assert sv.state == State.ENGAGING and sv.sending
    sv.update(situation(accepting_mode=True, stream_before_mode=True))
    assert sv.state == State.ENGAGED
    rq = Supervisor("request", lead_s=1.0)
    rq.update(situation())
    rq.update(situation(now_s=0.1, engage_requested=True))
    assert rq.state == State.ENGAGING and not rq.wants_mode_request(0.5) and rq.wants_mode_request(1.2)
    rq.update(situation(now_s=5.0, engage_requested=True))
    assert rq.state == State.READY and "did not switch" in rq.reason


@pytest.mark.parametrize("field, value", [("inputs_ok", False), ("in_box", False), ("autopilot_alive", False)])
def test_any_bad_input_while_engaged_stops_sending(field, value):
    sv = Supervisor("auto")
    sv.update(situation())
    sv.update(situation(accepting_mode=True))
    sv.update(situation(accepting_mode=True, **{field: value}))
    assert sv.state == State.FAILSAFE and not sv.sending


def test_a_non_finite_output_is_its_own_transition_after_the_step():
    sv = Supervisor("auto")
    assert sv.fault(0.0, "controller output not finite") is None          # not sending: nothing to stop
    sv.update(situation())
    sv.update(situation(accepting_mode=True))
    tr = sv.fault(0.5, "controller output not finite")
    assert tr is not None and tr.after == State.FAILSAFE and sv.state == State.FAILSAFE and not sv.sending
    assert sv.fault(0.6, "again") is None                                   # once


def _store():
    return TelemetryStore(SafetyConfig(), 9.81)


def test_valid_messages_assemble_an_input_with_ned_acceleration():
    t = _store()
    now = 10**9
    q = quat_from_zyx(0.1, 0.05, 0.2)
    t.update(ENC.local_position_ned_encode(0, 1.0, 0.0, -2.8, 0.1, 0.0, 0.0), now)
    t.update(ENC.attitude_quaternion_encode(0, *q, 0, 0, 0), now)
    # a steady aircraft: specific force = -g along NED down, seen in body axes
    import numpy as np
    from saos_companion.control.frames import rotation_from_quat
    f_body = rotation_from_quat(np.array(q)).T @ np.array([0.0, 0.0, -9.81])
    t.update(ENC.highres_imu_encode(0, *f_body, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), now)
    t.update(ENC.vfr_hud_encode(12.0, 0.0, 0, 3, 2.8, 0.0), now)
    t.update(ENC.named_value_float_encode(0, b"AOA", 5.0), now)
    inp = t.controller_input(now + 10**7)
    assert inp is not None and inp.aoa_valid and inp.aoa_rad == pytest.approx(math.radians(5.0))
    assert inp.accel_ned_mps2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert inp.position_ned_m == (1.0, 0.0, -2.8) and t.throttle.value == pytest.approx(0.03)
    assert t.controller_input(now + 2 * 10**8) is None          # 200 ms later: stale
    assert "pose stale" in t.problems(now + 2 * 10**8)[0]


@pytest.mark.parametrize("msg, why", [
    (ENC.local_position_ned_encode(0, math.nan, 0, 0, 0, 0, 0), "non-finite"),
    (ENC.local_position_ned_encode(0, 1e6, 0, 0, 0, 0, 0), "out of range"),
    (ENC.attitude_quaternion_encode(0, 0.5, 0.0, 0.0, 0.0, 0, 0, 0), "norm"),
    (ENC.highres_imu_encode(0, math.inf, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), "acceleration"),
    (ENC.vfr_hud_encode(-3.0, 0, 0, 0, 0, 0), "airspeed"),
    (ENC.aoa_ssa_encode(0, 80.0, 0.0), "AoA"),
    (ENC.airspeed_encode(0, 10.0, 0, 0.0, 1), "unhealthy"),
])
def test_invalid_fields_are_rejected_and_counted(msg, why):
    t = _store()
    assert not t.update(msg, 0)
    assert why in t.last_rejection and sum(t.rejected.values()) == 1


def test_without_aoa_the_input_says_so():
    t = _store()
    for m in (ENC.local_position_ned_encode(0, 0, 0, -2, 0, 0, 0), ENC.attitude_quaternion_encode(0, 1, 0, 0, 0, 0, 0, 0),
              ENC.highres_imu_encode(0, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), ENC.vfr_hud_encode(11, 0, 0, 0, 0, 0)):
        t.update(m, 0)
    inp = t.controller_input(0)
    assert inp is not None and not inp.aoa_valid and math.isnan(inp.aoa_rad)


def test_euler_fallback_matches_the_frames_convention():
    assert quat_from_euler_zyx(0.2, -0.1, 1.0) == pytest.approx(quat_from_zyx(0.2, -0.1, 1.0))


def test_companion_file_errors(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("reference_ned_m: [9, 0, -2]\nlink:\n  conection: udp:1\nengage:\n  mode: maybe\n")
    with pytest.raises(ConfigError) as err:
        load_companion_config(f)
    text = str(err.value)
    assert "did you mean connection" in text and "engage.mode" in text and "inside safety.flight_box" in text


def test_odometry_velocity_is_taken_in_its_child_frame():
    """PX4 streams ODOMETRY with the velocity in body FRD (child_frame_id) or, newer, in local NED;
    body velocities are rotated to NED with the message's own quaternion (checked against scipy)."""
    from scipy.spatial.transform import Rotation
    store = TelemetryStore(SafetyConfig())
    rot = Rotation.from_euler("ZYX", [1.2, 0.1, -0.2])           # yaw, pitch, roll: body -> NED
    x, y, z, w = rot.as_quat()
    v_body = (3.0, -0.5, 0.2)
    nan21 = [math.nan] + [0.0] * 20
    msg = ENC.odometry_encode(0, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD, 1.0, 2.0, -3.0, [w, x, y, z],
                              *v_body, 0, 0, 0, nan21, nan21)
    assert store.update(msg, 1)
    assert store.pose.value[1] == pytest.approx(tuple(rot.apply(v_body)), abs=1e-5)
    ned = ENC.odometry_encode(0, 18,   # ESTIM_NED, older PX4's pose frame
                               mav.MAV_FRAME_LOCAL_NED, 1.0, 2.0, -3.0, [w, x, y, z],
                              *v_body, 0, 0, 0, nan21, nan21)
    assert store.update(ned, 2) and store.pose.value[1] == pytest.approx(v_body, abs=1e-6)
    for frame, child in ((mav.MAV_FRAME_LOCAL_FRD, mav.MAV_FRAME_LOCAL_NED),
                         (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_FRD)):
        odd = ENC.odometry_encode(0, frame, child, 1.0, 2.0, -3.0, [w, x, y, z], *v_body, 0, 0, 0, nan21, nan21)
        assert not store.update(odd, 3) and "frame" in store.last_rejection
    bad_q = ENC.odometry_encode(0, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD, 1.0, 2.0, -3.0,
                                [math.nan, 0, 0, 0], *v_body, 0, 0, 0, nan21, nan21)
    assert not store.update(bad_q, 4) and store.pose.t_ns == 2


def test_attitude_takes_over_before_the_quaternion_is_stale():
    safety = SafetyConfig()
    store = TelemetryStore(safety)
    q = quat_from_zyx(0.1, 0.2, 0.3)
    assert store.update(ENC.attitude_quaternion_encode(0, *q, 0, 0, 0), 0)
    half = int(0.5 * safety.telemetry_timeout_s * 1e9)
    store.update(ENC.attitude_encode(0, 0.1, 0.2, 0.3, 0, 0, 0), half - 1)
    assert store.attitude.t_ns == 0                                  # the quaternion is preferred ...
    store.update(ENC.attitude_encode(0, 0.1, 0.2, 0.3, 0, 0, 0), half + 1)
    assert store.attitude.t_ns == half + 1                           # ... until it is half-way to stale


def test_one_table_of_input_groups_for_telemetry_streams_and_preflight():
    """Every message of a group has its checker in the telemetry store, every required group decides
    staleness by its own timeout, and the stream requests name real messages (pymavlink's table)."""
    from saos_companion.runtime.inputs import INPUT_GROUPS, REQUIRED, stream_requests
    store = _store()
    for g in INPUT_GROUPS:
        for kind in g.messages:
            assert kind == "HEARTBEAT" or hasattr(store, "_" + kind.lower()), kind
        if g.timeout is not None:
            assert isinstance(getattr(SafetyConfig(), g.timeout), float)
    assert [g.name for g in REQUIRED] == ["pose", "attitude", "imu", "airspeed"]
    assert [p.split()[0] for p in store.problems(0)] == ["no"] * 4
    requested = {mav.mavlink_map[mid].msgname: interval for mid, interval in stream_requests(200.0)}
    assert requested == {"LOCAL_POSITION_NED": 5000, "ATTITUDE_QUATERNION": 5000, "HIGHRES_IMU": 5000,
                         "VFR_HUD": 50000, "AIRSPEED": 50000, "RC_CHANNELS": 200000}
    # a group goes stale by its own timeout: the pose at pose_timeout_s, the airspeed at airspeed_timeout_s
    safety = SafetyConfig(pose_timeout_s=0.05, airspeed_timeout_s=0.5)
    t = TelemetryStore(safety)
    for m in (ENC.local_position_ned_encode(0, 0, 0, -2, 0, 0, 0), ENC.attitude_quaternion_encode(0, 1, 0, 0, 0, 0, 0, 0),
              ENC.highres_imu_encode(0, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), ENC.vfr_hud_encode(11, 0, 0, 0, 0, 0)):
        t.update(m, 0)
    assert [p.split()[0] for p in t.problems(int(0.06e9))] == ["pose"]
    assert t.problems(int(0.04e9)) == []


def test_flavours_ask_for_a_mode_their_own_way():
    from saos_companion.runtime.flavours import ARDUPLANE, PX4
    assert mav.MAV_CMD_DO_SET_MODE == PX4.set_mode_command("OFFBOARD")[0] == ARDUPLANE.set_mode_command("GUIDED")[0]
    _, (flags, main, sub) = PX4.set_mode_command("HOLD")          # PX4: main mode 4 (AUTO), sub mode 3 (LOITER)
    assert flags == mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and (main, sub) == (4, 3)
    assert ARDUPLANE.set_mode_command("GUIDED")[1] == (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    assert PX4.streams_before_mode and not ARDUPLANE.streams_before_mode
