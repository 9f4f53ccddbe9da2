"""What the autopilot told us, validated and stamped on arrival, and the controller input built from it.

Every message is checked field by field (finite, in range, a unit quaternion) before anything of it
is kept; a rejected message is counted by type and leaves the previous values to go stale. The
assembled input needs every required group of ``inputs.INPUT_GROUPS`` fresh (pose, attitude, IMU,
airspeed), each by its own timeout. AoA is optional —
without a fresh, in-range reading the controller uses pitch (``aoa_valid`` False), as below the
vane's minimum airspeed. The IMU's specific force becomes a NED acceleration with the attitude
(``frames.ned_acceleration_from_imu``'s formula).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..control.frames import rotation_from_quat
from ..control.indi import ControllerInput
from .config import SafetyConfig
from .inputs import GROUPS, REQUIRED

MG_TO_MPS2 = 9.80665e-3
ACCEL_LIMIT_MPS2 = 160.0
POSITION_LIMIT_M = 1000.0
SPEED_LIMIT_MPS = 100.0
QUAT_NORM_TOL = 0.05


@dataclass
class Sample:
    value: Any
    t_ns: int


# MAVLink frames: local NED ones (LOCAL_NED, MOCAP_NED, VISION_NED, ESTIM_NED) and body ones
# (BODY_FRD; the deprecated BODY_NED means body axes for velocities)
# (MOCAP_NED 14, VISION_NED 16 and ESTIM_NED 18 are "reserved" in current MAVLink; older PX4 still sends 18)
NED_FRAMES = frozenset((mav.MAV_FRAME_LOCAL_NED, 14, 16, 18))
BODY_FRAMES = frozenset((mav.MAV_FRAME_BODY_FRD, mav.MAV_FRAME_BODY_NED))


def _quaternion_norm(q) -> tuple[float, str | None]:
    """(|q|, None) for a finite quaternion of (nearly) unit norm, else (|q| or NaN, why not)."""
    if not _finite(*q):
        return math.nan, "non-finite quaternion"
    norm = math.sqrt(sum(c * c for c in q))
    return norm, None if abs(norm - 1.0) <= QUAT_NORM_TOL else f"quaternion norm {norm:.3f} is not 1"


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def _rotate(q, v):
    """R(q) v for a unit quaternion (w, x, y, z) rotating body -> NED."""
    w, x, y, z = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    return (vx + 2 * (w * cx + y * cz - z * cy), vy + 2 * (w * cy + z * cx - x * cz),
            vz + 2 * (w * cz + x * cy - y * cx))


def quat_from_euler_zyx(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


@dataclass
class TelemetryStore:
    safety: SafetyConfig
    gravity_mps2: float = 9.81
    pose: Sample | None = None           # ((x, y, z), (vx, vy, vz))
    attitude: Sample | None = None       # (w, x, y, z)
    imu: Sample | None = None            # specific force, body FRD
    airspeed: Sample | None = None
    aoa: Sample | None = None            # rad
    throttle: Sample | None = None       # 0..1 (VFR_HUD)
    rc: Sample | None = None             # list of PWM
    rates: Sample | None = None          # body rates (p, q, r) rad/s
    accepted: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    last_rejection: str = ""
    quaternion_seen: bool = False        # ATTITUDE_QUATERNION flowing: ATTITUDE is ignored

    def _reject(self, kind: str, why: str) -> None:
        self.rejected[kind] = self.rejected.get(kind, 0) + 1
        self.last_rejection = f"{kind}: {why}"

    def update(self, msg: Any, t_ns: int) -> bool:
        """Take one autopilot message; False if it was rejected (or is not an input)."""
        kind = msg.get_type()
        handler = getattr(self, "_" + kind.lower(), None)
        if handler is None:
            return False
        why = handler(msg, t_ns)
        if why:
            self._reject(kind, why)
            return False
        self.accepted[kind] = self.accepted.get(kind, 0) + 1
        return True

    # --- one checker per message (returns a reason to reject, or None) ---------------------

    def _pose_from(self, p, v, t_ns):
        if not _finite(*p, *v):
            return "non-finite position or velocity"
        if max(map(abs, p)) > POSITION_LIMIT_M or max(map(abs, v)) > SPEED_LIMIT_MPS:
            return "position or velocity out of range"
        self.pose = Sample((tuple(p), tuple(v)), t_ns)
        return None

    def _local_position_ned(self, m, t_ns):
        return self._pose_from((m.x, m.y, m.z), (m.vx, m.vy, m.vz), t_ns)

    def _odometry(self, m, t_ns):
        # the pose must be in a local NED frame; the velocity is in child_frame_id, which PX4 sets to
        # body FRD (older releases rotate it there) or to local NED (newer ones)
        if m.frame_id not in NED_FRAMES:
            return f"pose frame {m.frame_id} is not a local NED frame"
        v = (m.vx, m.vy, m.vz)
        if not _finite(*v) or max(map(abs, v)) > SPEED_LIMIT_MPS:     # the limits hold in either frame
            return "non-finite or out-of-range velocity"
        if m.child_frame_id in BODY_FRAMES:
            q = tuple(m.q)
            if _quaternion_norm(q)[1]:
                return "body-frame velocity without a valid quaternion to rotate it"
            v = tuple(float(c) for c in rotation_from_quat(q) @ v)
        elif m.child_frame_id not in NED_FRAMES:
            return f"velocity frame {m.child_frame_id} is neither body FRD nor local NED"
        return self._pose_from((m.x, m.y, m.z), v, t_ns)

    def _attitude_quaternion(self, m, t_ns):
        q = (m.q1, m.q2, m.q3, m.q4)
        norm, why = _quaternion_norm(q)
        if why:
            return why
        self.attitude = Sample(tuple(c / norm for c in q), t_ns)
        self.quaternion_seen = True
        if _finite(m.rollspeed, m.pitchspeed, m.yawspeed):
            self.rates = Sample((m.rollspeed, m.pitchspeed, m.yawspeed), t_ns)
        return None

    def _attitude(self, m, t_ns):
        fresh_for = 0.5 * getattr(self.safety, GROUPS["attitude"].timeout) * 1e9
        if self.quaternion_seen and self.attitude is not None and self.attitude.t_ns > t_ns - fresh_for:
            return None           # ATTITUDE_QUATERNION is flowing: prefer it (take over before it is stale)
        if not _finite(m.roll, m.pitch, m.yaw) or abs(m.roll) > math.pi or abs(m.pitch) > math.pi / 2 + 1e-6:
            return "non-finite or out-of-range Euler angles"
        self.attitude = Sample(quat_from_euler_zyx(m.roll, m.pitch, m.yaw), t_ns)
        return None

    def _highres_imu(self, m, t_ns):
        return self._acceleration((m.xacc, m.yacc, m.zacc), t_ns)

    def _scaled_imu(self, m, t_ns):
        # int16 milli-g reaches 321 m/s^2: the same limit as HIGHRES_IMU applies
        return self._acceleration((m.xacc * MG_TO_MPS2, m.yacc * MG_TO_MPS2, m.zacc * MG_TO_MPS2), t_ns)

    def _acceleration(self, a, t_ns):
        if not _finite(*a) or max(map(abs, a)) > ACCEL_LIMIT_MPS2:
            return "non-finite or out-of-range acceleration"
        self.imu = Sample(a, t_ns)
        return None

    def _air(self, value, t_ns):
        if not _finite(value) or value < 0.0 or value > self.safety.airspeed_max_mps:
            return f"airspeed {value!r} out of range"
        self.airspeed = Sample(float(value), t_ns)
        return None

    def _vfr_hud(self, m, t_ns):
        if _finite(m.throttle) and 0 <= m.throttle <= 100:
            self.throttle = Sample(m.throttle / 100.0, t_ns)
        return self._air(m.airspeed, t_ns)      # the same sensor as AIRSPEED: the latest of both is used

    def _airspeed(self, m, t_ns):
        if m.flags & 1:
            return "sensor reports unhealthy"
        return self._air(m.airspeed, t_ns)

    def _aoa_deg(self, deg, t_ns):
        if not _finite(deg):
            return "non-finite AoA"
        rad = math.radians(deg)
        if not self.safety.aoa_min_rad <= rad <= self.safety.aoa_max_rad:
            return f"AoA {deg:.1f} deg out of range"
        self.aoa = Sample(rad, t_ns)
        return None

    def _aoa_ssa(self, m, t_ns):
        return self._aoa_deg(m.AOA, t_ns)

    def _named_value_float(self, m, t_ns):
        name = m.name.rstrip("\x00") if isinstance(m.name, str) else m.name.decode(errors="replace").rstrip("\x00")
        if name != "AOA":
            return None
        return self._aoa_deg(m.value, t_ns)

    def _rc_channels(self, m, t_ns):
        self.rc = Sample([getattr(m, f"chan{i}_raw") for i in range(1, 19)], t_ns)
        return None

    # --- assembly ------------------------------------------------------------------------

    def _fresh(self, s: Sample | None, now_ns: int, timeout_s: float) -> bool:
        return s is not None and now_ns - s.t_ns <= timeout_s * 1e9

    def problems(self, now_ns: int) -> list[str]:
        """Why an input cannot be built now (empty: it can)."""
        out = []
        for g in REQUIRED:
            s = getattr(self, g.name)
            if s is None:
                out.append(f"no {g.name} yet")
            elif not self._fresh(s, now_ns, getattr(self.safety, g.timeout)):
                out.append(f"{g.name} stale ({(now_ns - s.t_ns) / 1e6:.0f} ms)")
        return out

    def controller_input(self, now_ns: int) -> ControllerInput | None:
        if self.problems(now_ns):
            return None
        (p, v), q, f = self.pose.value, self.attitude.value, self.imu.value
        rf = _rotate(q, f)
        accel = (rf[0], rf[1], rf[2] + self.gravity_mps2)
        aoa_ok = self._fresh(self.aoa, now_ns, getattr(self.safety, GROUPS["aoa"].timeout))
        aoa = self.aoa.value if aoa_ok else math.nan
        return ControllerInput(p, v, accel, q, self.airspeed.value, aoa, aoa_ok)
