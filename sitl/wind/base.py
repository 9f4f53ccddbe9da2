"""The wind-field interface every field implements (docs/sitl.md, "Wind fields").

Positions and velocities are local NED (x north, y east, z down) in metres and m/s. A field is
evaluated on batches: ``components(t, x, y, z)`` takes (N,) arrays and returns the three NED wind
components as (N,) arrays — the form the batch simulator uses, one array per axis — and
``velocity(t, points)`` is the same on an (N, 3) array. ``inside(x, y, z)`` says where the field
is defined and flyable (inside the jet, above the surface, inside a CFD grid); the sweep counts an
aircraft that leaves it as diverged.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class WindField(Protocol):
    def components(self, t: float, x: np.ndarray, y: np.ndarray, z: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def inside(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray: ...


def velocity(field: WindField, t: float, points: np.ndarray) -> np.ndarray:
    """(N, 3) NED wind at (N, 3) NED points."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.shape[-1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    return np.stack(field.components(t, pts[:, 0], pts[:, 1], pts[:, 2]), axis=-1)


class UniformWind:
    """A constant wind everywhere (tests, and a plain reference case)."""

    def __init__(self, north_mps: float = 0.0, east_mps: float = 0.0, down_mps: float = 0.0):
        self.value = (float(north_mps), float(east_mps), float(down_mps))

    def components(self, t, x, y, z):
        shape = np.shape(x)
        return tuple(np.full(shape, c) for c in self.value)

    def inside(self, x, y, z):
        return np.ones(np.shape(x), dtype=bool)
