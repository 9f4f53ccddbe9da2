"""The controller's inputs, declared once (in the manner of a PX4 module's ``*_params.yaml``).

For each input group: the MAVLink messages that carry it, the ``safety`` setting that says how old a
sample may be, whether the controller can fly without it, what is asked of the autopilot with
SET_MESSAGE_INTERVAL, and what ``saos preflight`` needs and suggests. The telemetry store (staleness,
assembly), the stream requests and the preflight checks all read this one table.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

CONTROL_RATE = None      # a stream or a preflight minimum at the controller's rate (link.request_rate_hz)


@dataclass(frozen=True)
class InputGroup:
    name: str                            # the TelemetryStore attribute that holds the group's latest sample
    messages: tuple[str, ...]            # any one of them carries the group
    timeout: str | None                  # SafetyConfig field [s]: older samples are stale (None: no rule here)
    required: bool                       # no controller input without it (else the controller falls back)
    streams: tuple[tuple[str, float | None], ...]   # (message, Hz or CONTROL_RATE) requested from the autopilot
    preflight_hz: float | None           # what preflight needs (CONTROL_RATE: a share of the control rate)
    preflight_fix: str                   # what preflight suggests when it is missing or slow


INPUT_GROUPS: tuple[InputGroup, ...] = (
    InputGroup("pose", ("LOCAL_POSITION_NED", "ODOMETRY"), "pose_timeout_s", True,
               (("LOCAL_POSITION_NED", CONTROL_RATE),), CONTROL_RATE,
               "request LOCAL_POSITION_NED (mocap fused by the EKF: PX4 EKF2_EV_CTRL, ArduPilot VISO_TYPE 1 and "
               "EK3_SRC1_POSXY 6)"),
    InputGroup("attitude", ("ATTITUDE_QUATERNION", "ATTITUDE"), "telemetry_timeout_s", True,
               (("ATTITUDE_QUATERNION", CONTROL_RATE),), CONTROL_RATE,
               "raise ATTITUDE_QUATERNION's rate (SET_MESSAGE_INTERVAL; ArduPilot: SCHED_LOOP_RATE caps every "
               "stream at 0.8 x its value)"),
    InputGroup("imu", ("HIGHRES_IMU", "SCALED_IMU"), "telemetry_timeout_s", True,
               (("HIGHRES_IMU", CONTROL_RATE),), CONTROL_RATE,
               "raise HIGHRES_IMU's rate (PX4 streams it in onboard mode; ArduPilot sends SCALED_IMU in the "
               "RAW_SENS group)"),
    InputGroup("airspeed", ("VFR_HUD", "AIRSPEED"), "airspeed_timeout_s", True,
               (("VFR_HUD", 20.0), ("AIRSPEED", 20.0)), 10.0,
               "an airspeed sensor, streamed in VFR_HUD or AIRSPEED"),
    InputGroup("aoa", ("AOA_SSA", "NAMED_VALUE_FLOAT"), "aoa_timeout_s", False, (), 10.0,
               "PX4: publish the vane as NAMED_VALUE_FLOAT 'AOA' in degrees; ArduPlane: AOA_SSA (EXTRA1 group)"),
    InputGroup("mode", ("HEARTBEAT",), None, False, (), 0.5,
               "the autopilot's HEARTBEAT must reach the companion"),
    InputGroup("rc", ("RC_CHANNELS",), None, False, (("RC_CHANNELS", 5.0),), 2.0,
               "stream RC_CHANNELS (the preset switch reads it)"),
)
GROUPS: dict[str, InputGroup] = {g.name: g for g in INPUT_GROUPS}
REQUIRED: tuple[InputGroup, ...] = tuple(g for g in INPUT_GROUPS if g.required)
IMU_MESSAGES = frozenset(GROUPS["imu"].messages)       # what wakes a loop triggered by telemetry


def stream_requests(control_rate_hz: float) -> list[tuple[int, int]]:
    """(message id, interval in microseconds) for every stream the companion asks for."""
    out = []
    for g in INPUT_GROUPS:
        for name, hz in g.streams:
            out.append((getattr(mav, "MAVLINK_MSG_ID_" + name), int(1e6 / (control_rate_hz if hz is None else hz))))
    return out
