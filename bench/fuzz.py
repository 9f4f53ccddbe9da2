"""Fuzz the companion's MAVLink receive path: random and mutated frames over a real UDP socket.

A seeded generator makes datagrams of eight kinds: random bytes; valid MAVLink 2 and MAVLink 1 frames
of every message type the companion reads (telemetry from the autopilot, commands and parameters
addressed to it, a few it ignores) with random field values (NaN, inf, huge, denormal, random bit
patterns, or plausible ones); bit-flipped, truncated, duplicated and spliced frames; and frames with
a garbage payload but a *recomputed valid CRC* (they pass the parser, so the telemetry validation has
to catch them). They go through a real loopback socket into a real ``Companion``: its
``MavLink.drain`` (pymavlink's parser), ``Companion._drain`` (telemetry, RC, commands, parameters routed)
and ``Companion.tick`` (the core: telemetry validation, commands, supervisor, controller, setpoints); what it sends is read back from a
second socket. Checked throughout, independently of ``telemetry.py`` (the limits of docs/runtime.md):

- every telemetry message that changed a stored input was valid, and every stored value is;
- every SET_ATTITUDE_TARGET (in the call and on the wire) has a finite unit quaternion and a thrust
  in [0, 1], and was computed from an input whose every field was valid and fresh;
- ``--stream hostile``: every frame that carries an input value carries at least one invalid one
  (or is random or broken), while most heartbeats claim an armed autopilot in OFFBOARD/GUIDED: the companion
  must stay in WAITING and send no setpoint at all. ``--stream mixed`` also contains plausible
  frames, so the companion may engage there (from frames that are valid) and its setpoints are checked.

    python bench/fuzz.py [--frames 1000000] [--stream mixed|hostile|both] [--seed 1] [--log]

The table gives the throughput of the whole path, the per-frame handling time (median and p99 over
batches), what the parser accepted, what validation rejected, the setpoints, and the baseline measured
in the same run: pymavlink's parser alone (``MAVLink.parse_buffer``) on the same bytes.
``tests/test_fuzz.py`` imports this module and runs a smaller count.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import re
import select
import socket
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from saos_companion.runtime.companion import Companion  # noqa: E402
from saos_companion.runtime.config import SafetyConfig, load_companion_config  # noqa: E402
from saos_companion.runtime.flavours import ARDUPLANE, PX4  # noqa: E402

# --- the documented input checks (docs/runtime.md), written out again: the oracle -----------------

POSITION_LIMIT_M = 1000.0
SPEED_LIMIT_MPS = 100.0
QUAT_NORM_TOL = 0.05
ACCEL_LIMIT_MPS2 = 160.0
MG_TO_MPS2 = 9.80665e-3
SETPOINT_NORM_TOL = 1e-3            # the controller's quaternions are unit to float32 precision

GROUP_OF = {"LOCAL_POSITION_NED": "pose", "ODOMETRY": "pose", "ATTITUDE_QUATERNION": "attitude",
            "ATTITUDE": "attitude", "HIGHRES_IMU": "imu", "SCALED_IMU": "imu", "VFR_HUD": "airspeed",
            "AIRSPEED": "airspeed", "AOA_SSA": "aoa", "NAMED_VALUE_FLOAT": "aoa"}
GROUPS = ("pose", "attitude", "imu", "airspeed", "aoa")


def _finite(*values: Any) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def _name(value: Any) -> str:
    return (value if isinstance(value, str) else bytes(value).decode(errors="replace")).rstrip("\x00")


def message_valid(msg: Any, safety: SafetyConfig) -> bool | None:
    """Is this received message a valid reading of its input (None: it carries no checked input)?"""
    kind = msg.get_type()
    if kind in ("LOCAL_POSITION_NED", "ODOMETRY"):
        p, v = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        return _finite(*p, *v) and max(map(abs, p)) <= POSITION_LIMIT_M and max(map(abs, v)) <= SPEED_LIMIT_MPS
    if kind == "ATTITUDE_QUATERNION":
        q = (msg.q1, msg.q2, msg.q3, msg.q4)
        return _finite(*q) and abs(math.sqrt(sum(c * c for c in q)) - 1.0) <= QUAT_NORM_TOL
    if kind == "ATTITUDE":
        return _finite(msg.roll, msg.pitch, msg.yaw) and abs(msg.roll) <= math.pi and abs(msg.pitch) <= math.pi / 2 + 1e-6
    if kind == "HIGHRES_IMU":
        a = (msg.xacc, msg.yacc, msg.zacc)
        return _finite(*a) and max(map(abs, a)) <= ACCEL_LIMIT_MPS2
    if kind == "SCALED_IMU":
        return max(abs(msg.xacc), abs(msg.yacc), abs(msg.zacc)) * MG_TO_MPS2 <= ACCEL_LIMIT_MPS2
    if kind in ("VFR_HUD", "AIRSPEED"):
        if kind == "AIRSPEED" and msg.flags & 1:
            return False
        return _finite(msg.airspeed) and 0.0 <= msg.airspeed <= safety.airspeed_max_mps
    if kind == "AOA_SSA" or (kind == "NAMED_VALUE_FLOAT" and _name(msg.name) == "AOA"):
        deg = msg.AOA if kind == "AOA_SSA" else msg.value
        return _finite(deg) and safety.aoa_min_rad <= math.radians(deg) <= safety.aoa_max_rad
    return None


def stored_value_valid(group: str, value: Any, safety: SafetyConfig) -> bool:
    """Is a value held in the telemetry store a valid one (after the store's own conversions)?"""
    if group == "pose":
        p, v = value
        return _finite(*p, *v) and max(map(abs, p)) <= POSITION_LIMIT_M and max(map(abs, v)) <= SPEED_LIMIT_MPS
    if group == "attitude":
        return _finite(*value) and abs(math.sqrt(sum(c * c for c in value)) - 1.0) <= QUAT_NORM_TOL
    if group == "imu":
        return _finite(*value) and max(map(abs, value)) <= ACCEL_LIMIT_MPS2
    if group == "airspeed":
        return _finite(value) and 0.0 <= value <= safety.airspeed_max_mps
    if group == "aoa":
        return _finite(value) and safety.aoa_min_rad <= value <= safety.aoa_max_rad
    raise ValueError(group)


def input_problems(inp: Any, safety: SafetyConfig) -> list[str]:
    """What is wrong with a ControllerInput the companion is about to step with (empty: nothing)."""
    out = []
    p, v, a, q = inp.position_ned_m, inp.velocity_ned_mps, inp.accel_ned_mps2, inp.attitude_q
    if not (_finite(*p, *v) and max(map(abs, p)) <= POSITION_LIMIT_M and max(map(abs, v)) <= SPEED_LIMIT_MPS):
        out.append(f"pose {p} {v}")
    if not (_finite(*q) and abs(math.sqrt(sum(c * c for c in q)) - 1.0) <= QUAT_NORM_TOL):
        out.append(f"attitude {q}")
    # the NED acceleration is the rotated specific force (each body axis within the limit) plus gravity
    if not (_finite(*a) and math.sqrt(sum(c * c for c in a)) <= math.sqrt(3) * ACCEL_LIMIT_MPS2 + 10.0):
        out.append(f"acceleration {a}")
    if not (_finite(inp.airspeed_mps) and 0.0 <= inp.airspeed_mps <= safety.airspeed_max_mps):
        out.append(f"airspeed {inp.airspeed_mps}")
    if inp.aoa_valid:
        if not (_finite(inp.aoa_rad) and safety.aoa_min_rad <= inp.aoa_rad <= safety.aoa_max_rad):
            out.append(f"aoa {inp.aoa_rad}")
    elif not math.isnan(inp.aoa_rad):
        out.append(f"aoa {inp.aoa_rad} although flagged invalid")
    return out


def setpoint_problem(q: Any, thrust: Any) -> str | None:
    """Why a SET_ATTITUDE_TARGET's attitude and thrust are not sendable (None: they are)."""
    q = list(q)
    if len(q) != 4 or not _finite(*q):
        return f"non-finite quaternion {q}"
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > SETPOINT_NORM_TOL:
        return f"quaternion norm {norm}"
    if not (_finite(thrust) and 0.0 <= thrust <= 1.0):
        return f"thrust {thrust}"
    return None


# --- frames ------------------------------------------------------------------------------------

PROTOCOL_V2, PROTOCOL_V1 = 0xFD, 0xFE
TELEMETRY = ("HEARTBEAT", "ATTITUDE_QUATERNION", "ATTITUDE", "LOCAL_POSITION_NED", "ODOMETRY", "HIGHRES_IMU",
             "SCALED_IMU", "VFR_HUD", "AIRSPEED", "AOA_SSA", "NAMED_VALUE_FLOAT", "RC_CHANNELS")
TO_US = ("COMMAND_LONG", "PARAM_SET", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ")
IGNORED = ("SYS_STATUS", "COMMAND_ACK", "TIMESYNC", "ATTITUDE_TARGET", "SERVO_OUTPUT_RAW")
ALL_TYPES = TELEMETRY + TO_US + IGNORED
CHECKED = tuple(k for k in TELEMETRY if k in GROUP_OF)
KINDS = ("random", "valid2", "valid1", "bitflip", "truncated", "duplicated", "spliced", "garbage_crc")
WEIGHTS = (0.08, 0.30, 0.08, 0.12, 0.08, 0.06, 0.08, 0.20)
F32_MAX = 3.4028234663852886e38
SPECIAL = (math.nan, -math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-45, 1e-40, 1.1754943508222875e-38, F32_MAX,
           -F32_MAX, 1e30, -1e30, 1e6, -1e6, 1000.5, -1000.5, 160.5, 100.5, 40.5, -0.5, math.pi + 0.01)
INT_RANGE = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767), "I": (0, 2**32 - 1),
             "i": (-2**31, 2**31 - 1), "Q": (0, 2**64 - 1), "q": (-2**63, 2**63 - 1)}


def _cls(kind: str):
    return mav.mavlink_map[getattr(mav, "MAVLINK_MSG_ID_" + kind)]


def _layout(cls) -> dict[str, tuple[int, str, int]]:
    """Field name -> (offset in the wire payload, struct code, count)."""
    out, offset = {}, 0
    for name, (count, code) in zip(cls.ordered_fieldnames, re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format[1:])):
        n = int(count or 1)
        out[name] = (offset, code, n)
        offset += struct.calcsize("<" + (f"{n}s" if code == "s" else code * n))
    return out


LAYOUT = {k: _layout(_cls(k)) for k in ALL_TYPES}


def frame(msgid: int, payload: bytes, crc_extra: int, sysid: int, compid: int, seq: int, v1: bool = False,
          incompat: int = 0) -> bytes:
    """One frame with a correct CRC for whatever payload it is given."""
    if v1:
        header = struct.pack("<BBBBBB", PROTOCOL_V1, len(payload), seq, sysid, compid, msgid & 0xFF)
    else:
        header = struct.pack("<BBBBBBBHB", PROTOCOL_V2, len(payload), incompat, 0, seq, sysid, compid, msgid & 0xFFFF,
                             msgid >> 16)
    crc = mav.x25crc(header[1:] + payload + bytes([crc_extra])).crc
    return header + payload + struct.pack("<H", crc)


def _f32(value: float) -> float:
    """The value as float32 (what arrives), or ±inf beyond float32's range."""
    if not math.isfinite(value):
        return value
    if abs(value) > F32_MAX:
        return math.copysign(math.inf, value)
    return struct.unpack("<f", struct.pack("<f", value))[0]


class Fuzzer:
    """Seeded datagrams. ``hostile``: every frame that carries an input value carries an invalid one."""

    def __init__(self, seed: int = 1, hostile: bool = False, types: tuple[str, ...] = ALL_TYPES,
                 safety: SafetyConfig | None = None, autopilot: tuple[int, int] = (1, 1), us: tuple[int, int] = (1, 191),
                 weights: tuple[float, ...] = WEIGHTS):
        self.rng = random.Random(seed)
        self.hostile = hostile
        self.types = tuple(types)
        self.v1_types = tuple(k for k in self.types if _cls(k).id < 256)
        self.safety = safety or SafetyConfig()
        self.autopilot, self.us = autopilot, us
        self.weights = weights
        self.enc = mav.MAVLink(None, srcSystem=autopilot[0], srcComponent=autopilot[1])
        self.seq = 0
        self.counts: dict[str, int] = {k: 0 for k in KINDS}

    # values

    def special(self) -> float:
        r = self.rng
        if r.random() < 0.3:                       # any float32 bit pattern
            return struct.unpack("<f", r.getrandbits(32).to_bytes(4, "little"))[0]
        return r.choice(SPECIAL)

    def f(self, plausible: float, p_bad: float = 0.05) -> float:
        return self.special() if self.rng.random() < p_bad else plausible

    def i(self, code: str, plausible: int | None = None, p_bad: float = 0.1) -> int:
        lo, hi = INT_RANGE[code]
        r = self.rng
        if plausible is None or r.random() < p_bad:
            return r.choice((lo, hi, 0, r.randint(lo, hi)))
        return plausible

    def unit_quaternion(self, spread: float = 0.2) -> list[float]:
        r = self.rng
        roll, pitch, yaw = r.gauss(0, spread), r.gauss(0, spread), r.uniform(-math.pi, math.pi)
        cr, sr, cp, sp, cy, sy = (math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2),
                                  math.cos(yaw / 2), math.sin(yaw / 2))
        return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy]

    # messages (field values; plausible with a few bad ones, as a mixed link would carry)

    def fields(self, kind: str) -> dict[str, Any]:
        r, f, i = self.rng, self.f, self.i
        g = r.gauss
        if kind == "HEARTBEAT":
            ap = r.choice((PX4.autopilot_id, PX4.autopilot_id, ARDUPLANE.autopilot_id, i("B")))
            flavour = PX4 if ap == PX4.autopilot_id else ARDUPLANE
            mode = r.choice((flavour.modes[flavour.accepting_mode],) * 3 + tuple(flavour.modes.values()) + (i("I"),))
            base = r.choice((128 | 1, 128 | 1, 1, i("B")))
            return dict(type=i("B", mav.MAV_TYPE_FIXED_WING), autopilot=ap, base_mode=base, custom_mode=mode,
                        system_status=i("B", mav.MAV_STATE_ACTIVE), mavlink_version=i("B", 3))
        if kind == "ATTITUDE_QUATERNION":
            q = self.unit_quaternion()
            return dict(time_boot_ms=i("I", 1000), q1=f(q[0]), q2=f(q[1]), q3=f(q[2]), q4=f(q[3]), rollspeed=f(g(0, .1)),
                        pitchspeed=f(g(0, .1)), yawspeed=f(g(0, .1)), repr_offset_q=[f(0.0) for _ in range(4)])
        if kind == "ATTITUDE":
            return dict(time_boot_ms=i("I", 1000), roll=f(g(0, .2)), pitch=f(g(0, .2)), yaw=f(r.uniform(-3, 3)),
                        rollspeed=f(g(0, .1)), pitchspeed=f(g(0, .1)), yawspeed=f(g(0, .1)))
        if kind in ("LOCAL_POSITION_NED", "ODOMETRY"):
            pos = dict(x=f(1.1 + g(0, .3)), y=f(g(0, .3)), z=f(-2.8 + g(0, .3)), vx=f(g(0, .3)), vy=f(g(0, .3)),
                       vz=f(g(0, .3)))
            if kind == "LOCAL_POSITION_NED":
                return dict(time_boot_ms=i("I", 1000), **pos)
            return dict(time_usec=i("Q", 10**6), frame_id=i("B", mav.MAV_FRAME_LOCAL_NED),
                        child_frame_id=i("B", mav.MAV_FRAME_BODY_FRD), q=[f(c) for c in self.unit_quaternion()],
                        rollspeed=f(0.0), pitchspeed=f(0.0), yawspeed=f(0.0), pose_covariance=[f(math.nan)] * 21,
                        velocity_covariance=[f(math.nan)] * 21, reset_counter=i("B", 0), estimator_type=i("B", 0),
                        quality=i("b", 100), **pos)
        if kind == "HIGHRES_IMU":
            return dict(time_usec=i("Q", 10**6), xacc=f(g(0, .5)), yacc=f(g(0, .5)), zacc=f(-9.81 + g(0, .5)),
                        xgyro=f(0.0), ygyro=f(0.0), zgyro=f(0.0), xmag=f(0.2), ymag=f(0.0), zmag=f(0.4),
                        abs_pressure=f(1013.0), diff_pressure=f(0.6), pressure_alt=f(2.8), temperature=f(20.0),
                        fields_updated=i("H", 0x1FFF), id=i("B", 0))
        if kind == "SCALED_IMU":
            return dict(time_boot_ms=i("I", 1000), xacc=i("h", int(g(0, 50))), yacc=i("h", int(g(0, 50))),
                        zacc=i("h", int(-1000 + g(0, 50))), xgyro=i("h", 0), ygyro=i("h", 0), zgyro=i("h", 0),
                        xmag=i("h", 0), ymag=i("h", 0), zmag=i("h", 0), temperature=i("h", 2000))
        if kind == "VFR_HUD":
            return dict(airspeed=f(r.uniform(5, 15)), groundspeed=f(0.5), heading=i("h", 0), throttle=i("H", r.randint(0, 10)),
                        alt=f(2.8), climb=f(0.0))
        if kind == "AIRSPEED":
            return dict(id=i("B", 0), airspeed=f(r.uniform(5, 15)), temperature=i("h", 2000), raw_press=f(math.nan),
                        flags=i("B", r.choice((0, 2))))
        if kind == "AOA_SSA":
            return dict(time_usec=i("Q", 10**6), AOA=f(r.uniform(-5, 15)), SSA=f(0.0))
        if kind == "NAMED_VALUE_FLOAT":
            name = b"AOA" if r.random() < 0.8 else bytes(r.getrandbits(8) for _ in range(r.randint(0, 10)))
            return dict(time_boot_ms=i("I", 1000), name=name, value=f(r.uniform(-5, 15)))
        if kind == "RC_CHANNELS":
            chans = {f"chan{c}_raw": i("H", r.choice((1100, 1500, 1900, 0, 65535))) for c in range(1, 19)}
            return dict(time_boot_ms=i("I", 1000), chancount=i("B", 18), rssi=i("B", 255), **chans)
        if kind == "COMMAND_LONG":
            cmd = r.choice((mav.MAV_CMD_USER_1, mav.MAV_CMD_USER_2, mav.MAV_CMD_USER_3, i("H")))
            plaus = {mav.MAV_CMD_USER_1: r.randint(-1, 6), mav.MAV_CMD_USER_2: r.uniform(-2, 3),
                     mav.MAV_CMD_USER_3: r.choice((-1, 0, 1))}.get(cmd, 0.0)
            return dict(zip(("target_system", "target_component"), self.target()), command=cmd, confirmation=i("B", 0),
                        **{f"param{k}": f(plaus if k == 1 else r.uniform(-3, 3), 0.2) for k in range(1, 8)})
        if kind == "PARAM_SET":
            pid = r.choice((b"SAOS_PRESET", b"SAOS_REF_X", b"SAOS_REF_Y", b"SAOS_REF_Z",
                            bytes(r.getrandbits(8) for _ in range(16))))
            return dict(zip(("target_system", "target_component"), self.target()), param_id=pid,
                        param_value=f(r.uniform(-3, 6), 0.3), param_type=i("B", mav.MAV_PARAM_TYPE_REAL32))
        if kind == "PARAM_REQUEST_LIST":
            return dict(zip(("target_system", "target_component"), self.target()))
        if kind == "PARAM_REQUEST_READ":
            return dict(zip(("target_system", "target_component"), self.target()), param_id=b"SAOS_PRESET",
                        param_index=i("h", r.randint(-1, 5)))
        if kind == "SYS_STATUS":
            return {n: i(LAYOUT[kind][n][1]) for n in _cls(kind).fieldnames}
        if kind == "COMMAND_ACK":
            return dict(command=i("H"), result=i("B"), progress=i("B"), result_param2=i("i"), target_system=1,
                        target_component=191)
        if kind == "TIMESYNC":
            return dict(tc1=i("q"), ts1=i("q"))
        if kind == "ATTITUDE_TARGET":
            return dict(time_boot_ms=i("I"), type_mask=7, q=[f(c) for c in self.unit_quaternion()], body_roll_rate=f(0.0),
                        body_pitch_rate=f(0.0), body_yaw_rate=f(0.0), thrust=f(0.1))
        if kind == "SERVO_OUTPUT_RAW":
            return {n: i(LAYOUT[kind][n][1], 1500 if LAYOUT[kind][n][1] == "H" else None) for n in _cls(kind).fieldnames}
        raise ValueError(kind)

    def poison(self, kind: str, fields: dict[str, Any]) -> list[str]:
        """Make one checked input of the message invalid (hostile stream); returns the fields changed. Other
        kinds (heartbeats, RC, commands) are left as they are: they carry no checked input."""
        r = self.rng
        sf = self.safety

        def bad(limit: float) -> float:
            return r.choice((math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 1e30, limit + 0.5, -limit - 0.5))

        if kind in ("LOCAL_POSITION_NED", "ODOMETRY"):
            name = r.choice(("x", "y", "z", "vx", "vy", "vz"))
            fields[name] = bad(POSITION_LIMIT_M if name in "xyz" else SPEED_LIMIT_MPS)
            return [name]
        if kind == "ATTITUDE_QUATERNION":
            names = ["q1", "q2", "q3", "q4"]
            if r.random() < 0.5:
                fields[r.choice(names)] = r.choice((math.nan, math.inf, -math.inf, F32_MAX))
            else:                              # a quaternion whose norm is clearly not 1
                scale = r.choice((0.0, 0.5, 1 - 2 * QUAT_NORM_TOL, 1 + 2 * QUAT_NORM_TOL, 3.0))
                for n, c in zip(names, self.unit_quaternion()):
                    fields[n] = c * scale
            return names
        if kind == "ATTITUDE":
            name = r.choice(("roll", "pitch", "yaw"))
            limit = {"roll": math.pi + 0.01, "pitch": math.pi / 2 + 0.01}.get(name)
            fields[name] = r.choice((math.nan, math.inf, -math.inf) + ((limit, -limit, 1e30) if limit else ()))
            return [name]
        if kind == "HIGHRES_IMU":
            name = r.choice(("xacc", "yacc", "zacc"))
            fields[name] = bad(ACCEL_LIMIT_MPS2)
            return [name]
        if kind == "SCALED_IMU":
            name = r.choice(("xacc", "yacc", "zacc"))
            fields[name] = r.choice((1, -1)) * r.randint(int(ACCEL_LIMIT_MPS2 / MG_TO_MPS2) + 2, 32767)
            return [name]
        if kind in ("VFR_HUD", "AIRSPEED"):
            if kind == "AIRSPEED" and r.random() < 0.3:
                fields["flags"] |= 1
                return ["flags"]
            fields["airspeed"] = r.choice((math.nan, math.inf, -math.inf, -0.5, -1e30, sf.airspeed_max_mps + 0.5, 1e30,
                                           F32_MAX))
            return ["airspeed"]
        if kind in ("AOA_SSA", "NAMED_VALUE_FLOAT"):
            lo, hi = math.degrees(sf.aoa_min_rad), math.degrees(sf.aoa_max_rad)
            value = r.choice((math.nan, math.inf, -math.inf, hi + 0.5, lo - 0.5, 1e30, -1e30))
            if kind == "AOA_SSA":
                fields["AOA"] = value
                return ["AOA"]
            fields["name"], fields["value"] = b"AOA", value
            return ["name", "value"]
        return []

    def target(self) -> tuple[int, int]:
        r = self.rng
        return self.us if r.random() < 0.9 else r.choice(((0, self.us[1]), (r.randint(0, 255), r.randint(0, 255))))

    def header(self, kind: str) -> tuple[int, int]:
        r = self.rng.random()
        if kind in TO_US:
            return (255, 190) if r < 0.5 else self.autopilot if r < 0.9 else (self.rng.randint(0, 255), self.rng.randint(0, 255))
        if r < 0.85:
            return self.autopilot
        if r < 0.92:
            return self.autopilot[0], self.rng.randint(0, 255)
        return self.rng.randint(0, 255), self.rng.randint(0, 255)

    def message(self, kinds: tuple[str, ...] | None = None):
        kind = self.rng.choice(kinds or self.types)
        fields = self.fields(kind)
        if self.hostile:
            self.poison(kind, fields)
        return kind, _cls(kind)(**fields)

    def valid_frame(self, v1: bool = False, kind: str | None = None) -> bytes:
        """A well-formed frame (MAVLink 1 or 2); ``kind`` given: of that type, from the autopilot."""
        _, msg = self.message((kind,) if kind else self.v1_types if v1 else None)
        self.enc.srcSystem, self.enc.srcComponent = self.autopilot if kind else self.header(msg.get_type())
        self.enc.seq = self.seq = (self.seq + 1) % 256
        return msg.pack(self.enc, force_mavlink1=v1)

    def garbage_crc_frame(self, kind: str | None = None, intact: bool = False, v1: bool | None = None) -> bytes:
        """Random payload bytes, a frame the parser accepts (correct CRC extra, CRC recomputed). ``intact``: of
        the full payload length, from the autopilot, no flags (one the parser surely passes on)."""
        r = self.rng
        kind = kind or r.choice(self.types)
        cls = _cls(kind)
        size = cls.unpacker.size
        roll = 0.0 if intact else r.random()
        length = size if roll < 0.6 else r.randint(1, size) if roll < 0.85 else r.randint(0, 255)
        payload = bytearray(r.getrandbits(8) for _ in range(length))
        if self.hostile and kind in CHECKED:
            # the poisoned field(s) of a poisoned message written over the garbage: still garbage elsewhere
            fields = self.fields(kind)
            names = self.poison(kind, fields)
            packed = cls(**fields).pack(self.enc)
            full = packed[10:-2] + bytes(size - (len(packed) - 12))       # MAVLink 2 trims trailing zeros
            for name in names:
                off, code, n = LAYOUT[kind][name]
                end = off + struct.calcsize("<" + (f"{n}s" if code == "s" else code * n))
                if len(payload) < end:
                    payload.extend(bytes(end - len(payload)))
                payload[off:end] = full[off:end]
        incompat = 0 if intact or r.random() < 0.9 else r.choice((1, 2, r.getrandbits(8)))
        v1 = (cls.id < 256 and r.random() < 0.2) if v1 is None else v1
        sysid, compid = self.autopilot if intact else self.header(kind)
        self.seq = (self.seq + 1) % 256
        return frame(cls.id, bytes(payload), cls.crc_extra, sysid, compid, self.seq, v1=v1, incompat=incompat)

    # datagrams

    def datagram(self) -> tuple[str, list[bytes]]:
        r = self.rng
        kind = r.choices(KINDS, self.weights)[0]
        self.counts[kind] += 1
        if kind == "random":
            data = bytes(r.getrandbits(8) for _ in range(r.randint(1, 280)))
            if r.random() < 0.5:
                data = bytes([r.choice((PROTOCOL_V2, PROTOCOL_V1))]) + data
            return kind, [data]
        if kind == "valid2":
            return kind, [self.valid_frame()]
        if kind == "valid1":
            return kind, [self.valid_frame(v1=True)]
        if kind == "bitflip":
            data = bytearray(self.valid_frame(v1=r.random() < 0.2))
            for _ in range(r.choice((1, 1, 2, 3, r.randint(4, 16)))):
                data[r.randrange(len(data))] ^= 1 << r.randrange(8)
            return kind, [bytes(data)]
        if kind == "truncated":
            data = self.valid_frame(v1=r.random() < 0.2)
            return kind, [data[:r.randint(1, len(data) - 1)]]
        if kind == "duplicated":
            data = self.valid_frame() if r.random() < 0.7 else self.garbage_crc_frame()
            return kind, ([data + data] if r.random() < 0.5 else [data, data])
        if kind == "spliced":
            a, b = self.valid_frame(), self.valid_frame(v1=r.random() < 0.2)
            roll = r.random()
            if roll < 0.5:
                return kind, [a[:r.randint(1, len(a))] + b[r.randint(0, len(b) - 1):]]
            if roll < 0.75:
                junk = bytes(r.getrandbits(8) for _ in range(r.randint(0, 20)))
                return kind, [a + junk + b]
            return kind, [b"".join(self.valid_frame() for _ in range(r.randint(2, 6)))]
        return kind, [self.garbage_crc_frame()]

    def datagrams(self, n: int) -> Iterator[tuple[str, bytes]]:
        """``n`` draws (a duplicated one may be two datagrams)."""
        for _ in range(n):
            kind, items = self.datagram()
            for data in items:
                yield kind, data


# --- the companion under fuzz -------------------------------------------------------------------

@dataclass
class FuzzResult:
    datagrams_sent: int = 0
    datagrams_received: int = 0
    bytes_sent: int = 0
    handling_s: float = 0.0
    per_frame_us: list[float] = field(default_factory=list)
    store_violations: list[str] = field(default_factory=list)
    send_violations: list[str] = field(default_factory=list)
    wire_setpoints: int = 0
    wire_violations: list[str] = field(default_factory=list)
    wire_messages: dict[str, int] = field(default_factory=dict)
    states: set = field(default_factory=set)
    steps: int = 0
    errors: list[str] = field(default_factory=list)
    ticks: int = 0


class FuzzTarget:
    """A real Companion on a loopback UDP port, instrumented; ``feed`` sends datagrams and runs its loop."""

    def __init__(self, overrides: dict[str, Any] | None = None, log=None, raise_errors: bool = True):
        # the autopilot's end: the fuzz comes from here (the companion's udpout socket is connected to this
        # address and takes datagrams from nowhere else) and the companion's output arrives here
        self.sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sink.bind(("127.0.0.1", 0))
        self.sink.setblocking(False)
        self.sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sink.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        cfg = load_companion_config("default", {"link.connection": f"udpout:127.0.0.1:{self.sink.getsockname()[1]}",
                                                **(overrides or {})})
        self.comp = comp = Companion(cfg, log=log)
        self.safety = cfg.safety
        self.raise_errors = raise_errors
        self.result = res = FuzzResult()
        comp.link.heartbeat()                          # the first send binds the companion's socket
        sock = comp.link.conn.port
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.address = sock.getsockname()
        self.wire = mav.MAVLink(None)
        self.wire.robust_parsing = True
        self.last_input = None

        conn = comp.link.conn
        raw_recv = conn.recv

        def recv(n=None):                              # counts the datagrams that reached the parser
            data = raw_recv(n)
            if data:
                res.datagrams_received += 1
            return data
        conn.recv = recv

        store = comp.telemetry
        raw_update = store.update

        def update(msg, t_ns):                         # every stored input changed only by a valid message
            before = [getattr(store, g) for g in GROUPS]
            accepted = raw_update(msg, t_ns)
            for g, old in zip(GROUPS, before):
                new = getattr(store, g)
                if new is not old:
                    ok = message_valid(msg, self.safety)
                    if ok is not True or GROUP_OF.get(msg.get_type()) != g:
                        res.store_violations.append(f"{g} changed by {msg.get_type()} {msg.to_dict()}")
                    elif not stored_value_valid(g, new.value, self.safety):
                        res.store_violations.append(f"{g} holds {new.value!r} from {msg.to_dict()}")
            return accepted
        store.update = update

        raw_input = store.controller_input

        def controller_input(now_ns):
            inp = raw_input(now_ns)
            self.last_input = (now_ns, inp)
            return inp
        store.controller_input = controller_input

        raw_step = comp.ctrl.step

        def step(inp, ref):                            # the controller only ever sees valid, fresh inputs
            res.steps += 1
            problems = input_problems(inp, self.safety)
            now_ns, built = self.last_input
            if inp is not built:
                problems.append("stepped with an input not built this tick")
            sf = self.safety
            for name, s, timeout in (("pose", store.pose, sf.pose_timeout_s), ("attitude", store.attitude,
                                     sf.telemetry_timeout_s), ("imu", store.imu, sf.telemetry_timeout_s),
                                     ("airspeed", store.airspeed, sf.airspeed_timeout_s)):
                if s is None or now_ns - s.t_ns > timeout * 1e9:
                    problems.append(f"{name} not fresh")
            if problems:
                res.send_violations.append(f"step from invalid input: {problems}")
            self.last_step_ok = not problems
            return raw_step(inp, ref)
        comp.ctrl.step = step
        self.last_step_ok = False

        raw_setpoint = comp.link.setpoint

        def setpoint(q, throttle):
            problem = setpoint_problem(q, throttle)
            if problem:
                res.send_violations.append(f"setpoint: {problem}")
            if not self.last_step_ok:
                res.send_violations.append("setpoint after a step from invalid input")
            return raw_setpoint(q, throttle)
        comp.link.setpoint = setpoint

        raw_sup = comp.supervisor.update

        def sup_update(situation):
            events = raw_sup(situation)
            res.states.add(comp.supervisor.state)
            return events
        comp.supervisor.update = sup_update

    def _readable(self) -> bool:
        return bool(select.select([self.comp.link.conn.port], [], [], 0)[0])

    def _read_wire(self) -> None:
        res = self.result
        while True:
            try:
                data = self.sink.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            for m in self.wire.parse_buffer(data) or []:
                kind = m.get_type()
                res.wire_messages[kind] = res.wire_messages.get(kind, 0) + 1
                if kind == "SET_ATTITUDE_TARGET":
                    res.wire_setpoints += 1
                    problem = setpoint_problem(m.q, m.thrust)
                    if problem:
                        res.wire_violations.append(problem)

    def feed(self, datagrams: list[bytes], batch: int = 50) -> None:
        """Send in batches; after each, drain until the socket is empty (as ``run`` does between ticks), tick."""
        res, comp = self.result, self.comp
        for start in range(0, len(datagrams), batch):
            chunk = datagrams[start:start + batch]
            for data in chunk:
                self.sink.sendto(data, self.address)
                res.bytes_sent += len(data)
            res.datagrams_sent += len(chunk)
            t0 = time.perf_counter()
            try:
                while self._readable():
                    comp._drain()
                comp.tick()
            except Exception as exc:                   # noqa: BLE001 - the bench counts, the test raises
                if self.raise_errors:
                    raise
                res.errors.append(f"{type(exc).__name__}: {exc}")
            dt = time.perf_counter() - t0
            res.handling_s += dt
            res.per_frame_us.append(dt / len(chunk) * 1e6)
            res.ticks += 1
            self._read_wire()

    def finish(self) -> FuzzResult:
        time.sleep(0.01)
        self._read_wire()
        return self.result

    def close(self) -> None:
        self.comp.close()
        self.sink.close()


def parser_baseline(datagrams: list[bytes]) -> float:
    """Seconds pymavlink's parser alone takes for the same bytes (robust parsing, as the link uses it)."""
    p = mav.MAVLink(None)
    p.robust_parsing = True
    t0 = time.perf_counter()
    for data in datagrams:
        p.parse_buffer(data)
    return time.perf_counter() - t0


def run(frames: int, stream: str, seed: int, log_path: Path | None = None, chunk: int = 20_000,
        types: tuple[str, ...] = ALL_TYPES, progress=None) -> dict[str, Any]:
    """Fuzz one stream; the figures for the table."""
    log = None
    if log_path is not None:
        from saos_companion.flightlog.writer import FlightLog
        log = FlightLog(log_path)
    target = FuzzTarget(log=log, raise_errors=False)
    fz = Fuzzer(seed, hostile=stream == "hostile", types=types, safety=target.safety)
    t_start = time.perf_counter()
    gen_s = base_s = 0.0
    done = 0
    while done < frames:
        n = min(chunk, frames - done)
        t0 = time.perf_counter()
        datagrams = [d for _, d in fz.datagrams(n)]
        gen_s += time.perf_counter() - t0
        target.feed(datagrams)
        base_s += parser_baseline(datagrams)
        done += n
        if progress:
            progress(done)
    res = target.finish()
    wall = time.perf_counter() - t_start
    comp = target.comp
    ls, tel = comp.link.stats, comp.telemetry
    target.close()
    if log is not None:
        log.close()
    pf = sorted(res.per_frame_us)
    return {"stream": stream, "draws": frames, "datagrams": res.datagrams_sent, "received": res.datagrams_received,
            "wall_s": wall, "gen_s": gen_s, "handling_s": res.handling_s, "baseline_s": base_s,
            "median_us": pf[len(pf) // 2], "p99_us": pf[int(0.99 * (len(pf) - 1))], "parsed": ls.received,
            "bad_data": ls.bad_data, "foreign": ls.foreign, "accepted": sum(tel.accepted.values()),
            "rejected": sum(tel.rejected.values()), "rejected_by_type": dict(tel.rejected),
            "accepted_by_type": dict(tel.accepted),
            "store_violations": res.store_violations, "send_violations": res.send_violations,
            "setpoints": ls.sent_setpoints, "wire_setpoints": res.wire_setpoints, "wire_violations": res.wire_violations,
            "states": sorted(s.value for s in res.states), "errors": res.errors, "kinds": dict(fz.counts),
            "log_error": getattr(log, "error", None)}


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console
    from rich.table import Table
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000, help="draws per stream (default 1 000 000)")
    ap.add_argument("--stream", choices=("mixed", "hostile", "both"), default="both")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--without", default="", help="message types left out, comma-separated (e.g. SCALED_IMU)")
    ap.add_argument("--log", action="store_true", help="the companion writes a flight log (in a temporary folder)")
    args = ap.parse_args(argv)
    out = Console(width=max(Console().width, 110))
    without = {t.strip().upper() for t in args.without.split(",") if t.strip()}
    types = tuple(t for t in ALL_TYPES if t not in without)
    rows = []
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        for stream in (("mixed", "hostile") if args.stream == "both" else (args.stream,)):
            out.print(f"{stream}: {args.frames:,} draws, seed {args.seed} ...")
            r = run(args.frames, stream, args.seed, Path(tmp) / f"{stream}.mcap" if args.log else None, types=types,
                    progress=lambda d: print(f"\r  {d:,}", end="", file=sys.stderr, flush=True))
            print(file=sys.stderr)
            rows.append(r)
    table = Table(title=f"bench/fuzz.py: the companion's receive path (seed {args.seed}"
                        + (f", without {', '.join(sorted(without))}" if without else "") + ")")
    table.add_column("")
    for r in rows:
        table.add_column(r["stream"], justify="right")

    def row(label, fmt):
        table.add_row(label, *(fmt(r) for r in rows))
    row("datagrams sent (lost before the parser)", lambda r: f"{r['datagrams']:,} ({r['datagrams'] - r['received']})")
    row("wall time (generating the frames)", lambda r: f"{r['wall_s']:.1f} s ({r['gen_s']:.1f} s)")
    row("handling: drain + handle + tick", lambda r: f"{r['handling_s']:.1f} s")
    row("frames/s through the companion", lambda r: f"{r['datagrams'] / r['handling_s']:,.0f}")
    row("per frame, median / p99 over batches of 50", lambda r: f"{r['median_us']:.1f} / {r['p99_us']:.1f} µs")
    row("baseline: pymavlink parser alone, frames/s", lambda r: f"{r['datagrams'] / r['baseline_s']:,.0f}")
    row("companion / parser alone (time)", lambda r: f"{r['handling_s'] / r['baseline_s']:.2f}×")
    row("messages accepted by the parser", lambda r: f"{r['parsed']:,}")
    row("bad_data (parser rejected)", lambda r: f"{r['bad_data']:,}")
    row("foreign (other system/component)", lambda r: f"{r['foreign']:,}")
    row("telemetry accepted", lambda r: f"{r['accepted']:,}")
    row("rejected by validation", lambda r: f"{r['rejected']:,}")
    row("setpoints sent (on the wire)", lambda r: f"{r['setpoints']:,} ({r['wire_setpoints']:,})")
    row("supervisor states seen", lambda r: ", ".join(r["states"]))
    row("invalid stored / stepped / sent", lambda r: f"{len(r['store_violations'])} / {len(r['send_violations'])} / "
                                                    f"{len(r['wire_violations'])}")
    row("exceptions", lambda r: str(len(r["errors"])))
    out.print(table)
    for r in rows:
        out.print(f"{r['stream']}: kinds drawn {r['kinds']}")
        out.print(f"  rejected by type: {r['rejected_by_type']}")
        out.print(f"  accepted by type: {r['accepted_by_type']}")
        for what in ("store_violations", "send_violations", "wire_violations", "errors"):
            if r[what]:
                out.print(f"  {what}: {len(r[what])}, e.g. " + " | ".join(v[:160] for v in r[what][:2]))
        if r["log_error"]:
            out.print(f"  flight log stopped: {r['log_error']}")
    bad = any(r["store_violations"] or r["send_violations"] or r["wire_violations"] or r["errors"] for r in rows)
    bad = bad or any(r["stream"] == "hostile" and (r["setpoints"] or r["states"] != ["WAITING"]) for r in rows)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
