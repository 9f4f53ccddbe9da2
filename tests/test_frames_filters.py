"""Attitude conversions and the Butterworth bank."""

from __future__ import annotations

import numpy as np
from scipy import signal

from saos_companion.control.backend import NUMPY, SCALAR
from saos_companion.control.filters import LowPassBank, butterworth_lowpass
from saos_companion.control.frames import (ned_acceleration_from_imu, quat_from_zxy, quat_from_zyx,
                                           rotation_from_quat, rotation_from_zxy, rotation_from_zyx,
                                           zxy_from_quat, zyx_from_quat)


def test_zxy_quaternion_matches_rotation_and_round_trips():
    rng = np.random.default_rng(0)
    phi, theta, psi = rng.uniform(-1.2, 1.2, 200), rng.uniform(-1.2, 1.2, 200), rng.uniform(-3, 3, 200)
    q = np.stack(quat_from_zxy(phi, theta, psi, NUMPY), -1)
    np.testing.assert_allclose(rotation_from_quat(q), rotation_from_zxy(phi, theta, psi), atol=1e-12)
    back = zxy_from_quat(*q.T, xp=NUMPY)
    np.testing.assert_allclose(np.stack(back), np.stack([phi, theta, psi]), atol=1e-10)
    # body x axis is the paper's thrust direction
    xb = rotation_from_zxy(phi, theta, psi)[..., :, 0]
    expect = np.stack([np.cos(theta) * np.cos(psi) - np.sin(phi) * np.sin(theta) * np.sin(psi),
                       np.cos(theta) * np.sin(psi) + np.sin(phi) * np.sin(theta) * np.cos(psi),
                       -np.cos(phi) * np.sin(theta)], -1)
    np.testing.assert_allclose(xb, expect, atol=1e-12)


def test_zyx_round_trip_and_scalar_backend():
    q = quat_from_zyx(0.3, -0.2, 1.0, SCALAR)
    np.testing.assert_allclose(rotation_from_quat(np.array(q)), rotation_from_zyx(0.3, -0.2, 1.0), atol=1e-12)
    np.testing.assert_allclose(zyx_from_quat(*q, xp=SCALAR), (0.3, -0.2, 1.0), atol=1e-12)
    assert quat_from_zxy(0.0, 0.0, 0.0, SCALAR) == (1.0, 0.0, 0.0, 0.0)


def test_imu_specific_force_to_kinematic_acceleration():
    q = np.array(quat_from_zxy(0.2, 0.1, 0.5, NUMPY))
    R = rotation_from_quat(q)
    # at rest the accelerometer reads -g in NED, rotated into the body
    f_body = R.T @ np.array([0.0, 0.0, -9.81])
    np.testing.assert_allclose(ned_acceleration_from_imu(q, f_body, 9.81), 0.0, atol=1e-12)


def test_bank_equals_scipy_lfilter_and_starts_in_steady_state():
    c = butterworth_lowpass(5.0, 100.0)
    b, a = signal.butter(2, 5.0, fs=100.0)
    rng = np.random.default_rng(4)
    x = rng.normal(size=300) + 2.0
    bank = LowPassBank(c, [2.0])
    out = [bank.update([xi])[0] for xi in x]
    zi = signal.lfilter_zi(b, a) * 2.0
    ref, _ = signal.lfilter(b, a, x, zi=zi)
    np.testing.assert_allclose(out, ref, atol=1e-12)
    steady = LowPassBank(c, [3.5])
    assert steady.update([3.5])[0] == np.float64(3.5) or abs(steady.update([3.5])[0] - 3.5) < 1e-12
