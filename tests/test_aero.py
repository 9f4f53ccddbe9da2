"""The polar spline: smooth, analytic derivatives, kink bridged, plausible post-stall, scaling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saos_companion.config import load_aircraft_config
from saos_companion.control.aero import aero_model, load_polar, _read_polar_csv, BUNDLED_POLARS
from saos_companion.control.backend import NUMPY, SCALAR
from saos_companion.params import ConfigError

DEG = math.pi / 180


@pytest.fixture(scope="module")
def cfg():
    return load_aircraft_config("eclipson_c")


def test_derivatives_match_finite_differences(cfg):
    model = aero_model(cfg.aero)
    alpha = np.linspace(-1.4, 1.4, 2001)
    h = 1e-6
    for curve in (model.lift, model.drag):
        value, slope = curve(alpha, NUMPY)
        fd = (curve(alpha + h, NUMPY)[0] - curve(alpha - h, NUMPY)[0]) / (2 * h)
        np.testing.assert_allclose(slope, fd, atol=1e-5)


def test_curves_are_continuous_to_second_derivative(cfg):
    cl = load_polar(cfg.aero).cl
    b = cl.breaks[1:-1]
    assert np.all(np.diff(cl.breaks) > 0)
    eps = 1e-9
    left, dl = cl.evaluate(b - eps, NUMPY)
    right, dr = cl.evaluate(b + eps, NUMPY)
    assert np.abs(left - right).max() < 1e-7
    assert np.abs(dl - dr).max() < 1e-5


def test_fit_follows_the_table_outside_the_kink_and_bridges_it(cfg):
    polar = load_polar(cfg.aero)
    a, cl, cd = _read_polar_csv(BUNDLED_POLARS["naca1410"], "alpha_deg", "nf_CL_Re150k", "nf_CD_Re150k")
    attached = (a >= -7) & (a <= 9) & ~((a >= -2) & (a <= 1))
    fit_cl, _ = polar.cl.evaluate(np.radians(a[attached]), NUMPY)
    fit_cd, _ = polar.cd.evaluate(np.radians(a[attached]), NUMPY)
    assert np.abs(fit_cl - cl[attached]).max() < 0.04
    assert np.abs(fit_cd - cd[attached]).max() < 0.004
    # across the laminar-bubble kink the slope stays that of a smooth curve (no 0.2/deg jump)
    _, slope = polar.cl.evaluate(np.radians(np.linspace(-4, 3, 50)), NUMPY)
    assert slope.min() > 3.0 and slope.max() < 10.0
    assert np.all(np.diff(polar.cl.evaluate(np.radians(np.linspace(-5, 8, 60)), NUMPY)[0]) > 0)


def test_post_stall_is_plausible(cfg):
    polar = load_polar(cfg.aero)
    alpha = np.radians(np.arange(-90, 91, 1.0))
    cl, _ = polar.cl.evaluate(alpha, NUMPY)
    cd, _ = polar.cd.evaluate(alpha, NUMPY)
    stall = alpha[np.argmax(cl)]
    assert 8 * DEG < stall < 14 * DEG and 0.9 < cl.max() < 1.3
    assert cd.min() > 0.0 and cd[np.argmin(np.abs(alpha - 90 * DEG))] > 1.5
    assert abs(polar.cl.evaluate(45 * DEG, SCALAR)[0] - 1.98 * math.sin(math.radians(45)) * math.cos(math.radians(45))) < 0.15
    # held constant beyond +-90 deg, with zero slope
    value, slope = polar.cl.evaluate(2.0, SCALAR)
    assert slope == 0.0 and value == pytest.approx(polar.cl.evaluate(math.pi / 2, SCALAR)[0])


def test_scale_and_offset_apply_as_declared(cfg):
    model = aero_model(cfg.aero)
    polar = model.polar
    a = 0.1
    raw, draw = polar.cl.evaluate(a / cfg.aero.aoa_scale - cfg.aero.aoa_offset_rad, SCALAR)
    cl, dcl = model.lift(a, SCALAR)
    assert cl == pytest.approx(cfg.aero.cl_scale * raw + cfg.aero.cl_offset)
    assert dcl == pytest.approx(cfg.aero.cl_scale / cfg.aero.aoa_scale * draw)


def test_scalar_and_numpy_evaluation_agree(cfg):
    model = aero_model(cfg.aero)
    alpha = np.linspace(-2, 2, 301)
    batch = model.lift(alpha, NUMPY)
    for i, x in enumerate(alpha):
        one = model.lift(float(x), SCALAR)
        assert one[0] == pytest.approx(batch[0][i], abs=1e-14)
        assert one[1] == pytest.approx(batch[1][i], abs=1e-12)


def test_bad_polar_files_are_clear(tmp_path):
    bad = tmp_path / "polar.csv"
    bad.write_text("alpha_deg,cl\n0,0.1\n")
    with pytest.raises(ConfigError, match="no column 'nf_CL_Re150k'"):
        _read_polar_csv(bad, "alpha_deg", "nf_CL_Re150k", "nf_CD_Re150k")
    bad.write_text("a,cl,cd\n" + "\n".join(f"{i},x,0.1" for i in range(10)))
    with pytest.raises(ConfigError, match="not a number"):
        _read_polar_csv(bad, "a", "cl", "cd")


@pytest.mark.parametrize("name", ["eclipson_c", "seal_g1500"])
def test_lift_and_drag_carry_the_induced_drag_and_their_slopes_are_the_finite_differences(name):
    # the controller's step uses the combined call; its drag must carry the induced term the
    # bundled aircraft files declare, and its slopes must be the finite differences of its values
    model = aero_model(load_aircraft_config(name).aero)
    assert model.induced_drag_factor > 0
    alpha = np.linspace(-1.4, 1.4, 701)
    cl, dcl, cd, dcd = model.lift_and_drag(alpha, NUMPY)
    section_cd, _ = model.polar.cd.evaluate(alpha / model.aoa_scale - model.aoa_offset_rad, NUMPY)
    lift = model.lift(alpha, NUMPY)            # the lift curve alone, and the drag written out from the polar
    want_cd = model.cd_scale * section_cd + model.cd_offset + model.induced_drag_factor * lift[0] ** 2
    for got, want in zip((cl, dcl, cd), (*lift, want_cd)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    h = 1e-6
    up, down = model.lift_and_drag(alpha + h, NUMPY), model.lift_and_drag(alpha - h, NUMPY)
    np.testing.assert_allclose(dcd, (up[2] - down[2]) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(dcl, (up[0] - down[0]) / (2 * h), atol=1e-5)
    for i in (0, 350, 700):
        one = model.lift_and_drag(float(alpha[i]), SCALAR)
        assert one == pytest.approx((cl[i], dcl[i], cd[i], dcd[i]), abs=1e-12)
