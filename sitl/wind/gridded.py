"""A wind field tabulated on a regular grid: a CFD export in NPZ or CSV, trilinear in between.

Files as they arrive from a CFD package:
- NPZ with 1-D axes and (nx, ny, nz) velocity arrays (names configurable, default x, y, z, u, v, w);
- CSV with one row per point (a ParaView export: ``Points:0``, ``Points:1``, ``Points:2``, ``U:0`` ...).
  The points must form a full tensor grid, or ``resample_spacing_m`` resamples scattered points onto
  one (linear, scipy ``LinearNDInterpolator``) at load.

``axis_map`` says which file axis (with sign) each NED axis is — ``[x, -y, -z]`` for a
north-west-up export — and applies to positions and velocities alike; ``origin_ned_m`` is where the
file's origin lies in NED and ``length_scale`` converts file lengths to metres.

Solid cells: a point whose velocity is NaN (the export of a domain with an obstacle in it), or whose
``valid_column`` is 0 (ParaView's ``Resample To Image`` writes zeros there and marks them in
``vtkValidPointMask``), is not part of the field. Where such points carry most of the interpolation
weight, and everywhere beyond the grid, the field is outside: ``inside`` is False there and the
velocity is NaN (``outside: nan``) or zero.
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
    valid_column: str = param("", "column (NPZ: array) marking the points that belong to the flow, e.g. ParaView's "
                              "vtkValidPointMask: where it is 0 the point is solid or outside (empty: none; NaN "
                              "velocities are outside either way)")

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
    names = _columns(p)
    missing = [n for n in names if n not in data.files]
    if missing:
        raise _fail(path, f"no array {missing[0]!r} (arrays: {', '.join(data.files)})")
    try:
        axes = [np.asarray(data[n], dtype=float) for n in names[:3]]
        vel = [np.asarray(data[n], dtype=float) for n in names[3:]]
    except (TypeError, ValueError) as exc:
        raise _fail(path, f"arrays must hold numbers: {exc}") from None
    shape = tuple(len(a) for a in axes)
    for a, n in zip(axes, names[:3]):
        if a.ndim != 1 or len(a) < 2:
            raise _fail(path, f"axis {n!r} must be 1-D with at least 2 values")
    for v, n in zip(vel, names[3:]):
        if v.shape != shape:
            raise _fail(path, f"array {n!r} has shape {v.shape}, expected {shape} from the axes")
    if p.valid_column:
        valid = vel.pop()
        vel = [np.where(valid != 0.0, v, np.nan) for v in vel]     # NaN in the mask: not valid either
    return axes, vel


def _columns(p: GriddedWindParams) -> list[str]:
    """Position, velocity and (if named) validity columns, in that order."""
    return [p.x_column, p.y_column, p.z_column, p.u_column, p.v_column, p.w_column] + (
        [p.valid_column] if p.valid_column else [])


def _read_csv_points(path: Path, p: GriddedWindParams) -> np.ndarray:
    names = _columns(p)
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
    pts = np.array(rows)
    if not np.isfinite(pts[:, :3]).all():
        bad = int(np.nonzero(~np.isfinite(pts[:, :3]).all(axis=1))[0][0])
        raise _fail(path, f"point {bad + 1}: its position is not a finite number")
    if p.valid_column:
        pts[pts[:, 6] == 0.0, 3:6] = np.nan          # NaN in the mask compares unequal: invalid too
        pts[np.isnan(pts[:, 6]), 3:6] = np.nan
        pts = pts[:, :6]
    return pts


def _tensor_grid(path: Path, pts: np.ndarray, p: GriddedWindParams):
    """The table of a full tensor grid (NaN velocities stay NaN: solid cells), else resampled if asked."""
    axes = [np.unique(pts[:, i]) for i in range(3)]
    shape = tuple(len(a) for a in axes)
    if min(shape) >= 2 and np.prod(shape) == len(pts):
        idx = tuple(np.searchsorted(axes[i], pts[:, i]) for i in range(3))
        # as many points as grid positions, each position once: no point is missing
        if np.bincount(np.ravel_multi_index(idx, shape), minlength=len(pts)).max() == 1:
            vel = []
            for k in range(3):
                table = np.empty(shape)
                table[idx] = pts[:, 3 + k]
                vel.append(table)
            return axes, vel
    if p.resample_spacing_m <= 0.0:
        raise _fail(path, f"the {len(pts)} points do not form a full grid ({shape[0]}x{shape[1]}x{shape[2]} axis "
                          f"values, {int(np.prod(shape))} positions); set resample_spacing_m to resample them")
    from scipy.interpolate import LinearNDInterpolator
    h = p.resample_spacing_m / p.length_scale
    axes = [np.arange(pts[:, i].min(), pts[:, i].max() + 0.5 * h, h) for i in range(3)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    interp = LinearNDInterpolator(pts[:, :3], pts[:, 3:])      # NaN (solid) corners give NaN: solid stays solid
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


class _Axis:
    """Locates coordinates on one ascending grid axis: the cell index and the fraction within it."""

    def __init__(self, values: np.ndarray):
        self.values = values
        self.n = len(values)
        step = np.diff(values)
        # evenly spaced (a CFD resample, a sampled field): arithmetic instead of a binary search
        self.uniform = bool(np.allclose(step, step[0], rtol=1e-9, atol=0.0))
        self.start, self.end = float(values[0]), float(values[-1])
        self.inv_step = float((self.n - 1) / (self.end - self.start))
        self.inv_steps = 1.0 / step

    def locate(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = np.asarray(c, dtype=float)
        ok = (c >= self.start) & (c <= self.end)
        if self.uniform:
            q = (c - self.start) * self.inv_step
            i = np.fmax(np.fmin(np.floor(q), self.n - 2), 0.0).astype(np.intp)   # fmin/fmax drop NaN
            return i, q - i, ok
        i = np.clip(np.searchsorted(self.values, c, side="right") - 1, 0, self.n - 2)
        return i, (c - self.values[i]) * self.inv_steps[i], ok


class GriddedWind:
    """Trilinear interpolation in a :class:`Grid`; steady.

    Undefined nodes (NaN: solid, or not part of the flow) are left out of the interpolation, and a
    point is inside where the defined corners carry at least half of its trilinear weight: the
    boundary runs halfway between a defined and an undefined node, as the real one does on average
    (a rule that needs all eight corners defined would move it inward by half a cell everywhere).
    At a node the field is exactly the node's value, defined or not.
    """

    def __init__(self, grid: Grid, outside: str = "nan"):
        self.grid = grid
        self.fill = np.nan if outside == "nan" else 0.0
        vel = np.stack(grid.vel, axis=-1)                                   # (nx, ny, nz, 3)
        nx, ny, nz, _ = vel.shape
        defined = np.isfinite(vel).all(axis=-1, keepdims=True)
        table = np.concatenate([np.where(defined, vel, 0.0), defined.astype(float)], axis=-1)   # u, v, w, 1 | 0
        # each entry holds a node and its neighbour along the third axis, so a point needs 4 gathers
        # instead of 8 (64 bytes per grid point)
        self._pairs = np.concatenate([table[:, :, :-1], table[:, :, 1:]], axis=-1).reshape(-1, 8)
        self._mask_pairs = np.ascontiguousarray(self._pairs[:, 3::4])
        sx, sy = ny * (nz - 1), nz - 1
        self._strides = (sx, sy)
        self._corners = np.array([0, sx, sy, sx + sy])[:, None]      # (i,j) (i+1,j) (i,j+1) (i+1,j+1)
        self._axes = [_Axis(a) for a in grid.axes]

    def _interpolate(self, table: np.ndarray, x, y, z):
        """The trilinear blend of ``table``'s two halves (node, next node along the third axis) at the
        points, and whether each point lies within the grid."""
        (i, fx, okx), (j, fy, oky), (k, fz, okz) = (a.locate(c) for a, c in zip(self._axes, (x, y, z)))
        sx, sy = self._strides
        c = np.take(table, i * sx + j * sy + k + self._corners, axis=0)    # (4, N, 2m)
        fx, fy = fx[:, None], fy[:, None]
        lo = c[0] + fx * (c[1] - c[0])
        c = lo + fy * (c[2] + fx * (c[3] - c[2]) - lo)
        half = c.shape[1] // 2
        return c[:, :half] + fz[:, None] * (c[:, half:] - c[:, :half]), okx & oky & okz

    def components(self, t, x, y, z):
        r, ok = self._interpolate(self._pairs, x, y, z)
        weight = r[:, 3]
        ok &= weight >= 0.5
        out = np.where(ok[:, None], r[:, :3] / np.where(ok, weight, 1.0)[:, None], self.fill).T
        return out[0].copy(), out[1].copy(), out[2].copy()

    def inside(self, x, y, z):
        r, ok = self._interpolate(self._mask_pairs, x, y, z)
        return ok & (r[:, 0] >= 0.5)


def tabulate(field_, axes: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Grid:
    """``field_`` sampled at the nodes of NED ``axes``, NaN where it is not ``inside``: what a CFD export
    of the same flow holds (e.g. a gridded copy of the analytic tunnel)."""
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    pts = (X.ravel(), Y.ravel(), Z.ravel())
    inside = field_.inside(*pts)
    vel = tuple(np.where(inside, c, np.nan).reshape(X.shape) for c in field_.components(0.0, *pts))
    return Grid(tuple(np.asarray(a, dtype=float) for a in axes), vel)


def write_npz(grid: Grid, path: Path) -> None:
    """``grid`` as an NPZ file with the default array names (x, y, z, u, v, w), loadable by ``type: grid``."""
    (x, y, z), (u, v, w) = grid.axes, grid.vel
    np.savez(path, x=x, y=y, z=z, u=u, v=v, w=w)
