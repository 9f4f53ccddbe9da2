"""The simulated aircraft — the truth the controller flies against — declared once, with units.

One file per aircraft (``configs/plant/*.yaml``). Both plants read ``geometry``, ``aero``,
``propulsion`` and ``sensors``; the point mass adds ``inner_loop`` (its attitude response), the
6-DOF rigid body adds ``sixdof`` (inertia cross term, stability and control derivatives, servos)
and ``attitude_loop`` (the emulated PX4/ArduPlane attitude and rate controllers). Sources and
reasoning of every derivative: ``docs/sixdof_derivatives.md``.
This is deliberately a different model from the controller's (``configs/aircraft``): a 3-D
corrected section polar with induced and parasite drag, the drag of the propeller at zero
throttle, sideslip side force, and an attitude response in place of the autopilot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saos_companion.config import load_config_file, resolve_config_path
from saos_companion.params import ConfigError, param, section

from . import YAW_MODES

DEG = math.pi / 180.0


@dataclass(frozen=True)
class GeometryParams:
    mass_kg: float = param(0.716, "flying mass with sensors and markers", "kg", min=0.0, min_exclusive=True)
    wing_area_m2: float = param(0.18, "reference wing area", "m^2", min=0.0, min_exclusive=True)
    span_m: float = param(1.10, "wing span", "m", min=0.0, min_exclusive=True)
    chord_m: float = param(0.164, "mean aerodynamic chord", "m", min=0.0, min_exclusive=True)
    inertia_kgm2: tuple[float, float, float] = param((0.0130, 0.0115, 0.0233), "Ixx, Iyy, Izz (6-DOF)",
                                                     "kg m^2", min=0.0)

    @property
    def aspect_ratio(self) -> float:
        return self.span_m ** 2 / self.wing_area_m2


@dataclass(frozen=True)
class PlantAeroParams:
    polar: str = param("naca1410", "bundled section polar name or CSV path")
    polar_alpha_column: str = param("alpha_deg", "CSV column: angle of attack in degrees")
    polar_cl_column: str = param("nf_CL_Re150k", "CSV column: section lift coefficient")
    polar_cd_column: str = param("nf_CD_Re150k", "CSV column: section drag coefficient")
    kink_low_rad: float = param(-2.0 * DEG, "laminar-bubble kink left out of the fit: lower edge", "rad", deg=True)
    kink_high_rad: float = param(1.0 * DEG, "laminar-bubble kink: upper edge", "rad", deg=True)
    oswald_efficiency: float = param(0.85, "span efficiency e (lift-slope correction and induced drag)",
                                     min=0.3, max=1.0)
    cl_max_factor: float = param(0.9, "3-D lift = this x section lift at the effective angle", min=0.3, max=1.2)
    parasite_drag_coefficient: float = param(0.03, "drag of fuselage, tail, vane, pitot and markers (on S)",
                                             min=0.0, max=1.0)
    side_force_per_rad: float = param(-0.3, "side-force coefficient per radian of sideslip CY_beta", "1/rad",
                                      min=-5.0, max=0.0)
    air_density_kgpm3: float = param(1.225, "air density", "kg/m^3", min=0.5, max=1.5)
    stall_margin_rad: float = param(0.0, "stall is declared this far above the AoA of maximum lift", "rad",
                                    deg=True, min=0.0)


@dataclass(frozen=True)
class PropulsionParams:
    thrust_max_n: float = param(17.2, "static thrust at full throttle", "N", min=0.0, min_exclusive=True)
    motor_time_constant_s: float = param(0.042, "first-order thrust lag", "s", min=0.0, min_exclusive=True)
    propeller_diameter_m: float = param(0.2, "propeller diameter", "m", min=0.0)
    propeller_drag_coefficient: float = param(
        0.2, "drag of the windmilling/stopped propeller at zero throttle / (dynamic pressure x disk area)",
        min=0.0, max=2.0)
    propeller_drag_fade_throttle: float = param(
        0.1, "throttle at which the propeller stops dragging (drag fades linearly to it)", min=0.0, max=1.0,
        min_exclusive=True)

    @property
    def disk_area_m2(self) -> float:
        return math.pi * 0.25 * self.propeller_diameter_m ** 2


@dataclass(frozen=True)
class InnerLoopParams:
    """The autopilot's attitude loop seen from outside: 2nd order per ZXY Euler axis (point mass).
    The bank and pitch limits and the heading disturbance apply to the 6-DOF plant too."""

    natural_frequency_radps: tuple[float, float, float] = param(
        (9.2, 9.7, 8.9), "roll, pitch, yaw natural frequency (sqrt of REF_ERR)", "rad/s", min=0.1)
    damping_ratio: tuple[float, float, float] = param((0.9, 0.9, 0.9), "roll, pitch, yaw damping ratio",
                                                      min=0.05, max=5.0)
    max_bank_rad: float = param(30.0 * DEG, "the autopilot's bank limit", "rad", deg=True, min=0.0, max=1.5)
    pitch_min_rad: float = param(-30.0 * DEG, "the autopilot's lowest pitch", "rad", deg=True, min=-1.5, max=0.0)
    pitch_max_rad: float = param(15.0 * DEG, "the autopilot's highest pitch", "rad", deg=True, min=0.0, max=1.5)
    heading_disturbance_rad: float = param(0.0, "STD of a slow random heading error (0: none)", "rad", deg=True,
                                           min=0.0, max=0.5)
    heading_disturbance_time_s: float = param(3.0, "correlation time of the heading error", "s", min=0.01)


@dataclass(frozen=True)
class SixDofParams:
    """Rigid-body aerodynamics beyond the polar (stability axes; rates made dimensionless with
    p b/2V, q c/2V, r b/2V). The wing-body CL(alpha) and CD(alpha) are the polar's (``aero``), the
    same as the point mass's: the polar is read as the *trimmed* aircraft's, so elevator lift counts
    only as a departure from the trim deflection at that AoA, and both plants agree in steady state.
    Defaults: the Eclipson C (docs/sixdof_derivatives.md §2)."""

    inertia_xz_kgm2: float = param(0.0, "product of inertia Ixz (body axes)", "kg m^2", min=-1.0, max=1.0)
    CL_q: float = param(3.0, "lift per q c/2V (tail)", "1/rad", min=-20.0, max=20.0)
    Cm_0: float = param(0.04, "pitching moment at zero AoA and elevator", min=-1.0, max=1.0)
    Cm_alpha: float = param(-0.50, "pitch stiffness (-CL_alpha x static margin)", "1/rad", min=-10.0, max=0.0)
    Cm_q: float = param(-10.0, "pitch damping per q c/2V", "1/rad", min=-100.0, max=0.0)
    Cm_alphadot: float = param(-4.0, "pitch damping per alpha-dot c/2V (applied with alpha-dot = q: over a "
                               "fixed ground point the flight path does not turn)", "1/rad", min=-100.0, max=0.0)
    Cl_beta: float = param(-0.07, "dihedral effect (roll per sideslip)", "1/rad", min=-2.0, max=2.0)
    Cl_p: float = param(-0.50, "roll damping per p b/2V (scaled by the polar's local lift slope near stall)",
                        "1/rad", min=-5.0, max=0.0)
    Cl_r_0: float = param(0.013, "roll per r b/2V, fin part", "1/rad", min=-2.0, max=2.0)
    Cl_r_per_CL: float = param(0.25, "roll per r b/2V per unit CL (wing)", "1/rad", min=-2.0, max=2.0)
    Cn_beta: float = param(0.065, "weathervane stability (yaw per sideslip)", "1/rad", min=-2.0, max=2.0)
    Cn_p_per_CL: float = param(-0.125, "yaw per p b/2V per unit CL (wing)", "1/rad", min=-2.0, max=2.0)
    Cn_r: float = param(-0.09, "yaw damping per r b/2V", "1/rad", min=-5.0, max=0.0)
    CY_r: float = param(0.18, "side force per r b/2V (fin)", "1/rad", min=-5.0, max=5.0)
    CL_de: float = param(0.27, "lift per radian of elevator (trailing edge down > 0)", "1/rad", min=-5.0,
                         max=5.0)
    Cm_de: float = param(-0.80, "pitching moment per radian of elevator (< 0: the trim is solved with it)",
                         "1/rad", min=-10.0, max=-1e-3)
    Cl_da: float = param(0.25, "roll per radian of aileron (right roll > 0)", "1/rad", min=0.0, max=5.0,
                         min_exclusive=True)
    Cn_da_per_CL: float = param(-0.05, "adverse aileron yaw per radian per unit CL", "1/rad", min=-2.0, max=2.0)
    CY_dr: float = param(0.10, "side force per radian of rudder (trailing edge left > 0)", "1/rad", min=-5.0,
                         max=5.0)
    Cl_dr: float = param(0.007, "roll per radian of rudder", "1/rad", min=-2.0, max=2.0)
    Cn_dr: float = param(-0.06, "yaw per radian of rudder", "1/rad", min=-5.0, max=0.0)
    max_deflection_rad: tuple[float, float, float] = param(
        (20.0 * DEG, 20.0 * DEG, 25.0 * DEG), "full throw of aileron, elevator, rudder", "rad", deg=True,
        min=0.0, max=1.0, min_exclusive=True)
    servo_time_constant_s: float = param(0.0185, "first-order servo lag (ACT_FREQ 53.94 rad/s)", "s", min=0.0,
                                         min_exclusive=True, max=1.0)
    servo_rate_limit_radps: float = param(300.0 * DEG, "servo slew limit", "rad/s", deg=True, min=0.0,
                                        min_exclusive=True)
    # Not a derivative but a disturbance: the "heading disturbance" of ``inner_loop`` acts on the 6-DOF
    # as a slow random yaw moment that weathervanes it by that angle (Cn_beta x angle).


@dataclass(frozen=True)
class AttitudeLoopParams:
    """The emulated autopilot of the 6-DOF plant, flying a SET_ATTITUDE_TARGET like PX4's
    ``fw_att_control`` + ``fw_rate_control``: attitude error / time constant -> Euler-rate setpoint
    -> body-rate setpoint -> PI + feed-forward rate loops scaled by airspeed -> normalised surfaces.
    Yaw: PX4 turn coordination (the setpoint's yaw is not flown), heading hold (tracks the setpoint's
    yaw, like the original INDI), or ArduPlane's default rudder mix (no yaw feedback).
    ArduPlane's roll and pitch loops have the same structure (docs/sixdof_derivatives.md §5)."""

    yaw_mode: str = param("coordinated", "yaw: PX4 turn coordination, heading hold, or ArduPlane rudder mix",
                          choices=YAW_MODES)
    roll_time_constant_s: float = param(0.2, "FW_R_TC (PX4 default 0.4; 0.2 is its minimum, nearest the "
                                        "original's INDI)", "s", min=0.02, max=2.0)
    pitch_time_constant_s: float = param(0.2, "FW_P_TC", "s", min=0.02, max=2.0)
    heading_time_constant_s: float = param(0.5, "heading hold: yaw error / this = yaw-rate setpoint", "s",
                                           min=0.02, max=10.0)
    roll_rate_max_radps: float = param(70.0 * DEG, "FW_R_RMAX", "rad/s", deg=True, min=0.0, min_exclusive=True)
    pitch_rate_max_radps: float = param(60.0 * DEG, "FW_P_RMAX_POS/NEG", "rad/s", deg=True, min=0.0,
                                      min_exclusive=True)
    yaw_rate_max_radps: float = param(50.0 * DEG, "FW_Y_RMAX", "rad/s", deg=True, min=0.0, min_exclusive=True)
    roll_rate_gains: tuple[float, float, float] = param((0.05, 0.1, 0.30), "FW_RR_P, _I, _FF", "1/(rad/s)",
                                                        min=0.0)
    pitch_rate_gains: tuple[float, float, float] = param((0.08, 0.1, 0.50), "FW_PR_P, _I, _FF", "1/(rad/s)",
                                                         min=0.0)
    yaw_rate_gains: tuple[float, float, float] = param((0.05, 0.1, 0.21), "FW_YR_P, _I, _FF", "1/(rad/s)",
                                                       min=0.0)
    integrator_limits: tuple[float, float, float] = param((0.2, 0.4, 0.2), "FW_RR/PR/YR_IMAX (surface units)",
                                                          min=0.0)
    rudder_mix: float = param(0.5, "rudder_mix mode: rudder = this x aileron (KFF_RDDRMIX)", min=0.0, max=2.0)
    airspeed_trim_mps: float = param(10.5, "FW_AIRSPD_TRIM: the gains are scaled by (this / airspeed)^2 "
                                     "(FF by its first power); set it to the tunnel speed", "m/s", min=1.0)
    airspeed_scale_range_mps: tuple[float, float] = param((7.0, 20.0), "airspeed clamped to FW_AIRSPD_STALL.."
                                                          "FW_AIRSPD_MAX for that scaling", "m/s", min=0.5)

    def check(self) -> list[tuple[str, str]]:
        lo, hi = self.airspeed_scale_range_mps
        return [("airspeed_scale_range_mps", "the first value must be below the second")] if lo >= hi else []


@dataclass(frozen=True)
class SensorParams:
    mocap_position_noise_m: float = param(0.0005, "mocap position noise STD per axis", "m", min=0.0)
    mocap_latency_s: float = param(0.01, "mocap to controller latency", "s", min=0.0, max=0.5)
    velocity_noise_mps: float = param(0.01, "velocity estimate noise STD per axis", "m/s", min=0.0)
    attitude_noise_rad: float = param(0.1 * DEG, "attitude estimate noise STD per axis", "rad", deg=True, min=0.0)
    imu_accel_noise_mps2: float = param(0.05, "accelerometer noise STD per axis", "m/s^2", min=0.0)
    imu_latency_s: float = param(0.004, "IMU and attitude latency", "s", min=0.0, max=0.5)
    airspeed_noise_mps: float = param(0.1, "airspeed noise STD", "m/s", min=0.0)
    aoa_noise_rad: float = param(0.6 * DEG, "AoA vane noise STD", "rad", deg=True, min=0.0)
    aoa_min_airspeed_mps: float = param(6.3, "below this airspeed the vane reports nothing", "m/s", min=0.0)
    air_data_latency_s: float = param(0.01, "airspeed and AoA latency", "s", min=0.0, max=0.5)


@dataclass(frozen=True)
class PlantConfig:
    """One simulated aircraft."""

    name: str = param("aircraft", "aircraft name")
    geometry: GeometryParams = section(GeometryParams)
    aero: PlantAeroParams = section(PlantAeroParams)
    propulsion: PropulsionParams = section(PropulsionParams)
    inner_loop: InnerLoopParams = section(InnerLoopParams)
    sixdof: SixDofParams = section(SixDofParams)
    attitude_loop: AttitudeLoopParams = section(AttitudeLoopParams)
    sensors: SensorParams = section(SensorParams)

    def check(self) -> list[tuple[str, str]]:
        problems = []
        if self.inner_loop.pitch_min_rad >= self.inner_loop.pitch_max_rad:
            problems.append(("inner_loop.pitch_max_deg", "must be above pitch_min_deg"))
        if self.aero.kink_low_rad >= self.aero.kink_high_rad:
            problems.append(("aero.kink_high_deg", "must be above kink_low_deg"))
        ixx, iyy, izz = self.geometry.inertia_kgm2
        if min(ixx, iyy, izz) <= 0.0 or ixx * izz <= self.sixdof.inertia_xz_kgm2 ** 2:
            problems.append(("geometry.inertia_kgm2", "with sixdof.inertia_xz_kgm2 not a positive-definite inertia "
                             "(the 6-DOF plant needs Ixx, Iyy, Izz > 0 and Ixx Izz > Ixz^2)"))
        return problems


def load_plant_config(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> PlantConfig:
    """A bundled plant (``eclipson_c``) or a plant file, validated; the polar is loaded to check it."""
    cfg = load_config_file(PlantConfig, name_or_path, "plant", overrides)
    from .aero import plant_aero
    try:
        plant_aero(cfg, name_or_path)
    except ConfigError as exc:             # the polar's problems, said of the plant file that names it
        where = resolve_config_path(name_or_path, "plant")
        raise ConfigError([f"{where}: {m}" for m in exc.messages]) from None
    return cfg
