"""G against a finite-difference Jacobian of the paper's acceleration model."""

from __future__ import annotations

import numpy as np

from saos_companion.config import load_aircraft_config
from saos_companion.control.aero import aero_model
from saos_companion.control.backend import NUMPY, SCALAR
from saos_companion.control.effectiveness import (effectiveness, reduced_rows, rotate_rows_to_heading,
                                                  specific_acceleration)

G0 = 9.81


def model_terms(aero, alpha, speed, q_over_m):
    """Signed lift and drag per unit mass (negative = up / against the heading) and slopes."""
    cl, dcl = aero.lift(alpha, SCALAR)
    cd, dcd = aero.drag(alpha, SCALAR)
    qv2 = q_over_m * speed ** 2
    return -qv2 * cl, -qv2 * dcl, -qv2 * cd, -qv2 * dcd


def test_G_is_the_jacobian_of_the_acceleration_model():
    cfg = load_aircraft_config("eclipson_c")
    aero = aero_model(cfg.aero)
    q_over_m = cfg.airframe.dynamic_pressure_coefficient / cfg.airframe.mass_kg
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(300):
        phi, theta, psi = rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.3), rng.uniform(-np.pi, np.pi)
        thrust, speed = rng.uniform(0.0, 20.0), rng.uniform(6.0, 14.0)
        alpha0 = rng.uniform(-0.2, 0.25)

        def accel(u):
            # alpha moves with theta (d alpha / d theta = 1); lift/drag directions do not
            alpha = alpha0 + (u[1] - theta)
            lift, _, drag, _ = model_terms(aero, alpha, speed, q_over_m)
            return np.array(specific_acceleration(u[0], u[1], psi, u[2], lift, drag, G0, SCALAR))

        u0 = np.array([phi, theta, thrust])
        fd = np.column_stack([(accel(u0 + h * e) - accel(u0 - h * e)) / (2 * h) for e in np.eye(3)])
        lift, dlift, _, ddrag = model_terms(aero, alpha0, speed, q_over_m)
        G = np.array(effectiveness(phi, theta, psi, thrust, lift, dlift, ddrag, SCALAR))
        scale = np.abs(fd).max()
        np.testing.assert_allclose(G, fd, rtol=0, atol=1e-6 * scale)


def test_reduced_matrices_are_blocks_of_the_full_one():
    rng = np.random.default_rng(2)
    n = 50
    args = [rng.uniform(-0.5, 0.5, n) for _ in range(3)] + [rng.uniform(0, 10, n)] + \
        [rng.uniform(-15, -5, n), rng.uniform(-80, -20, n), rng.uniform(-5, 0, n)]
    G = np.array(effectiveness(*args, NUMPY))           # (3, 3, n)
    v = rng.normal(size=(3, n))
    use_xy = rng.uniform(size=n) < 0.5                  # the variant may differ per batch row
    rows, vr = reduced_rows([list(r) for r in G], list(v), use_xy, NUMPY)
    rows = np.array(rows)                               # (2, 3, n)
    for k in range(n):
        keep = [0, 1] if use_xy[k] else [1, 2]
        np.testing.assert_array_equal(rows[:, :2, k], G[keep][:, 0:2, k])
        np.testing.assert_array_equal(rows[:, 2, k], G[keep][:, 2, k])
        np.testing.assert_array_equal(np.array(vr)[:, k], v[keep, k])


def test_heading_frame_rotates_rows_only():
    rng = np.random.default_rng(3)
    psi = 0.7
    G = rng.normal(size=(3, 3))
    v = rng.normal(size=3)
    Gh, vh = rotate_rows_to_heading(G.tolist(), v.tolist(), psi, SCALAR)
    Rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
    np.testing.assert_allclose(np.array(Gh), Rz.T @ G, atol=1e-14)
    np.testing.assert_allclose(vh, Rz.T @ v, atol=1e-14)


def test_signs_at_level_flight_are_physical():
    # wings level, facing north: lift up (negative), lift slope and drag slope negative
    G = np.array(effectiveness(0.0, 0.05, 0.0, 2.0, -9.81, -60.0, -3.0, SCALAR))
    assert G[1, 0] > 0          # roll right -> accelerate east
    assert G[2, 1] < 0          # pitch up -> accelerate up
    assert G[0, 1] < 0          # pitch up -> more drag (and thrust tilted up): slow down
    assert G[0, 2] > 0 and G[2, 2] < 0   # thrust forward and, pitched up, upward
