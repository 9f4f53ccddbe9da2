"""The INDI outer loop: batch = scalar, presets, research options, limits, bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from saos_companion.config import load_aircraft_config
from saos_companion.control.backend import SCALAR
from saos_companion.control.effectiveness import effectiveness
from saos_companion.control.frames import quat_from_zxy
from saos_companion.control.indi import (MODE_FULL, MODE_REDUCED_XY, MODE_REDUCED_YZ, ControllerInput,
                                         Reference, SaosController)
from saos_companion.control.presets import FLYABLE_PRESETS, PAPER_PRESETS, PRESETS

CFG = load_aircraft_config("eclipson_c")


def with_research(**changes):
    c = CFG.controller
    return dataclasses.replace(CFG, controller=dataclasses.replace(
        c, research=dataclasses.replace(c.research, **changes)))


def random_inputs(rng, n, steps):
    """Smoothly varying hover-like measurements for n aircraft (arrays of shape (steps, n))."""
    t = np.arange(steps)[:, None] / 100.0
    ph = rng.uniform(0, 2 * np.pi, (8, n))
    amp = rng.uniform(0.2, 1.0, (8, n))
    wave = lambda i, s: s * amp[i] * np.sin(2 * np.pi * 0.3 * t + ph[i])
    pos = [wave(0, 0.5), wave(1, 0.3), -2.0 + wave(2, 0.4)]
    vel = [wave(3, 0.4), wave(4, 0.2), wave(5, 0.3)]
    acc = [wave(6, 1.0), wave(7, 0.5), wave(2, 1.5)]
    phi, theta = wave(1, 0.1), 0.05 + wave(3, 0.1)
    q = quat_from_zxy(phi, theta, wave(5, 0.05))
    airspeed = 9.0 + wave(0, 3.0)
    aoa = 0.12 + wave(4, 0.12)
    return pos, vel, acc, q, airspeed, aoa


def make_input(data, k, row=None):
    pos, vel, acc, q, airspeed, aoa = data
    pick = (lambda a: float(a[k, row])) if row is not None else (lambda a: a[k])
    return ControllerInput([pick(a) for a in pos], [pick(a) for a in vel], [pick(a) for a in acc],
                           [pick(a) for a in q], pick(airspeed), pick(aoa),
                           True if row is not None else np.ones(airspeed.shape[1], bool))


def test_batch_and_one_aircraft_give_the_same_results():
    rng = np.random.default_rng(11)
    n, steps = 24, 150
    data = random_inputs(rng, n, steps)
    presets = [PAPER_PRESETS[i % 6] for i in range(n)]
    axes = ["yz" if i % 12 < 6 else "xy" for i in range(n)]
    batch = SaosController(CFG, batch_size=n)
    for i, name in enumerate(presets):
        batch.set_preset(name, rows=[i])
    batch.set_reduced_axes(axes)
    singles = []
    for i in range(n):
        c = SaosController(CFG, preset=presets[i])
        c.set_reduced_axes(axes[i])
        singles.append(c)
    ref_b = Reference([np.zeros(n), np.zeros(n), np.full(n, -2.0)], np.zeros(n))
    ref_1 = Reference([0.0, 0.0, -2.0], 0.0)
    modes = set()
    for k in range(steps):
        out_b = batch.step(make_input(data, k), ref_b)
        for i, c in enumerate(singles):
            out_1 = c.step(make_input(data, k, i), ref_1)
            assert out_1.record.mode == out_b.record.mode[i]
            # Same code, different libm: math.sin and np.sin may differ in the last bit, and the
            # allocation's normal equations (gamma^2 = 1e6) amplify that to ~1e-10 rad.
            np.testing.assert_allclose([out_1.roll_rad, out_1.pitch_rad, out_1.throttle, *out_1.q],
                                       [out_b.roll_rad[i], out_b.pitch_rad[i], out_b.throttle[i],
                                        *[qq[i] for qq in out_b.q]], rtol=0, atol=1e-8)
            modes.add(out_1.record.mode)
    assert modes == {MODE_FULL, MODE_REDUCED_YZ, MODE_REDUCED_XY}, "the sequence must exercise every mode"


def test_presets_are_the_papers_list():
    keys = ("aoa_limit", "drag_term", "aoa_effectiveness", "switching")
    table = {name: tuple(getattr(PRESETS[name], k) for k in keys) for name in PAPER_PRESETS}
    assert table == {"BASE": (False, False, False, False), "AOS-A": (True, False, False, False),
                     "AOS-D": (False, True, False, False), "AOS-E": (False, False, True, False),
                     "AOS-SW": (False, False, False, True), "AOS-E-SW": (True, True, True, True)}
    assert all(not PRESETS[n].reduced_axes and not PRESETS[n].height_float for n in PAPER_PRESETS)
    assert PRESETS["SAOS"] == PRESETS["AOS-E-SW"]
    # the successor: SAOS's four modifications, the xy variant of its own, the bounded height float
    f = PRESETS["SAOS-F"]
    assert tuple(getattr(f, k) for k in keys) == (True, True, True, True)
    assert (f.reduced_axes, f.height_float) == ("xy", True)
    assert FLYABLE_PRESETS == (*PAPER_PRESETS, "SAOS-F")


def hover_input(accel_down=-0.8, airspeed=10.0, aoa=0.12, theta=0.03, psi=0.0, x=0.2):
    q = quat_from_zxy(0.01, theta, psi, SCALAR)
    return ControllerInput((x, -0.1, -2.1), (0.1, 0.05, 0.0), (0.3, 0.0, accel_down), q, airspeed, aoa, True)


def settled_step(cfg, inp, preset="SAOS", ref=None, steps=50, throttle=0.0):
    c = SaosController(cfg, preset=preset)
    c.reset(inp, throttle=throttle)
    ref = ref or Reference((0.0, 0.0, -2.0), 0.0)
    for _ in range(steps):
        out = c.step(inp, ref)
    return out


def test_heading_frame_rotates_the_allocation_rows_only():
    inp = hover_input(psi=0.4)
    ned = settled_step(CFG, inp).record
    head = settled_step(with_research(allocation_frame="heading"), inp).record
    c, s = math.cos(0.4), math.sin(0.4)
    G = np.array(ned.G)
    Rt = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(np.array(head.G), Rt @ G, atol=1e-12)
    np.testing.assert_allclose(head.v_mps2, Rt @ np.array(ned.v_mps2), atol=1e-12)
    # facing north, the two frames are the same
    a = settled_step(CFG, hover_input(psi=0.0))
    b = settled_step(with_research(allocation_frame="heading"), hover_input(psi=0.0))
    assert (a.roll_rad, a.pitch_rad, a.throttle) == pytest.approx((b.roll_rad, b.pitch_rad, b.throttle), abs=1e-12)


def test_anchor_thrust_bounds_are_in_motor_units():
    inp = hover_input(accel_down=0.5)
    clean = settled_step(CFG, inp, throttle=0.2).record
    anchor = settled_step(with_research(anchor_thrust_bounds=True), inp, throttle=0.2).record
    thr = anchor.thrust_filt_mps2 / CFG.airframe.thrust_max_specific_mps2
    assert anchor.du_lo[2] == pytest.approx(-thr * 9600) and anchor.du_hi[2] == pytest.approx((1 - thr) * 9600)
    assert clean.du_lo[2] == pytest.approx(-clean.thrust_filt_mps2)
    np.testing.assert_allclose(anchor.du_lo[:2], clean.du_lo[:2], atol=1e-6)
    np.testing.assert_allclose(anchor.du_hi[:2], clean.du_hi[:2], atol=1e-6)
    one = settled_step(with_research(anchor_thrust_bounds=True), inp, throttle=0.2, steps=1).record
    ref = settled_step(CFG, inp, throttle=0.2, steps=1).record
    assert one.G == ref.G and one.du_lo[:2] == ref.du_lo[:2]   # first step: same state, same G


def test_anchor_active_set_only_changes_the_solver():
    inp = hover_input(accel_down=-3.0, aoa=0.26)     # beyond the AoA limit: a bound binds
    clean = SaosController(CFG)
    anchor = SaosController(with_research(anchor_active_set=True))
    for c in (clean, anchor):
        c.reset(inp)
    ref = Reference((0.0, 0.0, -2.0), 0.0)
    differs = False
    for _ in range(30):
        a, b = clean.step(inp, ref).record, anchor.step(inp, ref).record
        for i in range(3):
            assert b.du_lo[i] - 1.0 - 1e-9 <= b.du_full[i] <= b.du_hi[i] + 1.0 + 1e-9
            assert a.du_lo[i] - 1e-12 <= a.du_full[i] <= a.du_hi[i] + 1e-12
        differs |= any(abs(x - y) > 1e-6 for x, y in zip(a.du_full, b.du_full))
    assert differs


def test_anchor_thrust_from_pitch_changes_only_the_thrust_in_G():
    inp = hover_input()
    clean = settled_step(CFG, inp, throttle=0.3).record
    anchor = settled_step(with_research(anchor_thrust_from_pitch=True), inp, throttle=0.3).record
    assert anchor.thrust_in_g_mps2 == pytest.approx(9.81 * math.sin(anchor.pitch_filt_rad))
    assert clean.thrust_in_g_mps2 == pytest.approx(clean.thrust_filt_mps2)
    expect = effectiveness(anchor.roll_filt_rad, anchor.pitch_filt_rad, 0.0, anchor.thrust_in_g_mps2,
                           anchor.lift_mps2, anchor.lift_slope_mps2, anchor.drag_slope_mps2, SCALAR)
    np.testing.assert_allclose(np.array(anchor.G), np.array(expect), atol=1e-12)
    first = settled_step(with_research(anchor_thrust_from_pitch=True), inp, throttle=0.3, steps=1).record
    ref = settled_step(CFG, inp, throttle=0.3, steps=1).record
    assert first.du_lo == ref.du_lo and first.lift_mps2 == ref.lift_mps2


@pytest.mark.parametrize("preset", ["BASE", "SAOS"])
def test_anchor_unit_mass_scales_the_aerodynamic_terms_by_the_mass(preset):
    inp = hover_input()
    clean = settled_step(CFG, inp, preset, steps=1).record
    anchor = settled_step(with_research(anchor_unit_mass=True), inp, preset, steps=1).record
    m = CFG.airframe.mass_kg
    assert anchor.lift_slope_mps2 == pytest.approx(clean.lift_slope_mps2 * m)
    if preset == "SAOS":
        assert anchor.lift_mps2 == pytest.approx(clean.lift_mps2 * m)
        assert anchor.drag_slope_mps2 == pytest.approx(clean.drag_slope_mps2 * m)
    else:   # the pitch model's lift is -g cos(theta), with no mass in it
        assert anchor.lift_mps2 == clean.lift_mps2


def test_aoa_pitch_limit_binds_in_the_allocation():
    inp = hover_input(accel_down=2.0, aoa=0.24)  # sinking hard, near the critical AoA of 0.25
    out = settled_step(CFG, inp, "AOS-A")
    rec = out.record
    assert rec.aoa_limit_active
    assert rec.du_hi[1] == pytest.approx(CFG.controller.critical_aoa_rad - 0.24, abs=1e-3)
    assert rec.du[1] <= rec.du_hi[1] + 1e-12
    base = settled_step(CFG, inp, "BASE").record
    assert not base.aoa_limit_active and base.du_hi[1] > rec.du_hi[1]


def test_below_the_vane_airspeed_pitch_stands_in_for_aoa():
    out = settled_step(CFG, hover_input(airspeed=5.0, aoa=0.3), "SAOS").record
    assert out.airspeed_used_mps == CFG.controller.vane_min_airspeed_mps
    assert out.aoa_used_rad == pytest.approx(out.pitch_filt_rad)
    assert not out.aoa_limit_active


def test_non_finite_input_gives_no_output_and_leaves_the_state_alone():
    good = hover_input()
    ref = Reference((0.0, 0.0, -2.0), 0.0)
    a, b = SaosController(CFG), SaosController(CFG)
    for c in (a, b):
        c.reset(good)
    for field in ("airspeed_mps", "position_ned_m", "accel_ned_mps2", "attitude_q", "velocity_ned_mps"):
        bad = dataclasses.replace(good)
        value = getattr(good, field)
        setattr(bad, field, float("nan") if not isinstance(value, tuple) else (value[0], float("inf"), *value[2:]))
        out = b.step(bad, ref)
        assert not out.valid
    out = b.step(dataclasses.replace(good, attitude_q=(0.5, 0.0, 0.0, 0.0)), ref)   # not a unit quaternion
    assert not out.valid
    a_out, b_out = a.step(good, ref), b.step(good, ref)
    assert b_out.valid
    assert (a_out.roll_rad, a_out.pitch_rad, a_out.throttle) == (b_out.roll_rad, b_out.pitch_rad, b_out.throttle)


def test_invalid_vane_reading_uses_pitch_without_invalidating_the_step():
    inp = dataclasses.replace(hover_input(), aoa_rad=float("nan"), aoa_valid=False)
    out = settled_step(CFG, inp, "SAOS")
    assert out.valid and out.record.aoa_used_rad == pytest.approx(out.record.pitch_filt_rad)


@pytest.mark.parametrize("vane", ["lost", "too slow"])
def test_without_a_usable_vane_an_aoa_preset_uses_the_pitch_models_lift(vane):
    """Regression: the polar evaluated at the pitch angle predicted downward lift at a hover (pitch is
    below the AoA by the updraft's flow angle), flipped the roll effectiveness and rolled the SITL over
    when the AoA stream stopped. Without a vane the lift terms must be BASE's, whatever the preset."""
    inp = (dataclasses.replace(hover_input(), aoa_rad=float("nan"), aoa_valid=False) if vane == "lost"
           else hover_input(airspeed=5.0, aoa=0.12))
    base = settled_step(CFG, inp, "BASE").record
    for preset in ("AOS-E", "SAOS"):
        rec = settled_step(CFG, inp, preset).record
        assert float(rec.lift_mps2) == pytest.approx(float(base.lift_mps2))
        assert float(rec.lift_slope_mps2) == pytest.approx(float(base.lift_slope_mps2))
        g = CFG.controller.gravity_mps2
        assert float(rec.lift_mps2) == pytest.approx(-g * math.cos(float(rec.pitch_filt_rad)))
    with_vane = settled_step(CFG, hover_input(), "SAOS").record       # with a reading: the polar's lift
    assert float(with_vane.lift_mps2) != pytest.approx(float(settled_step(CFG, hover_input(), "BASE").record
                                                            .lift_mps2))


def test_hysteresis_is_off_by_default_and_holds_when_configured():
    strong, weak = hover_input(accel_down=-1.5), hover_input(accel_down=1.5, x=-1.0)
    sw = CFG.controller.switching
    held = dataclasses.replace(CFG, controller=dataclasses.replace(
        CFG.controller, switching=dataclasses.replace(sw, min_hold_s=0.5)))
    ref = Reference((0.0, 0.0, -2.0), 0.0)
    runs = {}
    for name, cfg in (("default", CFG), ("held", held)):
        c = SaosController(cfg)
        c.reset(strong)
        first = [c.step(strong, ref).record for _ in range(20)]     # 0.2 s with thrust pinned
        after = [c.step(weak, ref).record for _ in range(60)]
        runs[name] = (first, after)
    for rec in runs["default"][0] + runs["default"][1]:
        assert (rec.mode == MODE_REDUCED_YZ) == bool(rec.thrust_pinned)   # no hysteresis
    first, after = runs["held"]
    entered = next(i for i, r in enumerate(first) if r.mode == MODE_REDUCED_YZ)
    hold_steps = int(round(0.5 * CFG.controller.rate_hz))
    modes = [r.mode for r in first + after]
    assert not after[0].thrust_pinned
    assert all(m == MODE_REDUCED_YZ for m in modes[entered:entered + hold_steps])
    assert modes[entered + hold_steps + 1] == MODE_FULL


def test_preset_changes_in_flight_for_selected_rows():
    c = SaosController(CFG, batch_size=4, preset="BASE")
    c.set_preset("SAOS", rows=[1, 3])
    assert c.flags["switching"].tolist() == [False, True, False, True]
    c.set_preset("AOS-D")
    assert c.flags["drag_term"].all() and not c.flags["switching"].any()
    with pytest.raises(ValueError, match="unknown preset"):
        c.set_preset("FAST")


def test_a_controller_started_on_invalid_input_recovers_on_the_first_valid_step():
    good = hover_input()
    bad = dataclasses.replace(good, airspeed_mps=float("nan"))
    ref = Reference((0.0, 0.0, -2.0), 0.0)
    c = SaosController(CFG)
    assert not c.step(bad, ref).valid
    fresh = SaosController(CFG)
    a, b = c.step(good, ref), fresh.step(good, ref)
    assert a.valid and (a.roll_rad, a.pitch_rad, a.throttle) == (b.roll_rad, b.pitch_rad, b.throttle)
    batch = SaosController(CFG, batch_size=2)
    nan2 = np.array([np.nan, 10.0])
    arr = lambda v: np.array([v, v])
    mk = lambda speed: ControllerInput([arr(x) for x in good.position_ned_m], [arr(x) for x in good.velocity_ned_mps],
                                       [arr(x) for x in good.accel_ned_mps2], [arr(x) for x in good.attitude_q],
                                       speed, arr(good.aoa_rad), np.array([True, True]))
    ref2 = Reference([arr(0.0), arr(0.0), arr(-2.0)], arr(0.0))
    assert batch.step(mk(nan2), ref2).valid.tolist() == [False, True]
    out = batch.step(mk(arr(10.0)), ref2)
    assert out.valid.all() and out.pitch_rad[0] == pytest.approx(b.pitch_rad, abs=1e-9)


def test_per_row_gains_in_a_batch_equal_one_aircraft_configured_with_them():
    rng = np.random.default_rng(5)
    n, steps = 4, 80
    data = random_inputs(rng, n, steps)
    gains = [((2.0, 1.0, 0.5), (3.2, 1.8, 1.2)), ((0.5, 1.0, 2.0), (1.2, 1.5, 1.2)), (None, None),
             ((1.0, 0.3, 1.0), None)]
    batch = SaosController(CFG, batch_size=n, preset="BASE")
    for i, (kp, kv) in enumerate(gains):
        batch.set_gains(kp, kv, rows=[i])
    ref = Reference((0.0, 0.0, -2.0), 0.0)
    refs = Reference((np.zeros(n), np.zeros(n), np.full(n, -2.0)), np.zeros(n))
    singles = []
    for kp, kv in gains:
        c = CFG.controller
        cfg = dataclasses.replace(CFG, controller=dataclasses.replace(
            c, position_gain_per_s=kp or c.position_gain_per_s, speed_gain_per_s=kv or c.speed_gain_per_s))
        singles.append(SaosController(cfg, preset="BASE"))
    for k in range(steps):
        out = batch.step(make_input(data, k), refs)
        for i, single in enumerate(singles):
            one = single.step(make_input(data, k, i), ref)
            assert out.pitch_rad[i] == pytest.approx(one.pitch_rad, abs=1e-12)
            assert out.throttle[i] == pytest.approx(one.throttle, abs=1e-12)
    with pytest.raises(ValueError):
        batch.set_gains((1.0, 1.0))


def _reduced_state(z):
    """A hover with the thrust pinned at zero (strong updraft: the height loop asks for a descent)."""
    return hover_input(accel_down=-2.0, aoa=0.12, x=0.3), Reference((0.0, 0.0, z), 0.0)


@pytest.mark.parametrize("height_error", [0.05, 0.40])
def test_saos_f_floats_the_height_within_its_band_and_weighs_it_back_beyond(height_error):
    """SAOS-F in its reduced allocation: within the float band it is SAOS (xy), step for step; far
    beyond it the height row carries its full float weight — the allocation then is the bounded
    least-squares solution over x, y, z with thrust held at zero (checked with scipy)."""
    from scipy.optimize import lsq_linear
    inp, ref = _reduced_state(-2.1 - height_error)      # the aircraft flies at -2.1 m (NED)
    f = SaosController(CFG, preset="SAOS-F")
    xy = SaosController(CFG, preset="SAOS")
    xy.set_reduced_axes("xy")
    for c in (f, xy):
        c.reset(inp)
    for _ in range(40):
        a, b = f.step(inp, ref), xy.step(inp, ref)
    ra, rb = a.record, b.record
    assert ra.mode == MODE_REDUCED_XY and rb.mode == MODE_REDUCED_XY
    if height_error < CFG.controller.switching.height_float_m:
        assert ra.du[:2] == pytest.approx(rb.du[:2], abs=1e-12)
        return
    w = CFG.controller.wls
    G = np.array(ra.G, dtype=float)
    thrust_zero = -ra.thrust_filt_mps2
    v = np.array(ra.v_mps2, dtype=float) - G[:, 2] * thrust_zero
    wv = np.array([w.reduced_wv[0], w.reduced_wv[1], w.reduced_wv[0] * CFG.controller.switching.height_float_weight])
    pref = np.array([-ra.roll_filt_rad, -ra.pitch_filt_rad])
    A = np.vstack([w.gamma * np.diag(wv) @ G[:, :2], np.diag(w.reduced_wu)])
    rhs = np.concatenate([w.gamma * wv * v, np.asarray(w.reduced_wu) * pref])
    sol = lsq_linear(A, rhs, bounds=(np.array(ra.du_lo[:2], float), np.array(ra.du_hi[:2], float)),
                     method="bvls", tol=1e-15, lsmr_tol=None)
    assert ra.du[:2] == pytest.approx(sol.x, abs=1e-9)
    assert abs(ra.du[1] - rb.du[1]) > 1e-4          # and it is not the xy solution any more


def test_saos_f_keeps_its_own_variant_and_hands_back_the_configured_one():
    batch = SaosController(CFG, batch_size=3, preset="SAOS")
    batch.set_reduced_axes("yz")
    batch.set_preset("SAOS-F", rows=[1])
    inp = ControllerInput([np.full(3, v) for v in (0.3, -0.1, -2.1)], [np.full(3, v) for v in (0.1, 0.05, 0.0)],
                          [np.full(3, v) for v in (0.3, 0.0, -2.0)], [np.full(3, c) for c in quat_from_zxy(0.01, 0.03, 0.0)],
                          np.full(3, 10.0), np.full(3, 0.12), np.ones(3, bool))
    ref = Reference((np.zeros(3), np.zeros(3), np.full(3, -2.2)), np.zeros(3))
    batch.reset(inp)
    for _ in range(20):
        out = batch.step(inp, ref)
    assert out.record.mode.tolist() == [MODE_REDUCED_YZ, MODE_REDUCED_XY, MODE_REDUCED_YZ]
    batch.set_preset("SAOS", rows=[1])
    out = batch.step(inp, ref)
    assert out.record.mode.tolist() == [MODE_REDUCED_YZ] * 3
