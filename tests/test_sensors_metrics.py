"""Sensors (latency, noise, vane validity, IMU to NED) and the paper's protocol on synthetic runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.metrics import Metrics, ProtocolParams
from sitl.plant.config import SensorParams
from sitl.plant.point_mass import GRAVITY_MPS2, Outputs, PlantState
from sitl.sensors import Sensors


def _state(n, **kw):
    s = PlantState.zeros(n)
    for k, v in kw.items():
        setattr(s, k, np.full(n, float(v)))
    return s


def _outputs(n, airspeed=10.0, aoa=0.05, f=(0.0, 0.0, -GRAVITY_MPS2)):
    z = np.zeros(n)
    return Outputs(z, z, z, np.full(n, f[0]), np.full(n, f[1]), np.full(n, f[2]), np.full(n, airspeed),
                   np.full(n, aoa), z)


QUIET = SensorParams(mocap_position_noise_m=0.0, velocity_noise_mps=0.0, attitude_noise_rad=0.0,
                     imu_accel_noise_mps2=0.0, airspeed_noise_mps=0.0, aoa_noise_rad=0.0)


def test_each_group_is_delayed_by_its_latency():
    p = SensorParams(**{**QUIET.__dict__, "mocap_latency_s": 0.02, "imu_latency_s": 0.0, "air_data_latency_s": 0.01})
    sens = Sensors(p, 1, plant_rate_hz=500.0, gravity_mps2=GRAVITY_MPS2)
    for k in range(30):
        sens.record(_state(1, x=float(k), roll=0.001 * k), _outputs(1, airspeed=10.0 + k))
    inp = sens.read()
    assert inp.position_ned_m[0][0] == 29 - 10          # 20 ms at 500 Hz
    assert inp.airspeed_mps[0] == 10.0 + 29 - 5
    w, x, y, z = (c[0] for c in inp.attitude_q)
    assert 2 * math.atan2(x, w) == pytest.approx(0.029)


def test_history_before_the_first_sample_is_the_first_sample():
    sens = Sensors(SensorParams(**{**QUIET.__dict__, "mocap_latency_s": 0.1}), 1, 300.0, GRAVITY_MPS2)
    sens.record(_state(1, x=3.0), _outputs(1))
    assert sens.read().position_ned_m[0][0] == 3.0


def test_level_unaccelerated_flight_reads_zero_ned_acceleration():
    sens = Sensors(QUIET, 2, 300.0, GRAVITY_MPS2)
    pitch = 0.1       # specific force of a level, steady aircraft: -g along the NED vertical
    f = (GRAVITY_MPS2 * math.sin(pitch), 0.0, -GRAVITY_MPS2 * math.cos(pitch))
    sens.record(_state(2, pitch=pitch), _outputs(2, f=f))
    acc = sens.read().accel_ned_mps2
    assert np.allclose(acc, 0.0, atol=1e-12)


def test_vane_reports_nothing_below_its_minimum_airspeed_and_noise_is_seeded():
    p = SensorParams(aoa_noise_rad=math.radians(0.6))
    sens = Sensors(p, 4000, 300.0, GRAVITY_MPS2, seed=5)
    out = _outputs(4000, airspeed=10.0, aoa=0.1)
    out.airspeed_mps[:100] = 5.0
    sens.record(_state(4000), out)
    inp = sens.read()
    assert not inp.aoa_valid[:100].any() and np.isnan(inp.aoa_rad[:100]).all() and inp.aoa_valid[100:].all()
    assert np.std(inp.aoa_rad[100:]) == pytest.approx(math.radians(0.6), rel=0.05)
    again = Sensors(p, 4000, 300.0, GRAVITY_MPS2, seed=5)
    again.record(_state(4000), out)
    assert np.array_equal(again.read().aoa_rad[100:], inp.aoa_rad[100:])


# --- protocol --------------------------------------------------------------------------------

def _feed(metrics, positions, throttle, rate=100.0):
    """positions: function t -> (x, y, z) arrays."""
    steps = int(round(metrics_duration[0] * rate))
    for k in range(steps):
        t = k / rate
        x, y, z = positions(t)
        metrics.add(t, x, y, z, throttle(t), np.zeros_like(x), np.zeros_like(x, dtype=bool))
    return metrics.finish(metrics_duration[0])


metrics_duration = [60.0]


def test_window_std_matches_numpy_and_classifies_like_the_paper():
    refs = np.zeros((3, 4))
    amp = np.array([0.01, 0.08, 0.02, 0.9])   # converged, neither, converged-but-throttle, diverged

    def pos(t):
        return amp * np.sin(2 * math.pi * 0.7 * t), 0.5 * amp * np.cos(2 * math.pi * 0.3 * t), np.zeros(4)

    def thr(t):
        return np.array([0.01, 0.01, 0.2, 0.0])

    m = Metrics(ProtocolParams(), refs, 0.0, 60.0)
    res = _feed(m, pos, thr)
    t = np.arange(int(10 * 100), int(20 * 100)) / 100.0
    x, y, _ = pos(t[:, None])
    expected = np.sqrt(x.var(axis=0) + y.var(axis=0))
    assert np.allclose(res["window_std_m"][:, 0], expected, rtol=1e-9)
    assert res["window_std_m"].shape == (4, 5)
    assert list(res["converged"]) == [True, False, False, False]
    assert list(res["diverged"]) == [False, False, False, True]
    assert res["reason"][3] == "std" and res["diverged_at_s"][3] == pytest.approx(20.0)
    assert res["window_throttle"][2, 0] == pytest.approx(0.2)


def test_transient_is_dropped_and_offsets_are_in_tunnel_axes():
    refs = np.zeros((3, 1))

    def pos(t):   # wild before 10 s, then parked 0.1 m north, 0.2 m east, 0.3 m up
        if t < 10.0:
            return np.array([5.0 * math.sin(t)]), np.zeros(1), np.zeros(1)
        return np.array([0.1]), np.array([0.2]), np.array([-0.3])

    m = Metrics(ProtocolParams(), refs, math.radians(90.0), 60.0)   # jet from the east
    res = _feed(m, pos, lambda t: np.zeros(1))
    assert not res["diverged"][0] and res["converged"][0]
    assert res["offset_along_m"][0] == pytest.approx(0.2)     # along the axis = east
    assert res["offset_across_m"][0] == pytest.approx(-0.1)
    assert res["offset_up_m"][0] == pytest.approx(0.3)


def test_diverged_runs_stop_accumulating():
    m = Metrics(ProtocolParams(), np.zeros((3, 2)), 0.0, 60.0)
    m.diverge(12.0, np.array([True, False]), "left")
    res = _feed(m, lambda t: (np.full(2, 0.01), np.zeros(2), np.zeros(2)), lambda t: np.zeros(2))
    assert res["reason"][0] == "left" and res["diverged_at_s"][0] == 12.0
    assert np.isnan(res["window_std_m"][0]).all() and res["converged"][1]
