"""Wind fields for the SITL: one interface (``base.WindField``), three sources.

- ``ojf_ramp``: the analytic open jet + ramp of the paper's tunnel (bundled default);
- ``grid``: a CFD export (NPZ/CSV) with trilinear interpolation;
- either one with seeded turbulence and gusts (``turbulence`` section).

A wind file (``configs/wind/*.yaml``) names its ``type`` and carries that type's section plus the
``turbulence`` section; :func:`load_wind_config` validates it and :func:`build_wind` makes the field.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from saos_companion.config import load_config_file, resolve_config_path
from saos_companion.params import ConfigError, param, section

from .base import UniformWind, WindField, velocity
from .gridded import GriddedWind, GriddedWindParams, load_grid
from .ojf_ramp import OjfRampParams, OjfRampWind
from .turbulence import TurbulenceParams, TurbulentWind

__all__ = ["WindConfig", "WindField", "UniformWind", "OjfRampWind", "GriddedWind", "TurbulentWind",
           "load_wind_config", "build_wind", "steady_wind", "velocity"]


@dataclass(frozen=True)
class WindConfig:
    """One wind file."""

    type: str = param("ojf_ramp", "which field: the analytic tunnel ramp or a gridded CFD export",
                      choices=("ojf_ramp", "grid"))
    ojf_ramp: OjfRampParams = section(OjfRampParams)
    grid: GriddedWindParams = section(GriddedWindParams)
    turbulence: TurbulenceParams = section(TurbulenceParams)

    def check(self) -> list[tuple[str, str]]:
        if self.type == "grid" and not self.grid.path:
            return [("grid.path", "a gridded wind needs the path of its NPZ or CSV file")]
        return []


def load_wind_config(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> WindConfig:
    """A bundled wind (``ojf_ramp``) or a wind file, validated (one ConfigError line per problem).

    A relative grid path is resolved against the wind file's folder here, once.
    """
    cfg = load_config_file(WindConfig, name_or_path, "wind", overrides)
    grid_path = Path(cfg.grid.path)
    if cfg.grid.path and not grid_path.is_absolute():
        folder = resolve_config_path(name_or_path, "wind").parent
        cfg = replace(cfg, grid=replace(cfg.grid, path=str(folder / grid_path)))
    if cfg.type == "grid" and cfg.grid.path and not Path(cfg.grid.path).is_file():
        raise ConfigError([f"{resolve_config_path(name_or_path, 'wind')}: grid.path: no such file {cfg.grid.path}"])
    return cfg


def build_wind(cfg: WindConfig, n: int = 1, seed: int = 0, streams: int | None = None, first: int = 0) -> Any:
    """The steady field of ``cfg``, wrapped with turbulence and gusts for ``n`` aircraft if enabled
    (``streams``: how many distinct realisations, repeated over the rows, default one per row;
    ``first``: the global index of the first, ``sitl.noise``)."""
    if cfg.type == "grid":
        base: Any = GriddedWind(load_grid(cfg.grid), cfg.grid.outside)
    else:
        base = OjfRampWind(cfg.ojf_ramp)
    if cfg.turbulence.active:
        return TurbulentWind(base, cfg.turbulence, n, seed, streams, first)
    return base


def steady_wind(cfg: WindConfig) -> Any:
    """The field of ``cfg`` without turbulence or gusts (maps, trims, references)."""
    quiet = replace(cfg.turbulence, intensity=0.0, gust_rate_per_min=0.0)
    return build_wind(replace(cfg, turbulence=quiet))
