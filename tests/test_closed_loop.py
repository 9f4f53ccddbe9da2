"""Closed-loop sanity flights against a minimal point mass written here (not the real SITL).

The plant is deliberately not the controller's model: lift is perpendicular to the relative wind
and drag along it (the controller assumes fixed directions), it has parasite drag the controller
does not know about, a 2nd-order attitude response and a motor lag. The wind blows from the north
at 10 m/s; the updraft weakens upwind (w = w0 - k x), the shape that lets a reduced `yz` controller
find its zero-throttle position by holding altitude (paper §III, "Control switching method").
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from saos_companion.config import load_aircraft_config
from saos_companion.control.frames import quat_from_zxy, rotation_from_zxy
from saos_companion.control.indi import MODE_FULL, MODE_REDUCED_YZ, ControllerInput, Reference, SaosController

PLANT_RATE_HZ = 500
WIND_NORTH_MPS = -10.0          # blowing towards the south: the aircraft faces north into it
PARASITE_CD = 0.05              # airframe drag beyond the section polar
ATTITUDE_WN, ATTITUDE_ZETA = 9.5, 0.9


class PointMass:
    """p, v in NED; attitude (phi, theta) tracks its command through a 2nd-order response."""

    def __init__(self, cfg, p0, updraft0, updraft_gradient):
        self.cfg = cfg
        self.aero = None
        self.p = np.array(p0, dtype=float)
        self.v = np.zeros(3)
        self.att = np.zeros(2)
        self.att_rate = np.zeros(2)
        self.throttle = 0.0
        self.w0, self.k = updraft0, updraft_gradient
        self.accel = np.zeros(3)

    def wind(self, p):
        return np.array([WIND_NORTH_MPS, 0.0, -(self.w0 - self.k * p[0])])

    def forces(self, aero, cmd_throttle):
        af = self.cfg.airframe
        R = rotation_from_zxy(self.att[0], self.att[1], 0.0)
        v_air = self.v - self.wind(self.p)
        v_body = R.T @ v_air
        alpha = math.atan2(v_body[2], v_body[0])
        speed = float(np.linalg.norm(v_air))
        cl, _ = aero.lift(alpha, xp=_scalar())
        cd, _ = aero.drag(alpha, xp=_scalar())
        qbar = 0.5 * af.air_density_kgpm3 * speed ** 2 * af.wing_area_m2 / af.mass_kg
        y_body = R[:, 1]
        lift_dir = np.cross(y_body, v_air)
        lift_dir /= np.linalg.norm(lift_dir)
        accel = (qbar * cl * lift_dir - qbar * (cd + PARASITE_CD) * v_air / speed
                 + self.throttle * af.thrust_max_specific_mps2 * R[:, 0] + np.array([0, 0, 9.81]))
        return accel, alpha, speed

    def step(self, aero, cmd_att, cmd_throttle, dt):
        accel, alpha, speed = self.forces(aero, cmd_throttle)
        self.accel = accel
        self.v += accel * dt
        self.p += self.v * dt
        acc_att = ATTITUDE_WN ** 2 * (np.asarray(cmd_att) - self.att) - 2 * ATTITUDE_ZETA * ATTITUDE_WN * self.att_rate
        self.att_rate += acc_att * dt
        self.att += self.att_rate * dt
        lag = 1.0 - math.exp(-self.cfg.airframe.motor_bandwidth_radps * dt)
        self.throttle += lag * (cmd_throttle - self.throttle)
        return alpha, speed


def _scalar():
    from saos_companion.control.backend import SCALAR
    return SCALAR


def plant_wing():
    """This plant's own lift and drag: the NACA 1410 section with the original's Eclipson scales
    (SPLINE_AOA_SCALE 0.9, SPLINE_CL_SCALE 0.6 with offset 0.1, SPLINE_CD_SCALE 0.6) — fixed here, so
    that the flights do not move when the aircraft file's model is refitted."""
    import dataclasses

    from saos_companion.control.aero import aero_model
    a = load_aircraft_config("eclipson_c").aero
    return aero_model(dataclasses.replace(a, aoa_scale=0.9, aoa_offset_rad=0.0, cl_scale=0.6, cl_offset=0.1,
                                          cd_scale=0.6, cd_offset=0.0, induced_drag_factor=0.0))


def zero_throttle_trim(updraft0: float, gradient: float) -> tuple[float, float]:
    """(x, theta) where the plant hovers with zero throttle and wings level (independent solve)."""
    cfg = load_aircraft_config("eclipson_c")
    aero = plant_wing()

    def residual(unknowns):
        x, theta = unknowns
        plant = PointMass(cfg, (x, 0.0, -2.0), updraft0, gradient)
        plant.att[:] = (0.0, theta)
        accel, _, _ = plant.forces(aero, 0.0)
        return [accel[0], accel[2]]

    x, theta = optimize.fsolve(residual, [1.0, 0.0], xtol=1e-12)  # the root on the
    # normal side of the polar; a high-drag root exists far downstream in the stronger updraft
    assert np.allclose(residual([x, theta]), 0.0, atol=1e-9)
    return float(x), float(theta)


def fly(preset: str, updraft0: float, gradient: float, seconds: float = 40.0, axes: str = "yz",
        start_x: float = 0.0, start_theta: float = 0.0):
    cfg = load_aircraft_config("eclipson_c")
    ctrl = SaosController(cfg, preset=preset)
    ctrl.set_reduced_axes(axes)
    ref = Reference((0.0, 0.0, -2.0), 0.0)
    plant = PointMass(cfg, (start_x, 0.0, -2.0), updraft0, gradient)
    plant.att[1] = start_theta
    ratio = PLANT_RATE_HZ // int(cfg.controller.rate_hz)
    dt = 1.0 / PLANT_RATE_HZ
    cmd_att, cmd_thr = (0.0, 0.0), 0.1
    log = []
    wing = plant_wing()
    alpha, speed = plant.step(wing, cmd_att, cmd_thr, dt)
    for k in range(int(seconds * PLANT_RATE_HZ)):
        if k % ratio == 0:
            q = quat_from_zxy(plant.att[0], plant.att[1], 0.0, xp=_scalar())
            inp = ControllerInput(tuple(plant.p), tuple(plant.v), tuple(plant.accel), q, speed, alpha, True)
            out = ctrl.step(inp, ref)
            assert out.valid
            cmd_att, cmd_thr = (out.roll_rad, out.pitch_rad), out.throttle
            log.append((k * dt, *plant.p, out.throttle, out.record.mode, alpha))
        alpha, speed = plant.step(wing, cmd_att, cmd_thr, dt)
    return np.array(log)


def settled(log, last_s=5.0):
    t = log[:, 0]
    return log[t > t[-1] - last_s]


STRONG = dict(updraft0=1.3, gradient=0.2)   # excess updraft at the reference (x = 0)


def test_strong_updraft_saos_settles_at_zero_throttle_in_reduced_allocation():
    """Started in trim at the zero-throttle position upwind of the reference, SAOS stays there."""
    x_star, theta_star = zero_throttle_trim(**STRONG)
    assert x_star > 0.5                        # the field has excess updraft at the reference
    log = settled(fly("SAOS", **STRONG, seconds=20.0, start_x=x_star, start_theta=theta_star))
    _, x, y, z, throttle, mode, alpha = log.T
    assert throttle.max() < 0.005
    assert np.mean(mode == MODE_REDUCED_YZ) > 0.95
    assert abs(z.mean() + 2.0) < 0.05          # altitude held at the reference
    assert abs(x.mean() - x_star) < 0.1        # longitudinal position left to the updraft balance
    assert np.std(x) < 0.05 and np.std(z) < 0.05


def test_strong_updraft_from_the_reference_saos_heads_for_the_zero_throttle_position():
    x_star, _ = zero_throttle_trim(**STRONG)
    log = fly("SAOS", **STRONG, seconds=40.0)
    late = settled(log, 10.0)
    assert late[:, 4].max() < 0.005 and np.mean(late[:, 5] == MODE_REDUCED_YZ) > 0.95
    assert abs(late[:, 1].mean() - x_star) < 0.4
    assert abs(late[:, 3].mean() + 2.0) < 0.1


def test_weak_updraft_settles_with_throttle_in_full_allocation():
    log = settled(fly("SAOS", updraft0=0.0, gradient=0.0))
    _, x, y, z, throttle, mode, alpha = log.T
    assert throttle.min() > 0.01
    assert np.all(mode == MODE_FULL)
    assert abs(x.mean()) < 0.1 and abs(z.mean() + 2.0) < 0.1
    assert np.std(x) < 0.05 and np.std(z) < 0.05


@pytest.mark.parametrize("preset", ["BASE", "AOS-E"])
def test_without_switching_the_reduced_allocation_never_runs(preset):
    log = fly(preset, **STRONG, seconds=10.0)
    assert np.all(log[:, 5] == MODE_FULL)
