"""The live view's scene geometry from the simulated field (``saos sitl scene``, ``saos sitl --live``,
``saos demo --live``): the ramp, the jet's edges, the zero-throttle soaring region and wind arrows.

The soaring region is the feasibility map's band (``feasibility.compute_map``: |excess updraft at zero
throttle| within ``band_mps``) on vertical slices along the jet axis at a few lateral offsets, each slice's
feasible cells merged into strips along the axis; the wind arrows sample the field on a coarse grid on
three of those slices. A CFD grid field has no ramp geometry: its scene is the grid's outline, the
middle slice's region and the arrows.
"""

from __future__ import annotations

import math

import numpy as np

from saos_companion.live.scene import SceneGeometry

from .feasibility import DEFAULT_BAND_MPS, compute_map, slice_for

LATERAL_SLICES_M = (-1.0, -0.5, 0.0, 0.5, 1.0)
ARROW_SLICES_M = (-1.0, 0.0, 1.0)
ARROW_SPACING_M = 0.5


def _slice_point(line_point, heading: float, along: float, height: float) -> tuple[float, float, float]:
    """NED point of (along, height) on the vertical slice through ``line_point`` (``compute_map``'s mapping)."""
    c, s = math.cos(heading), math.sin(heading)
    px, py, pz = line_point
    shift = along - (px * c + py * s)
    return px + shift * c, py + shift * s, pz - height


def _shifted(line_point, heading: float, lateral_m: float) -> tuple[float, float, float]:
    """``line_point`` moved across the jet axis (positive: to the right facing upwind, east for a north jet)."""
    return (line_point[0] - lateral_m * math.sin(heading), line_point[1] + lateral_m * math.cos(heading),
            line_point[2])


def region_quads(fmap, line_point, heading: float) -> list[tuple]:
    """The feasible cells of one slice, merged along the axis into one quad per run of a row."""
    f = fmap.feasible
    a, h = fmap.along_m, fmap.height_m
    da, dh = abs(a[1] - a[0]) / 2, abs(h[1] - h[0]) / 2
    quads = []
    for i in range(f.shape[0]):
        cols = np.flatnonzero(f[i])
        if not cols.size:
            continue
        breaks = np.flatnonzero(np.diff(cols) > 1)
        for j0, j1 in zip(np.r_[cols[0], cols[breaks + 1]], np.r_[cols[breaks], cols[-1]]):
            lo, hi = a[j0] - da, a[j1] + da
            quads.append(tuple(_slice_point(line_point, heading, float(al), float(ht)) for al, ht in
                               ((lo, h[i] - dh), (hi, h[i] - dh), (hi, h[i] + dh), (lo, h[i] + dh))))
    return quads


def wind_arrows(field_, line_point, heading: float, along: tuple[float, float], height: tuple[float, float]
                ) -> list[tuple]:
    a = np.arange(math.ceil(along[0] / ARROW_SPACING_M) * ARROW_SPACING_M, along[1] + 1e-9, ARROW_SPACING_M)
    h = np.arange(max(height[0], 0.25), height[1] + 1e-9, ARROW_SPACING_M)
    pts = np.array([_slice_point(line_point, heading, al, ht) for ht in h for al in a]).reshape(-1, 3)
    if not len(pts):
        return []
    x, y, z = pts.T
    inside = np.asarray(field_.inside(x, y, z), dtype=bool)
    wn, we, wd = (np.broadcast_to(np.asarray(c, dtype=float), x.shape) for c in field_.components(0.0, x, y, z))
    return [((float(x[k]), float(y[k]), float(z[k])), (float(wn[k]), float(we[k]), float(wd[k])))
            for k in np.flatnonzero(inside)]


def ramp_geometry(p) -> tuple[list[tuple], list[tuple]]:
    """(surfaces, outlines) of the analytic tunnel (``wind.ojf_ramp``): the slope and its top, the outlet
    and the jet's edges downstream to the end of the ramp."""
    heading = p.axis_heading_rad
    ox, oy, oz = p.outlet_center_ned_m
    c, s = math.cos(heading), math.sin(heading)

    def ned(down: float, across: float, up: float) -> tuple[float, float, float]:
        # tunnel axes (downstream of the outlet, across, up from the floor) to NED; the jet blows away
        # from its heading
        return ox - down * c - across * s, oy - down * s + across * c, oz - up

    s_foot, s_top, top = p.ramp_foot_m, p.ramp_foot_m + p.ramp_run_m, p.ramp_height_m
    w = p.ramp_width_m / 2
    slope = (ned(s_foot, -w, 0), ned(s_foot, w, 0), ned(s_top, w, top), ned(s_top, -w, top))
    back = s_top + 0.5
    surfaces = [slope, (ned(s_top, -w, top), ned(s_top, w, top), ned(back, w, top), ned(back, -w, top))]
    b, jw, jh = p.jet_bottom_m, p.jet_width_m / 2, p.jet_height_m
    outlet = [ned(0, -jw, b), ned(0, jw, b), ned(0, jw, b + jh), ned(0, -jw, b + jh), ned(0, -jw, b)]
    edges = [[ned(0, l, hh), ned(back, l, hh)] for l in (-jw, jw) for hh in (b, b + jh)]
    return surfaces, [outlet, *edges]


def scene_geometry(plant, aero, wind_cfg, field_, aircraft: str, wind_name: str, resolution_m: float = 0.05,
                   band_mps: float = DEFAULT_BAND_MPS, plant_model: str = "point_mass") -> SceneGeometry:
    cut = slice_for(wind_cfg, field_)
    heading, point = cut["axis_heading_rad"], cut["line_point_ned"]
    if wind_cfg.type == "ojf_ramp":
        surfaces, outlines = ramp_geometry(wind_cfg.ojf_ramp)
        lateral = LATERAL_SLICES_M
    else:
        xs, ys, zs = field_.grid.axes
        corners = [(x, y, z) for x in (xs[0], xs[-1]) for y in (ys[0], ys[-1]) for z in (zs[0], zs[-1])]
        surfaces, lateral = [], (0.0,)
        outlines = [[a, b] for i, a in enumerate(corners) for b in corners[i + 1:]
                    if sum(p != q for p, q in zip(a, b)) == 1]
    region, wind = [], []
    for l in lateral:
        lp = _shifted(point, heading, l)
        fmap = compute_map(plant, aero, field_, heading, lp, cut["along"], cut["height"], resolution_m, band_mps,
                           plant_model)
        region += region_quads(fmap, lp, heading)
        if l in ARROW_SLICES_M or len(lateral) == 1:
            wind += wind_arrows(field_, lp, heading, cut["along"], cut["height"])
    speed = f", U0 {wind_cfg.ojf_ramp.speed_mps:g} m/s" if wind_cfg.type == "ojf_ramp" else ""
    return SceneGeometry(
        f"{plant.name} in {wind_name}{speed}: zero-throttle soaring region (|excess updraft| <= {band_mps:g} m/s) "
        f"on {len(lateral)} slice(s) across the jet", tuple(surfaces), tuple(tuple(o) for o in outlines),
        tuple(region), tuple(wind),
        {"aircraft": aircraft, "wind": wind_name, "band_mps": f"{band_mps:g}", "resolution_m": f"{resolution_m:g}",
         "plant_model": plant_model, "slices_m": ",".join(f"{v:g}" for v in lateral)})


def scene_for(aircraft: str = "eclipson_c", wind: str = "ojf_ramp", resolution_m: float = 0.05,
              band_mps: float | None = None, plant_model: str = "point_mass") -> SceneGeometry:
    """The scene of a plant file and a wind file (names or paths), as ``saos sitl map`` reads them."""
    from .plant.aero import plant_aero
    from .plant.config import load_plant_config
    from .wind import load_wind_config, steady_wind
    plant = load_plant_config(aircraft)
    wind_cfg = load_wind_config(wind)
    return scene_geometry(plant, plant_aero(plant, aircraft), wind_cfg, steady_wind(wind_cfg), str(aircraft),
                          str(wind), resolution_m, DEFAULT_BAND_MPS if band_mps is None else band_mps, plant_model)
