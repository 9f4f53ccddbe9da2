"""A wind field tabulated on a regular grid: a CFD export in NPZ or CSV, trilinear in between.

Files as they arrive from a CFD package:
- NPZ with 1-D axes and (nx, ny, nz) velocity arrays (names configurable, default x, y, z, u, v, w);
- CSV with one row per point (a ParaView export: ``Points:0``, ``Points:1``, ``Points:2``, ``U:0`` ...).
  The points must form a full tensor grid, or ``resample_spacing_m`` resamples scattered points onto
  one (linear, scipy ``LinearNDInterpolator``) at load.

``axis_map`` says which file axis (with sign) each NED axis is — ``[x, -y, -z]`` for a
north-west-up export — and applies to positions and velocities alike; ``origin_ned_m`` is where the
file's origin lies in NED and ``length_scale`` converts file lengths to metres. Outside the grid the
field is not defined: ``inside`` is False there and the velocity is NaN (``outside: nan``) or zero.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from saos_companion.params import ConfigError, param

AXIS_CHOICES = ("x", "-x", "y", "-y", "z", "-z")


@dataclass(frozen=True)
class GriddedWindParams:
    """Where the table is and how its axes map to NED."""

    path: str = param("", "NPZ or CSV file (a relative path starts at the wind file's folder)")
    x_column: str = param("x", "name of the first position axis in the file")
    y_column: str = param("y", "name of the second position axis")
    z_column: str = param("z", "name of the third position axis")
    u_column: str = param("u", "velocity along the file's first axis")
    v_column: str = param("v", "velocity along the file's second axis")
    w_column: str = param("w", "velocity along the file's third axis")
    axis_map: tuple[str, str, str] = param(("x", "y", "z"), "file axis giving NED north, east, down "
                                           "(each one of x, -x, y, -y, z, -z)")
    origin_ned_m: tuple[float, float, float] = param((0.0, 0.0, 0.0), "NED position of the file's origin", "m")
    length_scale: float = param(1.0, "metres per file length unit", min=0.0, min_exclusive=True)
    velocity_scale: float = param(1.0, "multiplies every velocity (rescale an export to another U0)", min=0.0)
    outside: str = param("nan", "velocity outside the grid", choices=("nan", "zero"))
    resample_spacing_m: float = param(0.0, "resample scattered CSV points onto a grid of this spacing (0: the "
                                      "points must already form a grid)", "m", min=0.0)

    def check(self) -> list[tuple[str, str]]:
        problems = []
        bad = [a for a in self.axis_map if a not in AXIS_CHOICES]
        if bad:
            problems.append(("axis_map", f"each entry must be one of {', '.join(AXIS_CHOICES)}, got {bad}"))
        elif sorted(a.lstrip("-") for a in self.axis_map) != ["x", "y", "z"]:
            problems.append(("axis_map", f"must use each of x, y, z once, got {list(self.axis_map)}"))
        return problems


@dataclass(frozen=True)
class Grid:
    """Axes (ascending, metres, NED) and (nx, ny, nz) NED velocity tables."""

    axes: tuple[np.ndarray, np.ndarray, np.ndarray]
    vel: tuple[np.ndarray, np.ndarray, np.ndarray]


def _fail(path: Path, message: str) -> ConfigError:
    return ConfigError([f"{path}: {message}"])


def _read_npz(path: Path, p: GriddedWindParams) -> tuple[list[np.ndarray], list[np.ndarray]]:
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise _fail(path, f"not a readable NPZ file: {exc}") from None
    names = [p.x_column, p.y_column, p.z_column, p.u_column, p.v_column, p.w_column]
    missing = [n for n in names if n not in data.files]
    if missing:
        raise _fail(path, f"no array {missing[0]!r} (arrays: {', '.join(data.files)})")
    axes = [np.asarray(data[n], dtype=float) for n in names[:3]]
    vel = [np.asarray(data[n], dtype=float) for n in names[3:]]
    shape = tuple(len(a) for a in axes)
    for a, n in zip(axes, names[:3]):
        if a.ndim != 1 or len(a) < 2:
            raise _fail(path, f"axis {n!r} must be 1-D with at least 2 values")
    for v, n in zip(vel, names[3:]):
        if v.shape != shape:
            raise _fail(path, f"array {n!r} has shape {v.shape}, expected {shape} from the axes")
    return axes, vel


def _read_csv_points(path: Path, p: GriddedWindParams) -> np.ndarray:
    names = [p.x_column, p.y_column, p.z_column, p.u_column, p.v_column, p.w_column]
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(line for line in fh if not line.lstrip().startswith("#"))
            header = [h.strip().strip('"') for h in next(reader, [])]
            missing = [n for n in names if n not in header]
            if missing:
                raise _fail(path, f"no column {missing[0]!r} (columns: {', '.join(header)})")
            idx = [header.index(n) for n in names]
            rows = []
            for lineno, row in enumerate(reader, start=2):
                if not row:
                    continue
                try:
                    rows.append([float(row[i]) for i in idx])
                except (ValueError, IndexError):
                    raise _fail(path, f"line {lineno}: expected numbers in columns {', '.join(names)}") from None
    except FileNotFoundError:
        raise _fail(path, "no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _fail(path, f"cannot read: {exc}") from None
    if len(rows) < 8:
        raise _fail(path, f"needs at least 8 points, has {len(rows)}")
    return np.array(rows)


def _tensor_grid(path: Path, pts: np.ndarray, p: GriddedWindParams):
    axes = [np.unique(pts[:, i]) for i in range(3)]
    shape = tuple(len(a) for a in axes)
    if min(shape) >= 2 and np.prod(shape) == len(pts):
        idx = tuple(np.searchsorted(axes[i], pts[:, i]) for i in range(3))
        vel = []
        for k in range(3):
            table = np.full(shape, np.nan)
            table[idx] = pts[:, 3 + k]
            vel.append(table)
        if not any(np.isnan(v).any() for v in vel):
            return axes, vel
    if p.resample_spacing_m <= 0.0:
        raise _fail(path, f"the {len(pts)} points do not form a full grid ({shape[0]}x{shape[1]}x{shape[2]} axis "
                          "values); set resample_spacing_m to resample them")
    from scipy.interpolate import LinearNDInterpolator
    h = p.resample_spacing_m / p.length_scale
    axes = [np.arange(pts[:, i].min(), pts[:, i].max() + 0.5 * h, h) for i in range(3)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    interp = LinearNDInterpolator(pts[:, :3], pts[:, 3:])
    values = interp(mesh).reshape(*(len(a) for a in axes), 3)
    return axes, [values[..., k] for k in range(3)]


def load_grid(p: GriddedWindParams, base_dir: Path | None = None) -> Grid:
    """Read the file and map it to NED metres with ascending axes."""
    path = Path(p.path)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.exists():
        raise _fail(path, "no such file")
    if path.suffix.lower() == ".npz":
        axes, vel = _read_npz(path, p)
    elif path.suffix.lower() == ".csv":
        axes, vel = _tensor_grid(path, _read_csv_points(path, p), p)
    else:
        raise _fail(path, "expected a .npz or .csv file")
    for i, a in enumerate(axes):
        if not (np.all(np.isfinite(a)) and np.all(np.diff(a) > 0)):
            raise _fail(path, f"axis {i} must be finite and strictly increasing")
    ned_axes, ned_vel, order = [], [], []
    for target, spec in enumerate(p.axis_map):
        src = "xyz".index(spec.lstrip("-"))
        sign = -1.0 if spec.startswith("-") else 1.0
        order.append(src)
        axis = sign * axes[src] * p.length_scale + p.origin_ned_m[target]
        ned_axes.append(axis)
        ned_vel.append(sign * vel[src] * p.velocity_scale)
    # reorder the table dimensions to (north, east, down), then make each axis ascending
    ned_vel = [np.transpose(v, order) for v in ned_vel]
    for d in range(3):
        if ned_axes[d][0] > ned_axes[d][-1]:
            ned_axes[d] = ned_axes[d][::-1]
            ned_vel = [np.flip(v, axis=d) for v in ned_vel]
    return Grid(tuple(np.ascontiguousarray(a) for a in ned_axes),
                tuple(np.ascontiguousarray(v) for v in ned_vel))


class GriddedWind:
    """Trilinear interpolation in a :class:`Grid`; steady."""

    def __init__(self, grid: Grid, outside: str = "nan"):
        self.grid = grid
        self.fill = np.nan if outside == "nan" else 0.0
        self.flat = [v.ravel() for v in grid.vel]
        self.strides = (grid.vel[0].shape[1] * grid.vel[0].shape[2], grid.vel[0].shape[2], 1)
        self.defined = np.isfinite(grid.vel[0]) & np.isfinite(grid.vel[1]) & np.isfinite(grid.vel[2])

    def _cells(self, coords):
        idx, frac, ok = [], [], None
        for axis, c in zip(self.grid.axes, coords):
            c = np.asarray(c, dtype=float)
            i = np.clip(np.searchsorted(axis, c, side="right") - 1, 0, len(axis) - 2)
            f = (c - axis[i]) / (axis[i + 1] - axis[i])
            inside = (c >= axis[0]) & (c <= axis[-1])
            ok = inside if ok is None else ok & inside
            idx.append(i)
            frac.append(np.clip(f, 0.0, 1.0))
        return idx, frac, ok

    def components(self, t, x, y, z):
        (i, j, k), (fx, fy, fz), ok = self._cells((x, y, z))
        sx, sy, _ = self.strides
        base = i * sx + j * sy + k
        out = []
        for table in self.flat:
            acc = 0.0
            for di, wx in ((0, 1.0 - fx), (1, fx)):
                for dj, wy in ((0, 1.0 - fy), (1, fy)):
                    wxy = wx * wy
                    offset = base + di * sx + dj * sy
                    acc = acc + wxy * ((1.0 - fz) * table[offset] + fz * table[offset + 1])
            out.append(np.where(ok, acc, self.fill))
        return tuple(out)

    def inside(self, x, y, z):
        (i, j, k), _, ok = self._cells((x, y, z))
        corners = self.defined[i, j, k] & self.defined[i + 1, j + 1, k + 1]
        return ok & corners & np.isfinite(self.components(0.0, x, y, z)[0])
