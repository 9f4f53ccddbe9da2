"""The circling class (sitl.circling): synthetic paths of known shape, and the online metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.circling import CirclingParams, analyse, classify
from sitl.metrics import Metrics, ProtocolParams

RATE_HZ = 10.0
T = np.arange(60.0, 100.0, 1.0 / RATE_HZ)        # the last 40 s of a 100 s run
W = 2.0 * math.pi / 8.3                           # an 8.3 s period (BASE circles at 11-15 s in the sweep)


def _paths(*pairs, noise_m=0.003, seed=0):
    rng = np.random.default_rng(seed)
    along = np.array([a for a, _ in pairs]) + noise_m * rng.standard_normal((len(pairs), T.size))
    up = np.array([u for _, u in pairs]) + noise_m * rng.standard_normal((len(pairs), T.size))
    return along, up


def test_a_limit_cycle_circles_and_a_hover_a_drift_a_decay_and_one_axis_alone_do_not():
    along, up = _paths(
        (0.3 * np.cos(W * T), 0.12 * np.cos(W * T - 1.2)),                         # limit cycle
        (np.zeros_like(T), np.zeros_like(T)),                                      # converged hover
        (0.002 * (T - 60.0) ** 2, -0.001 * (T - 60.0) ** 2),                       # slow drift out
        (0.4 * np.exp(-(T - 60.0) / 8.0) * np.cos(W * T), 0.2 * np.exp(-(T - 60.0) / 8.0) * np.sin(W * T)),
        (0.3 * np.cos(W * T), np.zeros_like(T)),                                   # along only: no overshoot up
        (0.1 * np.sign(np.cos(W * T)), 0.1 * np.sign(np.sin(W * T))),              # a relay's square cycle
        (0.02 * np.cos(W * T), 0.02 * np.sin(W * T)),                              # too small
    )
    osc = analyse(T, along, up, np.ones_like(along, dtype=bool))
    assert osc.circling.tolist() == [True, False, False, False, False, True, False]
    assert osc.period_s[0] == pytest.approx(8.3, rel=0.05) and osc.period_s[5] == pytest.approx(8.3, rel=0.05)
    assert osc.amplitude_along_m[0] == pytest.approx(0.3, rel=0.05)
    assert osc.amplitude_up_m[0] == pytest.approx(0.12, rel=0.05)
    # the fundamental's ellipse: area pi a b |sin(phase difference)|
    assert osc.area_m2[0] == pytest.approx(math.pi * 0.3 * 0.12 * math.sin(1.2), rel=0.05)
    assert osc.sustain_ratio[3] < 0.3 and osc.power_share[2] < 0.5
    assert osc.amplitude_up_m[4] < 0.2 * osc.amplitude_along_m[4]
    assert osc.shape[0] == "ellipse" and osc.shape[5] == "ellipse"


def test_a_diagonal_back_and_forth_circles_as_a_diagonal_and_an_open_path_as_an_ellipse():
    """The paper's second pattern (§II): forward and down, back and up, nearly in antiphase — a loop
    too thin to enclose much area, but a sustained overshoot in both axes."""
    along, up = _paths((0.3 * np.cos(W * T), -0.15 * np.cos(W * T - 0.02)),
                       (0.3 * np.cos(W * T), -0.15 * np.cos(W * T - 0.5)))
    osc = analyse(T, along, up, np.ones_like(along, dtype=bool))
    assert osc.circling.tolist() == [True, True]
    assert osc.shape.tolist() == ["diagonal", "ellipse"]
    assert -35.0 < osc.tilt_deg[0] < -20.0          # upwind and down: the major axis falls towards upwind


def test_orientation_and_sense_of_rotation():
    along, up = _paths(
        (0.4 * np.cos(W * T), 0.1 * np.sin(W * T)),     # wide: the indoor pattern; counterclockwise
        (0.1 * np.cos(W * T), 0.4 * np.sin(W * T)),     # tall: the outdoor pattern
        (0.4 * np.cos(W * T), -0.1 * np.sin(W * T)),    # wide, clockwise
    )
    osc = analyse(T, along, up, np.ones_like(along, dtype=bool))
    assert osc.circling.all()
    assert osc.orientation.tolist() == ["horizontal", "vertical", "horizontal"]
    assert osc.counterclockwise.tolist() == [True, True, False]
    assert abs(osc.tilt_deg[0]) < 5.0 and abs(abs(osc.tilt_deg[1]) - 90.0) < 5.0


def test_too_few_valid_samples_is_not_circling():
    along, up = _paths((0.3 * np.cos(W * T), 0.12 * np.sin(W * T)))
    valid = np.zeros_like(along, dtype=bool)
    valid[:, -60:] = True                       # 6 s: less than two periods
    osc = analyse(T, along, up, valid)
    assert not osc.circling[0] and math.isnan(osc.period_s[0])


def test_classes_keep_the_papers_verdict_first():
    along, up = _paths((0.3 * np.cos(W * T), 0.12 * np.sin(W * T)), (0.3 * np.cos(W * T), 0.12 * np.sin(W * T)),
                       (np.zeros_like(T), np.zeros_like(T)), (np.zeros_like(T), np.zeros_like(T)),
                       (0.05 * (T - 60.0), np.zeros_like(T)))
    osc = analyse(T, along, up, np.ones_like(along, dtype=bool))
    converged = np.array([False, False, True, False, False])
    diverged = np.array([True, False, False, False, False])
    last_std = np.array([0.3, 0.2, 0.001, 0.002, 0.3])
    assert classify(converged, diverged, last_std, osc, 0.04).tolist() == [
        "diverged", "circling", "converged", "steady_throttle", "unsettled"]


def _fly_metrics(paths, throttle, duration_s=100.0, rate_hz=100.0, freeze=None):
    """Feed the online metrics a scripted path per row (functions of t) at the controller rate."""
    n = len(paths)
    refs = np.zeros((3, n))
    m = Metrics(ProtocolParams(), refs, 0.0, duration_s)
    for k in range(int(duration_s * rate_hz)):
        t = k / rate_hz
        if freeze is not None:
            row, at = freeze
            if t >= at:
                m.diverge(t, np.arange(n) == row, "left")
        xs, zs = zip(*(p(t) for p in paths))
        m.add(t, np.array(xs), np.zeros(n), -np.array(zs), np.array([f(t) for f in throttle]), np.zeros(n),
              np.zeros(n, dtype=bool))
    return m.finish(duration_s)


def test_the_online_metrics_classify_a_circling_run_and_count_its_throttle_spikes():
    circle = lambda t: (0.3 * math.cos(W * t), 0.12 * math.sin(W * t))
    hover = lambda t: (0.0, 0.0)
    spiky = lambda t: 0.06 if math.cos(W * t) < -0.9 else 0.0       # one spike per period, at the rear
    steady = lambda t: 0.05
    growing = lambda t: (0.15 * math.exp(t / 10.0) * math.cos(W * t), 0.06 * math.exp(t / 10.0) * math.sin(W * t))
    out = _fly_metrics([circle, hover, hover, circle, growing], [spiky, steady, lambda t: 0.0, spiky, spiky],
                       freeze=(3, 70.0))
    assert out["run_class"].tolist() == ["circling", "steady_throttle", "converged", "diverged", "diverged"]
    # a circle that grows until the STD test ends it, within two of its periods after the transient
    assert out["reason"][4] == "std" and out["diverged_at_s"][4] <= 30.0 and bool(out["circled_before"][4])
    assert out["circle_period_s"][0] == pytest.approx(8.3, rel=0.05)
    assert out["circle_amplitude_along_m"][0] == pytest.approx(0.3, rel=0.05)
    assert out["throttle_spikes_per_min"][0] == pytest.approx(60.0 / 8.3, rel=0.15)
    assert out["throttle_spikes_per_min"][1] == pytest.approx(1.0 / 1.5, abs=0.01)   # one rise, then steady
    # integral over the 90 s after the transient
    assert out["throttle_integral_s"][1] == pytest.approx(0.05 * 90.0, rel=0.01)
    # the frozen row kept the path it flew before it diverged, and it was circling there
    assert bool(out["circled_before"][3]) and not out["circled_before"][0]


def test_base_circles_at_the_period_of_the_fields_along_wind_spring():
    """Closed loop on the circling scenario: where BASE circles, its period is the one the field's
    along-wind stiffness at zero throttle predicts, k = (g/|W|)(-de/dx) — the excess updraft e pushes
    the aircraft upwind while pitch holds the height — not a property of the controller alone."""
    from sitl.plant.trim import excess_updraft
    from sitl.scenario import load_scenario
    from sitl.sweep import load_sweep_params, resolve_settings, run_sweep
    from sitl.wind import steady_wind
    sc = load_scenario("circling")
    values = {**sc.sweep, "references": 24, "duration_s": 60.0, "presets": "BASE"}
    result = run_sweep(resolve_settings(load_sweep_params(values), [], values, fixed=sc.fixed)).settings[0]
    circling = result.metrics["run_class"] == "circling"
    assert circling.sum() >= 2
    s = result.setting
    field = steady_wind(s.wind_cfg)
    x, y, z = result.refs[:, circling]
    d = 0.1
    slope = (excess_updraft(s.plant, s.aero, field.components(0.0, x + d, y, z))
             - excess_updraft(s.plant, s.aero, field.components(0.0, x - d, y, z))) / (2 * d)
    wn, we, wd = field.components(0.0, x, y, z)
    stiffness = 9.80665 / np.sqrt(wn * wn + we * we + wd * wd) * -slope
    assert (stiffness > 0).all()
    predicted = 2.0 * math.pi / np.sqrt(stiffness)
    measured = result.metrics["circle_period_s"][circling]
    assert np.all((measured > 0.7 * predicted) & (measured < 1.5 * predicted)), (measured, predicted)
