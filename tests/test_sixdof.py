"""The 6-DOF plant and its emulated autopilot: steady-state agreement with the point mass, rigid-body
physics against conservation laws, the attitude loop's bandwidth, stability in a uniform wind,
and the plant selectable in the sweep, the map and the MAVLink SITL."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from saos_companion.control.frames import quat_from_zxy, rotation_from_quat
from sitl.batch import initial_state
from sitl.plant import build_plant
from sitl.plant.aero import plant_aero
from sitl.plant.config import load_plant_config
from sitl.plant.trim import excess_updraft, hover_trim
from sitl.wind import UniformWind, load_wind_config, steady_wind

DT = 1.0 / 300.0


def _plant_cfg(name="eclipson_c", **loop):
    cfg = load_plant_config(name)
    return replace(cfg, attitude_loop=replace(cfg.attitude_loop, **loop)) if loop else cfg


def _fly(plant, wind, cmd, seconds, record=None):
    for _ in range(int(round(seconds / DT))):
        s = plant.state
        plant.step(DT, wind.components(0.0, s.x, s.y, s.z), *cmd)
        if record is not None:
            record(plant)


def _zero_throttle_equilibria(cfg, aero, field_, stations=(0.6, 1.0, 1.4, 1.8)):
    """Points of the zero-throttle arc (excess updraft = 0), found by an independent root search in height."""
    points = []
    for x in stations:
        def excess(z):
            return float(excess_updraft(cfg, aero, field_.components(0.0, np.array([x]), np.zeros(1),
                                                                     np.array([z])))[0])
        zs = np.linspace(-3.6, -1.6, 41)
        values = np.array([excess(z) for z in zs])
        ok = np.isfinite(values)
        for i in range(len(zs) - 1):
            if ok[i] and ok[i + 1] and values[i] * values[i + 1] < 0.0:
                points.append((x, 0.0, brentq(excess, zs[i], zs[i + 1], xtol=1e-10)))
                break
    assert len(points) >= 3, points
    return np.array(points).T


@pytest.mark.parametrize("name", ["eclipson_c", "seal_g1500"])
def test_trims_at_the_point_mass_zero_throttle_equilibria(name):
    cfg = _plant_cfg(name)
    aero = plant_aero(cfg, name)
    field_ = steady_wind(load_wind_config("ojf_ramp", {"ojf_ramp.speed_mps": 10.5 if name == "eclipson_c" else 11.5}))
    pts = _zero_throttle_equilibria(cfg, aero, field_)
    wind = field_.components(0.0, *pts)
    trim = hover_trim(cfg, aero, wind)
    assert np.all(trim.thrust_n < 1e-3 * cfg.propulsion.thrust_max_n)        # zero throttle holds there
    point = build_plant("point_mass", cfg, aero, initial_state(trim, pts), wind)
    six = build_plant("sixdof", cfg, aero, initial_state(trim, pts), wind)
    a_pm = point.accelerations(point.state, wind)
    a_6 = six.accelerations(six.state, wind)
    for k in ("ax", "ay", "az", "fx", "fy", "fz", "airspeed_mps", "aoa_rad"):
        np.testing.assert_allclose(getattr(a_6, k), getattr(a_pm, k), atol=1e-9, err_msg=k)
    assert np.max(np.abs([a_6.ax, a_6.ay, a_6.az])) < 1e-6                # an equilibrium, not just agreement
    assert np.max(np.abs([six.p_dot, six.q_dot, six.r_dot])) < 1e-9       # and the moments are trimmed
    assert np.all(np.abs(six.state.elevator) < cfg.sixdof.max_deflection_rad[1])
    # released at zero throttle under its own autopilot holding the trim attitude, it stays put
    cmd = (np.zeros(pts.shape[1]), trim.pitch_rad, trim.yaw_rad, np.zeros(pts.shape[1]))
    _fly(six, field_, cmd, 3.0)
    s = six.state
    drift = np.sqrt((s.x - pts[0]) ** 2 + (s.y - pts[1]) ** 2 + (s.z - pts[2]) ** 2)
    assert drift.max() < 2e-3, drift


def test_rigid_body_conserves_angular_momentum_and_energy_without_aerodynamics():
    cfg = load_plant_config("eclipson_c", {"sixdof.inertia_xz_kgm2": 0.002})
    aero = plant_aero(cfg, "eclipson_c")
    still = UniformWind()
    trim = hover_trim(cfg, aero, UniformWind(-10.5, 0, -1.0).components(0, np.zeros(1), np.zeros(1), np.zeros(1)))
    plant = build_plant("sixdof", cfg, aero, initial_state(trim, np.zeros((3, 1))), still.components(0, 0, 0, 0))
    plant.q_coeff = 0.0          # no air: a free rigid body (gravity acts through the CG)
    plant.prop_coeff = 0.0
    s = plant.state
    s.roll_rate, s.pitch_rate, s.yaw_rate = np.array([2.0]), np.array([-1.0]), np.array([1.5])
    ixx, iyy, izz = cfg.geometry.inertia_kgm2
    inertia = np.array([[ixx, 0, -0.002], [0, iyy, 0], [-0.002, 0, izz]])

    def invariants():
        w = np.array([s.roll_rate[0], s.pitch_rate[0], s.yaw_rate[0]])
        rot = rotation_from_quat(np.array([s.qw[0], s.qx[0], s.qy[0], s.qz[0]]))
        return rot @ inertia @ w, 0.5 * w @ inertia @ w

    h0, e0 = invariants()
    for _ in range(2000):
        s = plant.state
        plant.step(1.0 / 4000.0, still.components(0, s.x, s.y, s.z), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1))
    h1, e1 = invariants()
    assert abs(s.roll_rate[0] - 2.0) > 0.05                    # it really tumbled (the rates changed)
    assert np.linalg.norm(h1 - h0) < 2e-3 * np.linalg.norm(h0)
    assert abs(e1 - e0) < 2e-3 * e0


def _hover_in_uniform_wind(cfg, n=1):
    aero = plant_aero(cfg, cfg.name)
    wind = UniformWind(-10.5, 0.0, -0.5)
    start = np.tile(np.array([[0.0], [0.0], [-2.0]]), (1, n))
    w0 = wind.components(0.0, *start)
    trim = hover_trim(cfg, aero, w0)
    plant = build_plant("sixdof", cfg, aero, initial_state(trim, start), w0)
    return plant, wind, trim, trim.thrust_n / cfg.propulsion.thrust_max_n


@pytest.mark.parametrize("tc", [0.2, 0.4])
def test_attitude_loop_reaches_the_configured_bandwidth(tc):
    """A step of the attitude setpoint is 63 % done after about the configured time constant
    (FW_R_TC / FW_P_TC: bandwidth 1/TC), without large overshoot."""
    cfg = _plant_cfg(roll_time_constant_s=tc, pitch_time_constant_s=tc)
    for axis, step_deg in (("roll", 10.0), ("pitch", 5.0)):
        plant, wind, trim, thr = _hover_in_uniform_wind(cfg)
        roll = np.radians([step_deg]) if axis == "roll" else np.zeros(1)
        pitch = trim.pitch_rad + (np.radians(step_deg) if axis == "pitch" else 0.0)
        trace = []
        base = float(getattr(plant.state, axis)[0])
        _fly(plant, wind, (roll, pitch, trim.yaw_rad, thr), 3.0,
             lambda p: trace.append(math.degrees(float(getattr(p.state, axis)[0]) - base)))
        trace = np.array(trace)
        t = DT * np.arange(1, len(trace) + 1)
        t63 = t[np.argmax(trace >= 0.632 * step_deg)]
        assert 0.6 * tc <= t63 <= 1.5 * tc, (axis, t63)
        assert trace.max() < 1.2 * step_deg, axis
        assert trace[-1] > 0.65 * step_deg, axis     # pitch: held against the static stability mostly by FF


@pytest.mark.parametrize("yaw_mode", ["coordinated", "heading_hold", "rudder_mix"])
def test_stable_in_a_uniform_wind_with_the_outer_loop_off(yaw_mode):
    """Released banked 10 deg, yawed 10 deg off the wind and rolling, the aircraft under its own
    autopilot (wings-level, trim pitch and throttle) settles: roll, sideslip and rates die out."""
    cfg = _plant_cfg(yaw_mode=yaw_mode)
    plant, wind, trim, thr = _hover_in_uniform_wind(cfg)
    s = plant.state
    s.qw, s.qx, s.qy, s.qz = quat_from_zxy(np.radians([10.0]), trim.pitch_rad, trim.yaw_rad + np.radians(10.0))
    s.roll_rate = np.array([0.5])
    peak = [0.0]

    def watch(p):
        peak[0] = max(peak[0], abs(float(p.state.roll[0])))

    _fly(plant, wind, (np.zeros(1), trim.pitch_rad, trim.yaw_rad, thr), 12.0, watch)
    s = plant.state
    assert math.degrees(peak[0]) < 25.0
    assert abs(math.degrees(s.roll[0])) < 0.3
    assert abs(math.degrees(plant.outputs.sideslip_rad[0])) < 1.0
    assert max(abs(s.roll_rate[0]), abs(s.pitch_rate[0]), abs(s.yaw_rate[0])) < 0.01
    assert abs(math.degrees(s.yaw[0])) < 10.0               # turned towards the wind, not away


def test_heading_disturbance_weathervanes_the_coordinated_aircraft_by_that_angle():
    """On a sting (translation held, as in a tunnel balance), the disturbance's yaw moment settles the
    coordinated aircraft at a sideslip of minus that angle, and it stays there."""
    cfg = _plant_cfg(yaw_mode="coordinated")
    plant, wind, trim, thr = _hover_in_uniform_wind(cfg)
    offset = math.radians(4.0)
    betas = []
    for k in range(int(12.0 / DT)):
        s = plant.state
        plant.step(DT, wind.components(0.0, s.x, s.y, s.z), np.zeros(1), trim.pitch_rad, trim.yaw_rad, thr,
                   heading_error=np.array([offset]))
        s.vx, s.vy, s.vz = np.zeros(1), np.zeros(1), np.zeros(1)
        betas.append(plant.outputs.sideslip_rad[0])
    settled = np.array(betas[int(6.0 / DT):])
    assert np.all(np.abs(settled / -offset - 1.0) < 0.1), (settled.min(), settled.max())


def test_frozen_rows_stay_put_and_keep_their_autopilot_state():
    cfg = _plant_cfg()
    plant, wind, trim, thr = _hover_in_uniform_wind(cfg, n=2)
    before = plant.state.copy()
    integral = plant.autopilot.integral[:, 1].copy()
    active = np.array([True, False])
    for _ in range(100):
        s = plant.state
        plant.step(DT, wind.components(0, s.x, s.y, s.z), np.radians([10.0, 10.0]), trim.pitch_rad, trim.yaw_rad, thr,
                   active=active)
    s = plant.state
    for name in ("x", "z", "qw", "qx", "roll_rate", "aileron", "thrust_n"):
        assert getattr(s, name)[1] == getattr(before, name)[1], name
    assert abs(s.roll[0] - before.roll[0]) > 0.05
    np.testing.assert_array_equal(plant.autopilot.integral[:, 1], integral)


def test_bad_inertia_is_one_clear_error(tmp_path, capsys):
    from saos_companion.cli import main
    from saos_companion.params import ConfigError
    with pytest.raises(ConfigError, match="positive-definite"):
        load_plant_config("eclipson_c", {"sixdof.inertia_xz_kgm2": 0.5})
    bad = tmp_path / "flat.yaml"
    bad.write_text("geometry:\n  inertia_kgm2: [0.013, 0.0, 0.023]\n")
    assert main(["sitl", "map", "--aircraft", str(bad), "--out", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err
    assert "geometry.inertia_kgm2" in err and len(err.strip().splitlines()) == 1


def test_sweep_cli_flies_the_6dof_plant_and_says_so(tmp_path, capsys):
    import json
    from saos_companion.cli import main
    assert main(["sweep", "--refs", "3", "--duration", "8", "--presets", "BASE,SAOS", "--plant-model", "sixdof",
                 "--out", str(tmp_path), "--no-plots", "--workers", "1"]) == 0
    assert "6-DOF plant" in capsys.readouterr().out
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["settings"][0]["plant_model"] == "sixdof"
    with pytest.raises(SystemExit) as exit_:
        main(["sweep", "--plant-model", "rigid"])
    assert exit_.value.code == 2 and "invalid choice: 'rigid'" in capsys.readouterr().err


def test_the_6dof_map_is_the_point_mass_map_where_the_elevator_can_trim(capsys):
    from sitl.feasibility import compute_map, slice_for
    wind_cfg = load_wind_config("ojf_ramp")
    field_ = steady_wind(wind_cfg)
    cut = slice_for(wind_cfg, field_)
    cfg = load_plant_config("eclipson_c")
    aero = plant_aero(cfg, "eclipson_c")
    point = compute_map(cfg, aero, field_, resolution_m=0.1, **cut)
    six = compute_map(cfg, aero, field_, resolution_m=0.1, plant_model="sixdof", **cut)
    np.testing.assert_array_equal(six.feasible, point.feasible)       # the bundled throws trim everywhere
    de = six.elevator_trim_rad[six.feasible]
    assert np.all(np.abs(de) < cfg.sixdof.max_deflection_rad[1]) and np.ptp(de) > 0.0
    # a nose-up moment the elevator cannot cancel (Cm_0 0.4 needs ~ 25 deg down): nowhere to hover
    tail_heavy = load_plant_config("eclipson_c", {"sixdof.Cm_0": 0.4})
    assert not compute_map(tail_heavy, aero, field_, resolution_m=0.1, plant_model="sixdof", **cut).feasible.any()
    assert compute_map(tail_heavy, aero, field_, resolution_m=0.1, **cut).feasible.any()   # the point mass has no Cm


def test_fidelity_study_runner_writes_every_plant_and_configuration(tmp_path, capsys):
    import csv
    from sitl.fidelity_study import main
    assert main(["--refs", "2", "--duration", "3", "--cases", "0", "--workers", "1", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader((tmp_path / "rows.csv").open()))
    assert {r["plant"] for r in rows} == {"point_mass", "sixdof"}
    assert len(rows) == 2 * 8 and all(r["runs"] == "2" for r in rows)
    assert "### default" in capsys.readouterr().out
    assert main(["--cases", "99", "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize("plant_model", ["point_mass", "sixdof"])
def test_simulated_autopilot_carries_the_heading_disturbance(plant_model):
    """The MAVLink SITL's vehicle applies the plant file's heading disturbance (seeded) on either plant."""
    from saos_companion.config import load_aircraft_config
    from saos_companion.runtime.flavours import FLAVOURS
    from sitl.autopilot.vehicle import SimVehicle
    spread = {}
    for sigma in (0.0, 4.0):
        cfg = load_plant_config("eclipson_c", {"inner_loop.heading_disturbance_deg": sigma})
        v = SimVehicle(FLAVOURS["px4"], load_aircraft_config("eclipson_c"), cfg, plant_aero(cfg, "eclipson_c"),
                       steady_wind(load_wind_config("ojf_ramp")), (1.1, 0.0, -2.8), seed=3, plant_model=plant_model)
        yaws = []
        for k in range(3000):
            v.step()
            yaws.append(float(v.plant.state.yaw[0]))
        spread[sigma] = math.degrees(np.std(yaws[600:]))
    assert spread[0.0] < 0.2 and spread[4.0] > 3 * spread[0.0] + 0.5, spread


def test_sideslip_mechanism_regressions_find_the_dihedral():
    """The study's regressions, small: on the 6-DOF a sideslip makes a roll tracking error (dihedral
    against a P-only attitude loop); without dihedral, and on the point mass, far less."""
    import io
    from sitl.fidelity_study import sideslip_mechanism
    rows = sideslip_mechanism(3, 9.0, out=io.StringIO())
    by = {(r["plant"], r["preset"]): r for r in rows}
    assert len(rows) == 8
    six, flat, point = by[("6-DOF", "BASE")], by[("6-DOF, no dihedral (Cl_beta 0)", "BASE")], by[("point mass", "BASE")]
    assert six["roll_error_per_beta"] < -0.3
    assert abs(point["roll_error_per_beta"]) < 0.2 and flat["roll_error_per_beta"] > six["roll_error_per_beta"] + 0.2
