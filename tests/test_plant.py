"""The point-mass plant against independent computations: rotations, forces, glide, responses, trim."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from saos_companion.control.frames import rotation_from_zxy
from saos_companion.params import ConfigError
from sitl.plant.aero import plant_aero
from sitl.plant.config import load_plant_config
from sitl.plant.point_mass import GRAVITY_MPS2, PlantState, PointMassPlant, body_axes
from sitl.plant.trim import excess_updraft, hover_trim

CFG = load_plant_config("eclipson_c")
AERO = plant_aero(CFG)


def plant(n=1, **state) -> PointMassPlant:
    s = PlantState.zeros(n)
    for k, v in state.items():
        setattr(s, k, np.broadcast_to(np.asarray(v, float), (n,)).copy())
    return PointMassPlant(CFG, AERO, s)


def test_body_axes_are_the_columns_of_the_zxy_rotation():
    rng = np.random.default_rng(0)
    roll, pitch, yaw = rng.uniform(-1, 1, (3, 20))
    ax = body_axes(roll, pitch, yaw)
    R = rotation_from_zxy(roll, pitch, yaw)
    for k, axis in enumerate((ax.xb, ax.yb, ax.zb)):
        assert np.allclose(np.stack(axis, -1), R[..., :, k])


def test_forces_decompose_into_lift_drag_side_thrust():
    """Independent vector algebra with numpy cross products: the aerodynamic force along the airflow is
    -D, across it L (in the body x-z plane), along body y the side force."""
    rng = np.random.default_rng(1)
    n = 50
    st = dict(vx=rng.normal(0, 2, n), vy=rng.normal(0, 1, n), vz=rng.normal(0, 1, n),
              roll=rng.uniform(-0.4, 0.4, n), pitch=rng.uniform(-0.3, 0.3, n), yaw=rng.uniform(-0.3, 0.3, n),
              thrust_n=rng.uniform(0, 5, n))
    p = plant(n, **st)
    wind = (np.full(n, -10.0), rng.normal(0, 0.5, n), rng.normal(-1, 0.5, n))
    out = p.accelerations(p.state, wind)
    R = rotation_from_zxy(st["roll"], st["pitch"], st["yaw"])
    va = np.stack([st["vx"] - wind[0], st["vy"] - wind[1], st["vz"] - wind[2]], -1)
    vb = np.einsum("nji,nj->ni", R, va)
    alpha = np.arctan2(vb[:, 2], vb[:, 0])
    beta = np.arcsin(vb[:, 1] / np.linalg.norm(va, axis=1))
    assert np.allclose(out.aoa_rad, alpha) and np.allclose(out.sideslip_rad, beta)
    cl, cd = AERO.coefficients(alpha)
    q = 0.5 * CFG.aero.air_density_kgpm3 * np.sum(va * va, axis=1) * CFG.geometry.wing_area_m2 / CFG.geometry.mass_kg
    throttle = st["thrust_n"] / CFG.propulsion.thrust_max_n
    prop = (0.5 * CFG.aero.air_density_kgpm3 * np.sum(va * va, axis=1) * CFG.propulsion.disk_area_m2
            * CFG.propulsion.propeller_drag_coefficient / CFG.geometry.mass_kg
            * np.clip(1 - throttle / CFG.propulsion.propeller_drag_fade_throttle, 0, 1))
    lift_dir = np.cross(R[:, :, 1], va)
    lift_dir /= np.linalg.norm(lift_dir, axis=1, keepdims=True)
    expected = (q[:, None] * cl[:, None] * lift_dir - (q * cd + prop)[:, None] * va / np.linalg.norm(va, axis=1)[:, None]
                + (q * CFG.aero.side_force_per_rad * beta)[:, None] * R[:, :, 1]
                + (st["thrust_n"] / CFG.geometry.mass_kg)[:, None] * R[:, :, 0] + np.array([0, 0, GRAVITY_MPS2]))
    got = np.stack([out.ax, out.ay, out.az], -1)
    assert np.allclose(got, expected, atol=1e-9)
    specific = np.einsum("nji,nj->ni", R, expected - np.array([0, 0, GRAVITY_MPS2]))
    assert np.allclose(np.stack([out.fx, out.fy, out.fz], -1), specific, atol=1e-9)


def test_lift_model_is_a_finite_wing():
    """3-D slope below the section slope by 1/(1 + a0/(pi e AR)); stall inside the table, CLmax scaled."""
    a = np.radians([-2.0, 4.0])
    cl, cd = AERO.coefficients(a)
    slope = (cl[1] - cl[0]) / (a[1] - a[0])
    ar = CFG.geometry.aspect_ratio
    assert 4.0 < slope < 5.5
    assert AERO.slope_ratio == pytest.approx(1.0 / (1.0 + 7.1 / (math.pi * 0.85 * ar)), rel=0.05)
    assert math.radians(11) < AERO.alpha_stall_rad < math.radians(16)
    assert AERO.cl_max == pytest.approx(0.9 * 1.08, abs=0.08)
    assert np.all(cd > CFG.aero.parasite_drag_coefficient)


def test_free_glide_in_still_air_settles_on_the_polar_glide_angle():
    """Closed loop on physics alone: fixed attitude, no thrust, no wind; the steady glide angle must be
    atan(CD/CL) at the AoA the plant settles at, and its speed the one where lift balances weight."""
    pitch = math.radians(-3.0)
    p = plant(1, vx=9.0, pitch=pitch)
    p.cfg = CFG
    zero = (np.zeros(1),) * 3
    for _ in range(int(30 / 0.002)):
        out = p.step(0.002, zero, np.zeros(1), np.full(1, pitch), np.zeros(1), np.zeros(1))
    v = np.array([p.state.vx[0], p.state.vy[0], p.state.vz[0]])
    gamma = math.atan2(v[2], v[0])
    cl, cd = AERO.coefficients(out.aoa_rad)
    prop = (CFG.propulsion.disk_area_m2 * CFG.propulsion.propeller_drag_coefficient / CFG.geometry.wing_area_m2)
    assert gamma == pytest.approx(math.atan((cd[0] + prop) / cl[0]), abs=2e-3)
    assert out.aoa_rad[0] == pytest.approx(pitch + gamma, abs=1e-3)
    speed = np.linalg.norm(v)
    lift = 0.5 * CFG.aero.air_density_kgpm3 * speed ** 2 * CFG.geometry.wing_area_m2 * cl[0]
    assert lift == pytest.approx(CFG.geometry.mass_kg * GRAVITY_MPS2 * math.cos(gamma), rel=2e-3)


def test_attitude_follows_a_second_order_response():
    wn, zeta = CFG.inner_loop.natural_frequency_radps[1], CFG.inner_loop.damping_ratio[1]
    p = plant(1, vx=10.0)
    dt, step = 0.001, math.radians(5.0)
    wind = (np.zeros(1),) * 3
    t, pitch = [], []
    for k in range(1500):
        p.step(dt, wind, np.zeros(1), np.full(1, step), np.zeros(1), np.zeros(1))
        t.append((k + 1) * dt)
        pitch.append(p.state.pitch[0])
    t, pitch = np.array(t), np.array(pitch)
    wd = wn * math.sqrt(1 - zeta ** 2)
    exact = step * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    assert np.max(np.abs(pitch - exact)) < 0.01 * step


def test_autopilot_limits_and_motor_lag():
    p = plant(1, vx=10.0)
    wind = (np.zeros(1),) * 3
    tau = CFG.propulsion.motor_time_constant_s
    dt = 1e-4
    for _ in range(int(round(tau / dt))):
        p.step(dt, wind, np.full(1, 2.0), np.full(1, 1.0), np.zeros(1), np.ones(1))
    assert p.state.thrust_n[0] == pytest.approx((1 - math.exp(-1)) * CFG.propulsion.thrust_max_n, rel=1e-3)
    for _ in range(20000):
        p.step(dt, wind, np.full(1, 2.0), np.full(1, 1.0), np.zeros(1), np.ones(1))
    assert p.state.roll[0] == pytest.approx(CFG.inner_loop.max_bank_rad, abs=1e-3)
    assert p.state.pitch[0] == pytest.approx(CFG.inner_loop.pitch_max_rad, abs=1e-3)


def test_frozen_rows_do_not_move():
    p = plant(2, vx=10.0)
    before = p.state.copy()
    p.step(0.01, (np.zeros(2),) * 3, np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2),
           active=np.array([True, False]))
    assert p.state.x[1] == before.x[1] and p.state.vz[1] == before.vz[1] and p.state.x[0] != before.x[0]


def test_a_step_leaves_the_arrays_of_earlier_states_alone_and_reads_a_replaced_field():
    """Observers keep the state's arrays (a tick's record): a later step must not change them, and a
    field replaced from outside, or written into, is what the next step flies from."""
    p = plant(3, vx=10.0, pitch=0.05)
    zero = np.zeros(3)
    kept_x, kept_pitch = p.state.x, p.state.pitch
    copies = kept_x.copy(), kept_pitch.copy()
    for _ in range(3):
        p.step(0.01, (zero,) * 3, zero, zero, zero, zero)
    assert np.array_equal(kept_x, copies[0]) and np.array_equal(kept_pitch, copies[1])
    assert not np.array_equal(p.state.x, copies[0])
    p.state.z = np.array([-1.0, -2.0, -3.0])       # replaced, not written into
    p.step(0.01, (zero,) * 3, zero, zero, zero, zero)
    assert np.allclose(p.state.z, [-1.0, -2.0, -3.0], atol=0.01)
    p.state.pitch[1] = 0.3                          # written into: the array the next step reads
    p.step(0.01, (zero,) * 3, zero, zero, zero, zero)
    assert p.state.pitch[1] > 0.25 and p.state.pitch[0] < 0.1


def _wind_cases():
    # horizontal wind from the north and updraft, several strengths
    wn = np.array([-10.5, -10.5, -12.0, -9.0, -11.0])
    up = np.array([1.2, 2.0, 1.0, 0.6, 3.0])
    return wn, np.zeros(5), -up


def test_hover_trim_zeroes_the_plant_accelerations():
    wind = _wind_cases()
    trim = hover_trim(CFG, AERO, wind)
    assert trim.feasible.all()
    p = plant(5, pitch=trim.pitch_rad, yaw=trim.yaw_rad, thrust_n=trim.thrust_n)
    out = p.accelerations(p.state, wind)
    ok = trim.balanced
    assert ok.sum() >= 3 and not ok.all()        # the strongest updrafts are too much at zero throttle
    assert np.allclose(np.array([out.ax, out.ay, out.az])[:, ok], 0.0, atol=1e-6)
    assert np.all(trim.thrust_n >= 0.0) and np.all(trim.thrust_n[~ok] == 0.0)
    # where it is too much, the surplus pushes the aircraft along its air-relative path: upwind and down
    gamma = np.arctan2(-wind[2], -wind[0])
    assert np.all(out.ax[~ok] > 0)
    assert np.allclose(out.az[~ok] / out.ax[~ok], np.tan(gamma[~ok]))
    assert np.all(excess_updraft(CFG, AERO, wind)[~ok] > 0)


def test_excess_updraft_agrees_with_an_independent_zero_throttle_solve():
    """Sign: with the lift balanced at zero throttle, the along-flow residual has the sign of the excess;
    and the updraft at which the excess is zero is where fsolve finds a zero-throttle equilibrium."""
    wind = _wind_cases()
    excess = excess_updraft(CFG, AERO, wind)
    trim = hover_trim(CFG, AERO, wind)
    needs_thrust = trim.thrust_n > 1e-6
    assert np.array_equal(needs_thrust, excess < 0)

    def equilibrium(unknowns):     # pitch and updraft with zero thrust, for a 10.5 m/s horizontal wind
        pitch, up = unknowns
        p = plant(1, pitch=pitch)
        out = p.accelerations(p.state, (np.full(1, -10.5), np.zeros(1), np.full(1, -up)))
        return [out.ax[0], out.az[0]]

    pitch, up = optimize.fsolve(equilibrium, [0.0, 1.5], xtol=1e-12)
    at = excess_updraft(CFG, AERO, (np.array([-10.5]), np.zeros(1), np.array([-up])))
    assert at[0] == pytest.approx(0.0, abs=1e-6)


def test_no_weight_carried_is_nan():
    slow = (np.array([-3.0]), np.zeros(1), np.array([-0.5]))
    assert np.isnan(excess_updraft(CFG, AERO, slow)[0])
    assert not hover_trim(CFG, AERO, slow).feasible[0]


def test_bad_plant_files_say_which_key(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("geometry:\n  mass_kg: 0\naero:\n  polar: nowhere.csv\ninner_loop:\n  pitch_min_deg: 5\n")
    with pytest.raises(ConfigError) as err:
        load_plant_config(f)
    text = str(err.value)
    assert "geometry.mass_kg" in text and "inner_loop.pitch_min_deg" in text
    g = tmp_path / "q.yaml"
    g.write_text("aero:\n  polar: nowhere.csv\n")
    with pytest.raises(ConfigError, match="aero.polar: .*not found"):
        load_plant_config(g)
