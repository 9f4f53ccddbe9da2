"""The controller's bundled lift/drag models are the simulated wings they fly in the SITL."""

from __future__ import annotations

import numpy as np
import pytest

from saos_companion.config import load_aircraft_config
from saos_companion.control.aero import aero_model
from saos_companion.control.backend import NUMPY
from sitl.plant.aero import plant_aero
from sitl.plant.config import load_plant_config


@pytest.mark.parametrize("name", ["eclipson_c", "seal_g1500"])
def test_the_bundled_controller_polar_is_the_plants_wing(name):
    model = aero_model(load_aircraft_config(name).aero)
    wing = plant_aero(load_plant_config(name), name)
    alpha = np.radians(np.arange(-8.0, 16.01, 0.25))
    cl_model, dcl_model = model.lift(alpha, NUMPY)
    _, dcd_model = model.drag(alpha, NUMPY)
    cl_wing, _, dcl_wing = wing.coefficients_and_lift_slope(alpha)
    # the plant's drag slope by central differences of its CD (section + induced + parasite)
    h = 1e-5
    dcd_wing = (wing.coefficients(alpha + h)[1] - wing.coefficients(alpha - h)[1]) / (2 * h)
    assert np.max(np.abs(cl_model - cl_wing)) < 0.01
    assert np.max(np.abs(dcl_model - dcl_wing)) < 0.1
    assert np.max(np.abs(dcd_model - dcd_wing)) < 0.02
    # and the stall is the wing's: the model's lift peaks within half a degree of the plant's
    fine = np.radians(np.arange(0.0, 25.0, 0.05))
    assert abs(np.degrees(fine[np.argmax(model.lift(fine, NUMPY)[0])]) - np.degrees(wing.alpha_stall_rad)) < 0.5


@pytest.mark.parametrize("name", ["eclipson_c", "seal_g1500"])
def test_the_aoa_limit_sits_below_the_simulated_stall_by_the_vanes_largest_error(name):
    """The paper sets the AoA limit from the stall angle measured on the aircraft; the bundled files
    take the simulated wing's, less the vane's maximum error (2.1 deg, paper §III-A)."""
    import math
    c = load_aircraft_config(name).controller
    stall = plant_aero(load_plant_config(name), name).alpha_stall_rad
    assert math.degrees(stall - c.critical_aoa_rad) == pytest.approx(2.0, abs=0.15)
    assert c.aoa_model_max_rad > stall       # the model is not clamped below the stall
