"""6-DOF rigid-body aircraft plant for N aircraft at once, flown by an emulated autopilot.

Same interface as the point mass (``state``, ``outputs``, ``accelerations``, ``step`` taking the
attitude + throttle command), so the batch, the MAVLink SITL and the search study fly either.

Forces: the point mass's (the polar's lift perpendicular to the airflow in the body x-z plane, drag
along it, the propeller's drag at low throttle, thrust along body x, gravity) plus pitch-rate and
elevator lift and the side force CY_beta beta + CY_r r + CY_dr dr. Moments in stability axes: roll
(dihedral Cl_beta, damping Cl_p scaled by the polar's lift slope relative to its slope at the
derivatives' reference point, so it collapses at stall, Cl_r, ailerons, rudder), pitch (Cm_0 + Cm_alpha alpha, damping, elevator), yaw (weathervane
Cn_beta, Cn_p, damping Cn_r, adverse aileron yaw, rudder); Euler's equations with Ixz.

Steady-state agreement with the point mass: the polar is the *trimmed* aircraft's lift curve, so
the elevator's lift counts only as the departure from the deflection that trims the pitching
moment at that AoA; with q = 0 and the moment trimmed, the forces are the point mass's exactly.

The surfaces follow the autopilot's commands through a first-order servo lag and a slew limit;
the thrust follows the throttle through the motor lag. Semi-implicit Euler: rates and velocities
first, attitude and position with the new ones; the quaternion is renormalised every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from saos_companion.control.backend import NUMPY
from saos_companion.control.frames import quat_from_zxy, zxy_from_quat, zyx_from_quat

from .aero import PlantAero
from .attitude_loop import AttitudeLoop
from .config import PlantConfig, SixDofParams
from .point_mass import (GRAVITY_MPS2, Axes, Outputs, PlantState, fill_translational, force_coefficients,
                         propeller_drag)

clip = NUMPY.clip        # np.clip costs several times more per call (the batch calls it every step)

MIN_RATE_SPEED_MPS = 1.0      # the dimensionless rates p b/2V... are taken at no less than this airspeed


def reference_lift_slope(cfg: PlantConfig, aero: PlantAero) -> float:
    """The polar's lift slope at the derivatives' reference point — level flight at the autopilot's trim
    airspeed (the tunnel speed) — against which Cl_p is scaled: the derivatives hold there, and the
    roll damping follows the local slope of the polar away from it (down to collapse at stall)."""
    speed = cfg.attitude_loop.airspeed_trim_mps
    cl_ref = GRAVITY_MPS2 / (force_coefficients(cfg)[0] * speed * speed)
    alphas = np.linspace(aero.alpha_zero_lift_rad, aero.alpha_stall_rad, 400)
    cl, _, slope = aero.coefficients_and_lift_slope(alphas)
    above = np.nonzero(cl >= cl_ref)[0]
    i = int(above[0]) if above.size else 0          # heavier than the polar carries: the attached-flow slope
    return float(slope[i]) if slope[i] > 0.0 else float(np.max(slope))


def elevator_trim(d: SixDofParams, alpha):
    """The deflection that zeroes the pitching moment at ``alpha`` with q = 0 [rad]."""
    return -(d.Cm_0 + d.Cm_alpha * alpha) / d.Cm_de


@dataclass
class SixDofState(PlantState):
    """The point mass's fields (ZXY Euler angles derived from the quaternion; ``roll_rate``,
    ``pitch_rate``, ``yaw_rate`` hold the *body* rates p, q, r, as a gyro reads them) plus the
    quaternion body -> NED, and the surfaces' deflections [rad]."""

    qw: np.ndarray = None
    qx: np.ndarray = None
    qy: np.ndarray = None
    qz: np.ndarray = None
    aileron: np.ndarray = None      # > 0: right roll
    elevator: np.ndarray = None     # > 0: trailing edge down (nose down)
    rudder: np.ndarray = None       # > 0: trailing edge left (nose left)

    @classmethod
    def from_point_mass(cls, s: PlantState) -> "SixDofState":
        base = {f.name: getattr(s, f.name).astype(float).copy() for f in fields(PlantState)}
        qw, qx, qy, qz = quat_from_zxy(s.roll, s.pitch, s.yaw)
        zero = np.zeros_like(base["x"])
        return cls(**base, qw=qw, qx=qx, qy=qy, qz=qz, aileron=zero.copy(), elevator=zero.copy(),
                   rudder=zero.copy())


@dataclass
class _Flow:
    """Air data and body axes of one evaluation (kept for the moments and the autopilot)."""

    rot: tuple          # R body -> NED, rot[i][j]
    va: tuple           # air-relative velocity, NED
    speed: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray


class SixDofPlant:
    def __init__(self, cfg: PlantConfig, aero: PlantAero, state: PlantState, wind):
        self.cfg = cfg
        self.aero = aero
        g = cfg.geometry
        d = cfg.sixdof
        self.d = d
        self.mass = g.mass_kg
        self.span, self.chord = g.span_m, g.chord_m
        self.q_coeff, self.prop_coeff = force_coefficients(cfg)
        self.ixx, self.iyy, self.izz = g.inertia_kgm2
        self.ixz = d.inertia_xz_kgm2
        self.det = self.ixx * self.izz - self.ixz ** 2
        self.throw = np.array(d.max_deflection_rad)[:, None]
        self.reference_slope = reference_lift_slope(cfg, aero)
        self.state = state if isinstance(state, SixDofState) else SixDofState.from_point_mass(state)
        n = len(self.state.x)
        self.autopilot = AttitudeLoop(cfg.attitude_loop, cfg.inner_loop, n)
        self.outputs = Outputs(*(np.zeros(n) for _ in range(9)))
        self.heading_moment = np.zeros(n)
        # with heading hold the disturbance offsets the held heading; otherwise it is a yaw moment
        self.holds_heading = cfg.attitude_loop.yaw_mode == "heading_hold"
        self.trim_to(wind)

    # --- trim ----------------------------------------------------------------------------------

    def trim_to(self, wind) -> None:
        """Surfaces and the autopilot's trims set for the current state in ``wind`` (a trimmed aircraft)."""
        s = self.state
        flow = self._flow(s, wind)
        s.elevator = clip(elevator_trim(self.d, flow.alpha), -self.throw[1], self.throw[1])
        s.aileron = np.zeros_like(s.x)
        s.rudder = np.zeros_like(s.x)
        self.autopilot.trim[1] = -s.elevator / self.throw[1]
        self.accelerations(s, wind)

    # --- forces and moments --------------------------------------------------------------------

    @staticmethod
    def _rotation(s: SixDofState):
        w, x, y, z = s.qw, s.qx, s.qy, s.qz
        return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
                (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
                (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))

    def _flow(self, s: SixDofState, wind) -> _Flow:
        rot = self._rotation(s)
        van, vae, vad = s.vx - wind[0], s.vy - wind[1], s.vz - wind[2]
        u = rot[0][0] * van + rot[1][0] * vae + rot[2][0] * vad
        v = rot[0][1] * van + rot[1][1] * vae + rot[2][1] * vad
        w = rot[0][2] * van + rot[1][2] * vae + rot[2][2] * vad
        speed = np.sqrt(u * u + v * v + w * w)
        alpha = np.arctan2(w, u)
        beta = np.arcsin(clip(v / np.maximum(speed, 1e-6), -1.0, 1.0))
        return _Flow(rot, (van, vae, vad), speed, alpha, beta)

    def accelerations(self, s: SixDofState, wind) -> Outputs:
        """Kinematic NED acceleration, specific force, air data, and (kept) the angular acceleration."""
        d = self.d
        flow = self._flow(s, wind)
        rot, speed, alpha, beta = flow.rot, flow.speed, flow.alpha, flow.beta
        speed2 = speed * speed
        cl_polar, cd, lift_slope = self.aero.coefficients_and_lift_slope(alpha)
        p, q, r = s.roll_rate, s.pitch_rate, s.yaw_rate
        rate_speed = np.maximum(speed, MIN_RATE_SPEED_MPS)
        b2v, c2v = self.span / (2 * rate_speed), self.chord / (2 * rate_speed)
        ca, sa = np.cos(alpha), np.sin(alpha)
        p_s, r_s = p * ca + r * sa, r * ca - p * sa          # stability-axis rates
        q_hat = q * c2v
        cl = cl_polar + d.CL_q * q_hat + d.CL_de * (s.elevator - elevator_trim(d, alpha))
        cy = self.aero.side_force_per_rad * beta + d.CY_r * r_s * b2v + d.CY_dr * s.rudder
        qv2 = self.q_coeff * speed2            # dynamic pressure x S / m
        axes = Axes((rot[0][0], rot[1][0], rot[2][0]), (rot[0][1], rot[1][1], rot[2][1]),
                    (rot[0][2], rot[1][2], rot[2][2]))
        out = fill_translational(self.outputs, axes, flow.va, 1.0 / np.maximum(speed, 1e-6), qv2, cl, cd, cy,
                                 propeller_drag(self.cfg.propulsion, self.prop_coeff, speed2, s.thrust_n),
                                 s.thrust_n / self.mass)
        out.airspeed_mps, out.aoa_rad, out.sideslip_rad = speed, alpha, beta
        # moments: dimensionless in stability axes, then body axes
        damping_scale = clip(lift_slope / self.reference_slope, -0.5, 1.0)   # roll damping collapses at stall
        cl_roll = (d.Cl_beta * beta + d.Cl_p * damping_scale * p_s * b2v + (d.Cl_r_0 + d.Cl_r_per_CL * cl_polar)
                   * r_s * b2v + d.Cl_da * s.aileron + d.Cl_dr * s.rudder)
        cn_yaw = (d.Cn_beta * beta + d.Cn_p_per_CL * cl_polar * p_s * b2v + d.Cn_r * r_s * b2v
                  + d.Cn_da_per_CL * cl_polar * s.aileron + d.Cn_dr * s.rudder + self.heading_moment)
        cm = (d.Cm_0 + d.Cm_alpha * alpha + (d.Cm_q + d.Cm_alphadot) * q_hat + d.Cm_de * s.elevator)
        qs = qv2 * self.mass                 # dynamic pressure x S [N]
        roll_moment = qs * self.span * (cl_roll * ca - cn_yaw * sa)
        yaw_moment = qs * self.span * (cl_roll * sa + cn_yaw * ca)
        pitch_moment = qs * self.chord * cm
        a_roll = roll_moment + (self.iyy - self.izz) * q * r + self.ixz * p * q
        a_yaw = yaw_moment + (self.ixx - self.iyy) * p * q - self.ixz * q * r
        self.p_dot = (self.izz * a_roll + self.ixz * a_yaw) / self.det
        self.r_dot = (self.ixz * a_roll + self.ixx * a_yaw) / self.det
        self.q_dot = (pitch_moment + (self.izz - self.ixx) * p * r - self.ixz * (p * p - r * r)) / self.iyy
        return out

    # --- one step ------------------------------------------------------------------------------

    def step(self, dt: float, wind, roll_cmd, pitch_cmd, yaw_cmd, throttle_cmd, active=None,
             heading_error=None) -> Outputs:
        """Advance every active row by ``dt`` under the attitude + throttle command (ZXY Euler)."""
        s = self.state
        ap = self.autopilot
        if heading_error is not None and not self.holds_heading:
            # a yaw moment that weathervanes the aircraft by heading_error (Cn_beta beta + this = 0)
            self.heading_moment = self.d.Cn_beta * heading_error
        out = self.accelerations(s, wind)
        attitude = zyx_from_quat(s.qw, s.qx, s.qy, s.qz)
        rates = np.stack([s.roll_rate, s.pitch_rate, s.yaw_rate])
        rate_sp = ap.rate_setpoints(roll_cmd, pitch_cmd, yaw_cmd, attitude, out.airspeed_mps,
                                    heading_error if self.holds_heading else None)
        u = ap.surfaces(rate_sp, rates, out.airspeed_mps, dt, active)
        target = np.stack([u[0], -u[1], -u[2]]) * self.throw
        current = np.stack([s.aileron, s.elevator, s.rudder])
        lag = 1.0 - math.exp(-dt / self.d.servo_time_constant_s)
        slew = self.d.servo_rate_limit_radps * dt
        surfaces = current + clip(lag * (target - current), -slew, slew)

        new = {}
        new["vx"], new["vy"], new["vz"] = s.vx + out.ax * dt, s.vy + out.ay * dt, s.vz + out.az * dt
        new["x"], new["y"], new["z"] = s.x + new["vx"] * dt, s.y + new["vy"] * dt, s.z + new["vz"] * dt
        p = s.roll_rate + self.p_dot * dt
        q = s.pitch_rate + self.q_dot * dt
        r = s.yaw_rate + self.r_dot * dt
        w, x, y, z = s.qw, s.qx, s.qy, s.qz
        h = 0.5 * dt
        w, x, y, z = (w - h * (x * p + y * q + z * r), x + h * (w * p + y * r - z * q),
                      y + h * (w * q - x * r + z * p), z + h * (w * r + x * q - y * p))
        norm = 1.0 / np.sqrt(w * w + x * x + y * y + z * z)
        new["qw"], new["qx"], new["qy"], new["qz"] = w * norm, x * norm, y * norm, z * norm
        new["roll_rate"], new["pitch_rate"], new["yaw_rate"] = p, q, r
        new["aileron"], new["elevator"], new["rudder"] = surfaces[0], surfaces[1], surfaces[2]
        motor = 1.0 - math.exp(-dt / self.cfg.propulsion.motor_time_constant_s)
        thrust_target = clip(throttle_cmd, 0.0, 1.0) * self.cfg.propulsion.thrust_max_n
        new["thrust_n"] = s.thrust_n + motor * (thrust_target - s.thrust_n)
        for name, value in new.items():
            setattr(s, name, value if active is None else np.where(active, value, getattr(s, name)))
        s.roll, s.pitch, s.yaw = zxy_from_quat(s.qw, s.qx, s.qy, s.qz)
        return out
