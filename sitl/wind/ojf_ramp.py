"""Analytic wind of an open-jet tunnel blowing up a ramp (the TU Delft OJF set-up of the paper).

Closed form and vectorised (the facility: paper §V-A; the model: docs/sitl.md). In tunnel coordinates — s downstream
from the outlet plane, l across the jet, h up from the floor — the field is:

1. ramp flow, linearised thin-obstacle potential flow with a terrain-following height
   zeta = max(h - surface(s), 0) and c = U0 tan(theta) / pi:
     u = U0 + c/2 ln[((s-s_foot)^2 + zeta^2 + eps^2) / ((s-s_top)^2 + zeta^2 + eps^2)]
     w = c [atan2(zeta, s - s_top) - atan2(zeta, s - s_foot)]
   so w is U0 tan(theta) on the slope and falls off with height; u slows near the foot and
   speeds up over the top edge;
2. a separated wake behind the top edge, below a line rising at ``wake_slope``: u scaled by
   ``wake_speed_factor``, w = 0, and no-fly;
3. the jet envelope multiplying everything: S((b - |l|)/delta) S((h_top(s) - h)/delta) with
   S(q) = (1 + erf q)/2, shear layers growing as delta = delta0 + s/sigma (Goertler) and the jet top
   lifted by the ramp's deflection; the ramp's perturbation fades beyond its side edges;
4. optionally a 1/7-power boundary layer on the ramp.

Placement: the outlet's bottom-centre point sits at ``outlet_center_ned_m`` and the jet comes
from ``axis_heading_deg`` (0: from the north, the aircraft faces north). Rotating the axis away
from north is one of the realism knobs (docs/fidelity.md, "Realism knobs").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import erf

from saos_companion.control.backend import NUMPY
from saos_companion.params import param

clip = NUMPY.clip        # np.clip costs several times more per call (the batch calls it every step)

DEG = math.pi / 180.0


@dataclass(frozen=True)
class OjfRampParams:
    """Geometry and speed of the open jet and the ramp."""

    speed_mps: float = param(10.5, "jet speed U0 at the outlet", "m/s", min=0.0, min_exclusive=True, max=40.0)
    outlet_center_ned_m: tuple[float, float, float] = param(
        (2.5, 0.0, 0.0), "NED position of the outlet's bottom-centre point (floor level)", "m")
    axis_heading_rad: float = param(0.0, "direction the jet comes from (the aircraft faces it)", "rad",
                                    deg=True, min=-math.pi, max=math.pi)
    jet_width_m: float = param(2.85, "width of the outlet", "m", min=0.1, max=50.0)
    jet_height_m: float = param(2.85, "height of the outlet", "m", min=0.1, max=50.0)
    jet_bottom_m: float = param(0.0, "height of the outlet's lower edge above the floor", "m", min=0.0)
    ramp_foot_m: float = param(0.5, "downstream distance from the outlet to the ramp's foot", "m", min=0.0)
    ramp_length_m: float = param(2.4, "length of the ramp along its slope", "m", min=0.1, max=50.0)
    ramp_angle_rad: float = param(32.0 * DEG, "inclination of the ramp", "rad", deg=True,
                                  min=1.0 * DEG, max=60.0 * DEG)
    ramp_width_m: float = param(3.6, "width of the ramp across the jet", "m", min=0.1, max=50.0)
    ramp_edge_width_m: float = param(0.2, "width over which the ramp's flow fades beyond its side edges",
                                     "m", min=0.01)
    corner_regularisation_m: float = param(0.05, "eps: rounds the foot and top-edge singularities", "m",
                                           min=0.001, max=1.0)
    shear_layer_initial_m: float = param(0.04, "shear-layer thickness delta0 at the outlet", "m", min=0.001)
    shear_layer_spreading: float = param(13.5, "Goertler spreading parameter sigma (delta grows by s/sigma)",
                                         min=1.0, max=100.0)
    jet_top_deflection: float = param(0.7, "how much of the ramp height the jet's top edge rises by (kappa)",
                                      min=0.0, max=2.0)
    wake_speed_factor: float = param(0.3, "along-wind speed left in the wake behind the top edge", min=0.0,
                                     max=1.0)
    wake_slope: float = param(0.15, "rise of the wake boundary per metre behind the top edge", min=0.0, max=2.0)
    boundary_layer_m: float = param(0.0, "thickness of a 1/7-power boundary layer on the ramp (0: none)",
                                    "m", min=0.0, max=1.0)

    @property
    def ramp_run_m(self) -> float:
        return self.ramp_length_m * math.cos(self.ramp_angle_rad)

    @property
    def ramp_height_m(self) -> float:
        return self.ramp_length_m * math.sin(self.ramp_angle_rad)


class OjfRampWind:
    """The field of :class:`OjfRampParams`; steady (t is accepted and ignored)."""

    def __init__(self, params: OjfRampParams):
        self.p = params
        self.cos_axis = math.cos(params.axis_heading_rad)
        self.sin_axis = math.sin(params.axis_heading_rad)
        self.s_foot = params.ramp_foot_m
        self.s_top = params.ramp_foot_m + params.ramp_run_m
        self.h_ramp = params.ramp_height_m
        self.slope = math.tan(params.ramp_angle_rad)
        self.c = params.speed_mps * self.slope / math.pi

    # --- coordinates -------------------------------------------------------------------------

    def tunnel_coordinates(self, x, y, z):
        """(s downstream of the outlet, l across, h above the floor) of NED points."""
        ox, oy, oz = self.p.outlet_center_ned_m
        dx, dy = np.asarray(x) - ox, np.asarray(y) - oy
        s = -(dx * self.cos_axis + dy * self.sin_axis)   # the jet blows away from its heading
        lateral = -dx * self.sin_axis + dy * self.cos_axis
        h = oz - np.asarray(z)
        return s, lateral, h

    def surface_height(self, s):
        """Height of the ramp surface (0 before the foot, the top-edge height behind it)."""
        return clip((np.asarray(s) - self.s_foot) * self.slope, 0.0, self.h_ramp)

    def _wake(self, s, h):
        return (s > self.s_top) & (h < self.h_ramp + self.p.wake_slope * (s - self.s_top))

    def _envelope(self, s, lateral, h):
        p = self.p
        delta = p.shear_layer_initial_m + np.maximum(s, 0.0) / p.shear_layer_spreading
        rise = p.jet_top_deflection * self.h_ramp * clip((s - self.s_foot) / (self.s_top - self.s_foot), 0, 1)
        top = p.jet_bottom_m + p.jet_height_m + rise
        side = 0.5 * (1.0 + erf((0.5 * p.jet_width_m - np.abs(lateral)) / delta))
        upper = 0.5 * (1.0 + erf((top - h) / delta))
        upstream = s >= 0.0
        return np.where(upstream, side * upper, 0.0), top

    # --- the field ---------------------------------------------------------------------------

    def tunnel_components(self, s, lateral, h):
        """(u downstream, w up) in tunnel axes, and the jet envelope factor."""
        return self._tunnel_components(s, lateral, h, self.surface_height(s), self._wake(s, h),
                                       self._envelope(s, lateral, h)[0])

    def _tunnel_components(self, s, lateral, h, surface, wake, envelope):
        p = self.p
        zeta = np.maximum(h - surface, 0.0)
        eps2 = p.corner_regularisation_m ** 2
        z2 = zeta * zeta + eps2
        d_foot, d_top = s - self.s_foot, s - self.s_top
        du = 0.5 * self.c * np.log((d_foot * d_foot + z2) / (d_top * d_top + z2))
        w = self.c * (np.arctan2(zeta, d_top) - np.arctan2(zeta, d_foot))
        fade = 0.5 * (1.0 + erf((0.5 * p.ramp_width_m - np.abs(lateral)) / p.ramp_edge_width_m))
        u = p.speed_mps + fade * du
        w = fade * w
        if p.boundary_layer_m > 0.0:
            bl = np.minimum(zeta / p.boundary_layer_m, 1.0) ** (1.0 / 7.0)
            u, w = u * bl, w * bl
        u = np.where(wake, p.wake_speed_factor * u, u)
        w = np.where(wake, 0.0, w)
        return u * envelope, w * envelope, envelope

    def _ned(self, u, w):
        # downstream is -heading in NED; up is -z
        return -u * self.cos_axis, -u * self.sin_axis, -w

    def components(self, t, x, y, z):
        s, lateral, h = self.tunnel_coordinates(x, y, z)
        u, w, _ = self.tunnel_components(s, lateral, h)
        return self._ned(u, w)

    def inside(self, x, y, z):
        return self.inside_and_components(0.0, x, y, z, want_components=False)[0]

    def inside_and_components(self, t, x, y, z, want_components: bool = True):
        """``inside`` and ``components`` at the same points, the geometry they share computed once
        (the batch asks for both at every controller tick)."""
        s, lateral, h = self.tunnel_coordinates(x, y, z)
        envelope, _ = self._envelope(s, lateral, h)
        surface = self.surface_height(s)
        wake = self._wake(s, h)
        inside = (envelope >= 0.5) & (h > surface) & ~wake
        if not want_components:
            return inside, None
        u, w, _ = self._tunnel_components(s, lateral, h, surface, wake, envelope)
        return inside, self._ned(u, w)
