"""The simulated aircraft: two fidelities behind one interface.

Both plants hold ``state`` (``PlantState`` fields, (N,) arrays) and ``outputs``, and offer
``accelerations(state, wind)`` and ``step(dt, wind, roll, pitch, yaw, throttle, active, heading_error)``
with the controller's attitude command (ZXY Euler angles) and throttle:
- ``point_mass``: forces on a point, the attitude following the command as a 2nd-order response;
- ``sixdof``: a rigid body with aerodynamic moments and surfaces, flown by an emulated PX4/ArduPlane
  attitude and rate loop (``attitude_loop``).
"""

from __future__ import annotations

# light on purpose: the CLI imports these to build its parser
PLANT_MODELS = ("point_mass", "sixdof")
YAW_MODES = ("coordinated", "heading_hold", "rudder_mix")   # how the 6-DOF's emulated autopilot flies yaw


def build_plant(model: str, cfg, aero, state, wind_at_start):
    """The plant ``model`` for N aircraft starting in ``state`` (the 6-DOF one trims its elevator
    and the autopilot's trim for ``wind_at_start``, the NED wind at each start)."""
    if model == "point_mass":
        from .point_mass import PointMassPlant
        return PointMassPlant(cfg, aero, state)
    if model == "sixdof":
        from .rigid_body import SixDofPlant
        return SixDofPlant(cfg, aero, state, wind_at_start)
    raise ValueError(f"unknown plant model {model!r}; expected one of {', '.join(PLANT_MODELS)}")
