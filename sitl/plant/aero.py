"""The plant's aerodynamic coefficients: a section polar turned into a finite wing.

- lift: the section curve at the effective angle alpha_L0 + r (alpha - alpha_L0), times
  ``cl_max_factor``, where r = 1 / (1 + a0 / (pi e AR)) is the finite-wing lift-slope ratio and a0
  the section slope near zero lift; beyond the table the curve follows a flat plate (the fit of
  ``saos_companion.control.aero.build_polar``), so the wing stalls;
- drag: section drag at the effective angle + CL^2 / (pi e AR) + the airframe's parasite drag.

The stall angle is where this CL peaks (searched once at build).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saos_companion.config import resolve_config_path
from saos_companion.control.aero import BUNDLED_POLARS, PolarModel, _read_polar_csv, build_polar
from saos_companion.params import ConfigError

from .config import PlantConfig


@dataclass(frozen=True)
class PlantAero:
    polar: PolarModel
    alpha_zero_lift_rad: float
    slope_ratio: float
    cl_factor: float
    induced_factor: float       # 1 / (pi e AR)
    parasite_cd: float
    side_force_per_rad: float
    alpha_stall_rad: float      # AoA of maximum lift
    cl_max: float

    def coefficients(self, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(CL, CD) at alpha [rad] (``coefficients_and_lift_slope`` without the slope: the plant's every step)."""
        return self._wing(*self.polar.values(self._section_alpha(alpha)))

    def coefficients_and_lift_slope(self, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(CL, CD, dCL/dalpha [1/rad]) at alpha [rad]."""
        cl_2d, slope_2d, cd_2d, _ = self.polar.evaluate(self._section_alpha(alpha))
        return (*self._wing(cl_2d, cd_2d), self.cl_factor * self.slope_ratio * slope_2d)

    def _section_alpha(self, alpha: np.ndarray) -> np.ndarray:
        """The section's AoA for the wing's (the finite wing's smaller lift slope about zero lift)."""
        return self.alpha_zero_lift_rad + self.slope_ratio * (alpha - self.alpha_zero_lift_rad)

    def _wing(self, cl_2d: np.ndarray, cd_2d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The wing's (CL, CD) from the section's: induced and parasite drag added."""
        cl = self.cl_factor * cl_2d
        return cl, cd_2d + self.induced_factor * cl * cl + self.parasite_cd


def _section_polar(cfg: PlantConfig, file_hint: Any) -> PolarModel:
    a = cfg.aero
    if a.polar in BUNDLED_POLARS:
        path = BUNDLED_POLARS[a.polar]
    else:
        path = Path(a.polar)
        if not path.is_absolute() and file_hint is not None:
            path = resolve_config_path(file_hint, "plant").parent / path
    alpha, cl, cd = _read_polar_csv(path, a.polar_alpha_column, a.polar_cl_column, a.polar_cd_column)
    return build_polar(alpha, cl, cd, a.kink_low_rad, a.kink_high_rad, source=str(path))


def plant_aero(cfg: PlantConfig, file_hint: Any = None) -> PlantAero:
    """Build the finite-wing model of a plant file (``file_hint`` locates a relative polar path)."""
    try:
        polar = _section_polar(cfg, file_hint)
    except ConfigError as exc:
        raise ConfigError([f"aero.polar: {m}" for m in exc.messages]) from None
    a = cfg.aero
    grid = np.radians(np.linspace(-6.0, 6.0, 121))
    cl_grid, _ = polar.cl.evaluate(grid)
    a0 = float(np.polyfit(grid, cl_grid, 1)[0])
    alpha_l0 = float(-np.polyfit(grid, cl_grid, 1)[1] / a0)
    ar = cfg.geometry.aspect_ratio
    ratio = 1.0 / (1.0 + a0 / (math.pi * a.oswald_efficiency * ar))
    model = PlantAero(polar, alpha_l0, ratio, a.cl_max_factor, 1.0 / (math.pi * a.oswald_efficiency * ar),
                      a.parasite_drag_coefficient, a.side_force_per_rad, 0.0, 0.0)
    search = np.radians(np.linspace(0.0, 30.0, 3001))
    cl, _ = model.coefficients(search)
    i = int(np.argmax(cl))
    return PlantAero(**{**model.__dict__, "alpha_stall_rad": float(search[i]) + a.stall_margin_rad,
                        "cl_max": float(cl[i])})
