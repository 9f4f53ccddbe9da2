"""The feasible-soaring map (the paper's excess-updraft contour) in the tunnel's x-z plane.

For every point of a vertical slice through the jet's centre line, the updraft the aircraft has
in excess of its zero-throttle sink rate (``plant.trim.excess_updraft``): white where zero-throttle
hovering is possible (|excess| within ``band_mps``), red where there is too much updraft, blue where
there is too little (hovering needs throttle), grey where nothing can be flown (outside the jet, in
the wake, or where no AoA below stall carries the weight).

The map is the steady state, which both plants share by construction (``plant.rigid_body``); for the
6-DOF plant it also needs the elevator to trim the pitching moment at the zero-throttle AoA within its
throw: where it cannot, the point is grey too, and the map keeps the trim deflection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .plant import PLANT_MODELS
from .plant.aero import PlantAero
from .plant.config import PlantConfig
from .plant.trim import excess_updraft, zero_throttle_aoa

DEFAULT_BAND_MPS = 0.1   # +-0.1 m/s of updraft ~ 3 % of the Eclipson's throttle at 10.5 m/s


@dataclass
class FeasibilityMap:
    along_m: np.ndarray        # distance upwind of the outlet-relative origin, along the jet axis (NED)
    height_m: np.ndarray       # above the floor
    excess_mps: np.ndarray     # (len(height), len(along)), NaN where not flyable
    band_mps: float
    x_ned: np.ndarray          # NED coordinates of the slice points, same shape as excess
    y_ned: np.ndarray
    z_ned: np.ndarray
    elevator_trim_rad: np.ndarray | None = None   # 6-DOF: zero-throttle trim deflection, NaN where not flyable

    @property
    def feasible(self) -> np.ndarray:
        return np.abs(np.nan_to_num(self.excess_mps, nan=np.inf)) <= self.band_mps

    def summary(self) -> dict:
        f = self.feasible
        cell = abs(self.along_m[1] - self.along_m[0]) * abs(self.height_m[1] - self.height_m[0])
        valid = np.isfinite(self.excess_mps)
        out = {"feasible_area_m2": float(f.sum() * cell), "flyable_area_m2": float(valid.sum() * cell),
               "too_much_area_m2": float((valid & (self.excess_mps > self.band_mps)).sum() * cell),
               "too_little_area_m2": float((valid & (self.excess_mps < -self.band_mps)).sum() * cell)}
        if f.any():
            a = np.broadcast_to(self.along_m[None, :], f.shape)[f]
            h = np.broadcast_to(self.height_m[:, None], f.shape)[f]
            out.update(along_min_m=float(a.min()), along_max_m=float(a.max()),
                       height_min_m=float(h.min()), height_max_m=float(h.max()))
            # the lowest feasible height at each along-wind station, for a compact description
            stations = {}
            for j in range(f.shape[1]):
                rows = np.nonzero(f[:, j])[0]
                if rows.size:
                    stations[float(self.along_m[j])] = (float(self.height_m[rows.min()]),
                                                        float(self.height_m[rows.max()]))
            out["stations"] = stations
            if self.elevator_trim_rad is not None:
                de = self.elevator_trim_rad[f]
                out.update(elevator_trim_min_rad=float(de.min()), elevator_trim_max_rad=float(de.max()))
        return out


def compute_map(plant: PlantConfig, aero: PlantAero, wind, axis_heading_rad: float = 0.0,
                line_point_ned=(0.0, 0.0, 0.0), along=(-2.5, 2.5), height=(0.05, 4.5), resolution_m: float = 0.05,
                band_mps: float = DEFAULT_BAND_MPS, plant_model: str = "point_mass") -> FeasibilityMap:
    """Excess updraft on the vertical slice along the jet axis through ``line_point_ned``.

    ``along`` is the NED position projected on the axis direction (x for a jet from the north) and
    ``height`` is measured up from the line point's z (the floor).
    """
    a = np.arange(along[0], along[1] + 0.5 * resolution_m, resolution_m)
    h = np.arange(height[0], height[1] + 0.5 * resolution_m, resolution_m)
    A, H = np.meshgrid(a, h)
    c, s = np.cos(axis_heading_rad), np.sin(axis_heading_rad)
    px, py, pz = line_point_ned
    shift = A - (px * c + py * s)
    x, y, z = px + shift * c, py + shift * s, pz - H
    wn, we, wd = wind.components(0.0, x.ravel(), y.ravel(), z.ravel())
    if plant_model not in PLANT_MODELS:
        raise ValueError(f"unknown plant model {plant_model!r}")
    excess = excess_updraft(plant, aero, (wn, we, wd)).reshape(A.shape)
    inside = np.asarray(wind.inside(x.ravel(), y.ravel(), z.ravel())).reshape(A.shape)
    excess = np.where(inside, excess, np.nan)
    elevator = None
    if plant_model == "sixdof":
        from .plant.rigid_body import elevator_trim
        alpha, _ = zero_throttle_aoa(plant, aero, (wn, we, wd))
        elevator = elevator_trim(plant.sixdof, alpha.reshape(A.shape))
        untrimmable = np.abs(elevator) > plant.sixdof.max_deflection_rad[1]
        excess = np.where(untrimmable, np.nan, excess)
        elevator = np.where(np.isfinite(excess), elevator, np.nan)
    return FeasibilityMap(a, h, excess, band_mps, x, y, z, elevator)


def draw_excess(ax, m: FeasibilityMap):
    """The map's colours and its zero contour on a matplotlib axis; returns the mesh (for a colour bar)."""
    import numpy as np
    from matplotlib.colors import BoundaryNorm, ListedColormap

    band = m.band_mps
    levels = [-1.5, -1.0, -0.5, -0.25, -band, band, 0.25, 0.5, 1.0, 1.5]
    colors = ["#08306b", "#2171b5", "#6baed6", "#c6dbef", "#ffffff", "#fcbba1", "#fb6a4a", "#cb181d", "#67000d"]
    cmap = ListedColormap(colors).with_extremes(bad="#bdbdbd", under=colors[0], over=colors[-1])
    norm = BoundaryNorm(levels, cmap.N)
    mesh = ax.pcolormesh(m.along_m, m.height_m, np.ma.masked_invalid(m.excess_mps), cmap=cmap, norm=norm,
                         shading="nearest")
    if np.isfinite(m.excess_mps).any():
        ax.contour(m.along_m, m.height_m, np.nan_to_num(m.excess_mps, nan=-9), levels=[0.0], colors="k",
                   linewidths=0.7)
    ax.set_aspect("equal")
    return mesh


def draw_map(m: FeasibilityMap, path, title: str = "", trajectories=(), references=()) -> None:
    """PNG of the map; ``trajectories`` are (label, along_m array, height_m array) drawn on top."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.2), dpi=110)
    mesh = draw_excess(ax, m)
    cb = fig.colorbar(mesh, ax=ax, extend="both")
    cb.set_label("excess updraft at zero throttle [m/s]")
    for label, along, height in trajectories:
        ax.plot(along, height, lw=1.0, label=label)
    for label, along, height in references:
        ax.plot([along], [height], "k+", ms=10, mew=1.5)
    if trajectories:
        ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("position along the jet axis, upwind positive (NED x for an axis from the north) [m]")
    ax.set_ylabel("height above the floor [m]")
    ax.set_title(title or "feasible soaring: white = zero-throttle hover possible; red too much, blue too little")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def slice_for(wind_cfg, field_) -> dict:
    """Where to cut the map: the jet's centre line (analytic ramp) or the middle of a CFD grid."""
    if wind_cfg.type == "ojf_ramp":
        p = wind_cfg.ojf_ramp
        heading = p.axis_heading_rad
        ox, oy, oz = p.outlet_center_ned_m
        outlet_along = ox * np.cos(heading) + oy * np.sin(heading)
        return dict(axis_heading_rad=heading, line_point_ned=p.outlet_center_ned_m,
                    along=(outlet_along - 5.0, outlet_along), height=(0.05, p.jet_height_m + p.ramp_height_m + 0.2))
    xs, ys, zs = field_.grid.axes
    mid = (0.5 * (xs[0] + xs[-1]), 0.5 * (ys[0] + ys[-1]), zs[-1])
    # the mean horizontal wind over the defined nodes (one sample could sit in a solid or still cell)
    wn, we = field_.grid.vel[0], field_.grid.vel[1]
    defined = np.isfinite(wn) & np.isfinite(we)
    mean_n, mean_e = (float(c[defined].mean()) if defined.any() else 0.0 for c in (wn, we))
    heading = float(np.arctan2(-mean_e, -mean_n)) if math.hypot(mean_n, mean_e) > 1e-6 else 0.0
    c, s = np.cos(heading), np.sin(heading)
    corners = [x * c + y * s for x in (xs[0], xs[-1]) for y in (ys[0], ys[-1])]
    return dict(axis_heading_rad=heading, line_point_ned=mid, along=(min(corners), max(corners)),
                height=(0.0, float(zs[-1] - zs[0])))
