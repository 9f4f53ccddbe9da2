"""The emulated autopilot of the 6-DOF plant: a SET_ATTITUDE_TARGET flown to surface commands.

The structure of PX4's fixed-wing attitude and rate controllers (``fw_att_control``,
``fw_rate_control``), for N aircraft at once:
1. attitude error / time constant -> Euler-rate setpoints (ZYX Euler angles, as PX4 takes them from
   the setpoint quaternion); the yaw rate from turn coordination g tan(phi) cos(theta) / V (PX4: the
   setpoint's yaw is not flown), from a heading hold, or none (ArduPlane's rudder mix);
2. Euler rates -> body-rate setpoints, clamped to the rate limits;
3. per axis u = FF s w_sp + (P e + integral) s^2 + trim with s = V_trim / V (airspeed scaling), the
   integral limited and frozen while the output saturates; u in [-1, 1] (+ = right roll, nose up,
   nose right). ArduPlane's roll and pitch loops are the same structure with other gains.
State per row: the three integrators and the trims (what a user's TRIM_* would hold).
"""

from __future__ import annotations

import math

import numpy as np

from saos_companion.control.backend import NUMPY
from saos_companion.control.frames import quat_from_zxy, zyx_from_quat

from .config import AttitudeLoopParams, InnerLoopParams
from .point_mass import GRAVITY_MPS2

clip = NUMPY.clip        # np.clip costs several times more per call (the batch calls it every step)

COORDINATION_BANK_LIMIT_RAD = math.radians(80.0)   # PX4 fw_yaw_controller's bound on tan(phi)


def wrap_pi(a: np.ndarray) -> np.ndarray:
    return np.remainder(a + math.pi, 2.0 * math.pi) - math.pi


class AttitudeLoop:
    def __init__(self, params: AttitudeLoopParams, limits: InnerLoopParams, n: int):
        self.p = params
        self.limits = limits
        self.integral = np.zeros((3, n))
        self.trim = np.zeros((3, n))
        self.gains = np.array([params.roll_rate_gains, params.pitch_rate_gains, params.yaw_rate_gains])  # (3, PIF)
        self.imax = np.array(params.integrator_limits)[:, None]
        self.rate_max = np.array([params.roll_rate_max_radps, params.pitch_rate_max_radps, params.yaw_rate_max_radps])[:, None]

    def rate_setpoints(self, roll_cmd, pitch_cmd, yaw_cmd, attitude_zyx, airspeed, heading_offset=None):
        """Body-rate setpoints (3, N) for commanded ZXY Euler angles (the controller's convention)."""
        p, lim = self.p, self.limits
        w, x, y, z = quat_from_zxy(roll_cmd, pitch_cmd, yaw_cmd)
        roll_sp, pitch_sp, yaw_sp = zyx_from_quat(w, x, y, z)
        roll_sp = clip(roll_sp, -lim.max_bank_rad, lim.max_bank_rad)
        pitch_sp = clip(pitch_sp, lim.pitch_min_rad, lim.pitch_max_rad)
        roll, pitch, yaw = attitude_zyx
        roll_dot = (roll_sp - roll) / p.roll_time_constant_s
        pitch_dot = (pitch_sp - pitch) / p.pitch_time_constant_s
        if p.yaw_mode == "coordinated":
            # PX4 fw_yaw_controller: the roll used is bounded by 80 deg and by the roll setpoint's magnitude
            bank = clip(roll, -COORDINATION_BANK_LIMIT_RAD, COORDINATION_BANK_LIMIT_RAD)
            bank = clip(bank, -np.abs(roll_sp), np.abs(roll_sp))
            yaw_dot = GRAVITY_MPS2 * np.tan(bank) * np.cos(pitch) / clip(airspeed, *p.airspeed_scale_range_mps)
        elif p.yaw_mode == "heading_hold":
            target = yaw_sp if heading_offset is None else yaw_sp + heading_offset
            yaw_dot = wrap_pi(target - yaw) / p.heading_time_constant_s
        else:
            yaw_dot = np.zeros_like(roll)
        sr, cr = np.sin(roll), np.cos(roll)
        sp, cp = np.sin(pitch), np.cos(pitch)
        rates = np.stack([roll_dot - sp * yaw_dot,
                          cr * pitch_dot + cp * sr * yaw_dot,
                          -sr * pitch_dot + cr * cp * yaw_dot])
        return clip(rates, -self.rate_max, self.rate_max)

    def surfaces(self, rate_sp: np.ndarray, body_rates: np.ndarray, airspeed: np.ndarray, dt: float,
                 active=None) -> np.ndarray:
        """Normalised aileron, elevator, rudder commands (3, N) in [-1, 1] (+: right roll, nose up, nose right)."""
        lo, hi = self.p.airspeed_scale_range_mps
        scale = self.p.airspeed_trim_mps / clip(airspeed, lo, hi)
        error = rate_sp - body_rates
        kp, ki, kff = self.gains[:, 0:1], self.gains[:, 1:2], self.gains[:, 2:3]
        unclipped = kff * rate_sp * scale + (kp * error + self.integral) * scale * scale + self.trim
        u = clip(unclipped, -1.0, 1.0)
        # integrate unless the output is already saturated in the direction the error pushes
        pushing_out = ((unclipped >= 1.0) & (error > 0.0)) | ((unclipped <= -1.0) & (error < 0.0))
        grown = clip(self.integral + ki * error * dt, -self.imax, self.imax)
        keep = pushing_out if active is None else pushing_out | ~active
        if self.p.yaw_mode == "rudder_mix":     # no yaw loop: the rudder only follows the aileron
            keep = keep.copy()
            keep[2] = True
            u[2] = clip(self.p.rudder_mix * u[0] + self.trim[2], -1.0, 1.0)
        self.integral = np.where(keep, self.integral, grown)
        return u
