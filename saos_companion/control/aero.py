"""The controller's lift and drag coefficients: a polar table turned into a smooth spline.

Build (once, at load):
1. read alpha, CL, CD columns from a CSV polar (bundled: NACA 1410 section data, NeuralFoil, Re 150k);
2. leave out the laminar-bubble kink (a configurable alpha window) so the fit bridges it smoothly;
3. extend beyond the table with flat-plate post-stall points (normal-force coefficient
   ``FLAT_PLATE_CN`` * sin(alpha)), so the curves stay plausible up to +-90 deg;
4. fit a cubic smoothing spline to each (scipy ``make_smoothing_spline``) and keep its piecewise
   polynomial coefficients. Beyond +-90 deg the curves are held constant.

Use (every step, any backend): CL(alpha) = s_CL * CL_polar(alpha / s_a - o_a) + o_CL and
CD(alpha) = s_CD * CD_polar(alpha / s_a - o_a) + o_CD + k_i CL(alpha)^2 (k_i = 1 / (pi e AR), the
finite wing's induced drag; 0 reads the polar as the whole aircraft's), with analytic derivatives
dCL/dalpha = s_CL / s_a * CL_polar'(...). With s_a = 1 / r (r the lifting-line slope ratio), s_CL the
section-to-wing CLmax factor and k_i set, this is the finite wing the simulator's plant flies.
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import PPoly, make_smoothing_spline

from ..config import AeroParams
from ..params import ConfigError
from .backend import NUMPY

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
BUNDLED_POLARS = {"naca1410": DATA_DIR / "naca1410_polar.csv"}

FLAT_PLATE_CN = 1.98          # normal-force coefficient of a flat plate at 90 deg (Hoerner)
FLAT_PLATE_CD0 = 0.02         # skin friction added to the flat-plate drag
POST_STALL_STEP_DEG = 5.0     # spacing of the flat-plate points beyond the table
POST_STALL_GAP_DEG = 10.0     # first flat-plate point this far beyond the table end
SMOOTHING_LAMBDA_CL = 1e-5    # smoothing of the CL spline (penalty on its 2nd derivative)
SMOOTHING_LAMBDA_CD = 1e-6


@dataclass(frozen=True)
class PiecewiseCubic:
    """y(x) on [breaks[0], breaks[-1]], constant outside; c3..c0 per interval (x - breaks[i])."""

    breaks: np.ndarray
    c3: np.ndarray
    c2: np.ndarray
    c1: np.ndarray
    c0: np.ndarray

    @classmethod
    def from_ppoly(cls, pp: PPoly) -> "PiecewiseCubic":
        x = np.asarray(pp.x, dtype=float)
        c = np.asarray(pp.c, dtype=float)
        keep = np.diff(x) > 0          # B-spline end knots repeat: drop the empty intervals
        breaks = np.r_[x[:-1][keep], x[-1]]
        c = c[:, keep]
        return cls(breaks, c[0].copy(), c[1].copy(), c[2].copy(), c[3].copy())

    @functools.cached_property
    def lists(self) -> tuple[list[float], ...]:
        """The same tables as Python lists, for the scalar backend."""
        return tuple(a.tolist() for a in (self.breaks, self.c3, self.c2, self.c1, self.c0))

    def evaluate(self, x: Any, xp: Any = NUMPY) -> tuple[Any, Any]:
        """(y, dy/dx) at x."""
        return self.evaluate_at(self.locate(x, xp), xp)

    def locate(self, x: Any, xp: Any = NUMPY) -> tuple[Any, Any, Any]:
        """Where x lies: (interval index, offset in it, inside the table) — shared by curves on the same
        breaks (a polar's CL and CD: one table search per step instead of two)."""
        breaks = self.lists[0] if xp.name == "scalar" else self.breaks
        lo, hi = breaks[0], breaks[-1]
        return (*self.index(x, xp), (x >= lo) & (x <= hi))

    def index(self, x: Any, xp: Any = NUMPY) -> tuple[Any, Any]:
        """(interval index, offset in it) of ``locate`` — all that the value alone needs."""
        breaks = self.lists[0] if xp.name == "scalar" else self.breaks
        xc = xp.clip(x, breaks[0], breaks[-1])
        i = xp.lookup(breaks, xc)
        return i, xc - xp.take(breaks, i)

    def value_at(self, where: tuple[Any, ...], xp: Any = NUMPY) -> Any:
        """y alone (``evaluate_at``'s first value) at a place found by ``index`` or ``locate``."""
        _, c3, c2, c1, c0 = self.lists if xp.name == "scalar" else (
            self.breaks, self.c3, self.c2, self.c1, self.c0)
        i, d = where[0], where[1]
        a3, a2, a1 = xp.take(c3, i), xp.take(c2, i), xp.take(c1, i)
        return ((a3 * d + a2) * d + a1) * d + xp.take(c0, i)

    def evaluate_at(self, where: tuple[Any, Any, Any], xp: Any = NUMPY) -> tuple[Any, Any]:
        """(y, dy/dx) at a place found by ``locate`` (of this curve or one on the same breaks)."""
        _, c3, c2, c1, c0 = self.lists if xp.name == "scalar" else (
            self.breaks, self.c3, self.c2, self.c1, self.c0)
        i, d, inside = where
        a3, a2, a1 = xp.take(c3, i), xp.take(c2, i), xp.take(c1, i)
        y = ((a3 * d + a2) * d + a1) * d + xp.take(c0, i)
        dy = (3.0 * a3 * d + 2.0 * a2) * d + a1
        return y, xp.where(inside, dy, 0.0)


@dataclass(frozen=True)
class PolarModel:
    """CL and CD of the polar (section data) as smooth curves in alpha [rad]."""

    cl: PiecewiseCubic
    cd: PiecewiseCubic
    source: str

    @functools.cached_property
    def same_breaks(self) -> bool:
        return np.array_equal(self.cl.breaks, self.cd.breaks)

    def values(self, x: Any, xp: Any = NUMPY) -> tuple[Any, Any]:
        """(CL, CD) at x: ``evaluate`` without the slopes."""
        where = self.cl.index(x, xp)
        return self.cl.value_at(where, xp), self.cd.value_at(where if self.same_breaks else self.cd.index(x, xp), xp)

    def evaluate(self, x: Any, xp: Any = NUMPY) -> tuple[Any, Any, Any, Any]:
        """(CL, dCL/dalpha, CD, dCD/dalpha) at x, with one table search where both share their breaks."""
        where = self.cl.locate(x, xp)
        cl, dcl = self.cl.evaluate_at(where, xp)
        cd, dcd = self.cd.evaluate_at(where if self.same_breaks else self.cd.locate(x, xp), xp)
        return cl, dcl, cd, dcd


@dataclass(frozen=True)
class AeroModel:
    """The per-aircraft scaled model the controller evaluates."""

    polar: PolarModel
    aoa_scale: float
    aoa_offset_rad: float
    cl_scale: float
    cl_offset: float
    cd_scale: float
    cd_offset: float
    induced_drag_factor: float = 0.0

    def _alpha_polar(self, alpha: Any) -> Any:
        return alpha / self.aoa_scale - self.aoa_offset_rad

    def lift(self, alpha: Any, xp: Any = NUMPY) -> tuple[Any, Any]:
        """(CL, dCL/dalpha) at alpha [rad]."""
        y, dy = self.polar.cl.evaluate(self._alpha_polar(alpha), xp)
        return self.cl_scale * y + self.cl_offset, (self.cl_scale / self.aoa_scale) * dy

    def drag(self, alpha: Any, xp: Any = NUMPY) -> tuple[Any, Any]:
        """(CD, dCD/dalpha) at alpha [rad] (the induced part needs CL: one model, ``lift_and_drag``)."""
        return self.lift_and_drag(alpha, xp)[2:]

    def lift_and_drag(self, alpha: Any, xp: Any = NUMPY) -> tuple[Any, Any, Any, Any]:
        """``lift`` and ``drag`` at once: (CL, dCL/dalpha, CD, dCD/dalpha)."""
        y, dy, yd, dyd = self.polar.evaluate(self._alpha_polar(alpha), xp)
        cl, dcl = self.cl_scale * y + self.cl_offset, (self.cl_scale / self.aoa_scale) * dy
        cd, dcd = self.cd_scale * yd + self.cd_offset, (self.cd_scale / self.aoa_scale) * dyd
        if self.induced_drag_factor:
            cd, dcd = cd + self.induced_drag_factor * cl * cl, dcd + 2.0 * self.induced_drag_factor * cl * dcl
        return cl, dcl, cd, dcd


def _read_polar_csv(path: Path, alpha_col: str, cl_col: str, cd_col: str) -> tuple[np.ndarray, ...]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(line for line in fh if not line.lstrip().startswith("#"))
            header = reader.fieldnames or []
            for col in (alpha_col, cl_col, cd_col):
                if col not in header:
                    raise ConfigError([f"{path}: no column {col!r} (columns: {', '.join(header)})"])
            rows = []
            for lineno, row in enumerate(reader, start=2):
                cells = (row[alpha_col], row[cl_col], row[cd_col])
                if any(c is None or c.strip() == "" for c in cells):
                    continue  # a solver that did not converge at this alpha
                try:
                    rows.append(tuple(float(c) for c in cells))
                except ValueError:
                    raise ConfigError([f"{path}: data row {lineno}: not a number in {cells}"]) from None
    except FileNotFoundError:
        raise ConfigError([f"{path}: polar file not found"]) from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError([f"{path}: cannot read polar: {exc}"]) from None
    if len(rows) < 8:
        raise ConfigError([f"{path}: polar needs at least 8 usable rows, has {len(rows)}"])
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        raise ConfigError([f"{path}: polar has non-finite values"])
    return data[:, 0], data[:, 1], data[:, 2]


def _flat_plate(alpha_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.radians(alpha_deg)
    cn = FLAT_PLATE_CN * np.sin(a)
    return cn * np.cos(a), FLAT_PLATE_CD0 + cn * np.sin(a)


def build_polar(alpha_deg: np.ndarray, cl: np.ndarray, cd: np.ndarray,
                kink_low_rad: float, kink_high_rad: float, source: str = "") -> PolarModel:
    """Fit the smooth CL and CD curves (steps 2-4 of the module docstring)."""
    order = np.argsort(alpha_deg)
    alpha_deg, cl, cd = alpha_deg[order], cl[order], cd[order]
    if np.any(np.diff(alpha_deg) <= 0):
        raise ConfigError([f"{source}: polar alpha values must be distinct"])
    kink = (alpha_deg >= math.degrees(kink_low_rad)) & (alpha_deg <= math.degrees(kink_high_rad))
    alpha_deg, cl, cd = alpha_deg[~kink], cl[~kink], cd[~kink]
    lo_end, hi_end = alpha_deg[0], alpha_deg[-1]
    ext = np.r_[np.arange(-90.0, lo_end - POST_STALL_GAP_DEG + 1e-9, POST_STALL_STEP_DEG),
                np.arange(90.0, hi_end + POST_STALL_GAP_DEG - 1e-9, -POST_STALL_STEP_DEG)[::-1]]
    cl_fp, cd_fp = _flat_plate(ext)
    a = np.radians(np.r_[alpha_deg, ext])
    order = np.argsort(a)
    a, cl_all, cd_all = a[order], np.r_[cl, cl_fp][order], np.r_[cd, cd_fp][order]
    cl_spline = make_smoothing_spline(a, cl_all, lam=SMOOTHING_LAMBDA_CL)
    cd_spline = make_smoothing_spline(a, cd_all, lam=SMOOTHING_LAMBDA_CD)
    return PolarModel(PiecewiseCubic.from_ppoly(PPoly.from_spline(cl_spline)),
                      PiecewiseCubic.from_ppoly(PPoly.from_spline(cd_spline)), source)


@functools.lru_cache(maxsize=16)
def _load_polar_cached(path: str, alpha_col: str, cl_col: str, cd_col: str,
                       kink_low_rad: float, kink_high_rad: float) -> PolarModel:
    a, cl, cd = _read_polar_csv(Path(path), alpha_col, cl_col, cd_col)
    return build_polar(a, cl, cd, kink_low_rad, kink_high_rad, source=path)


def load_polar(params: AeroParams, base_dir: Path | None = None) -> PolarModel:
    """The polar named (or pointed to) by the aircraft's aero section."""
    if params.polar in BUNDLED_POLARS:
        path = BUNDLED_POLARS[params.polar]
    else:
        path = Path(params.polar)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
    return _load_polar_cached(str(path), params.polar_alpha_column, params.polar_cl_column,
                              params.polar_cd_column, params.kink_low_rad, params.kink_high_rad)


def aero_model(params: AeroParams, base_dir: Path | None = None) -> AeroModel:
    """The scaled per-aircraft model from its aero section."""
    return AeroModel(load_polar(params, base_dir), params.aoa_scale, params.aoa_offset_rad,
                     params.cl_scale, params.cl_offset, params.cd_scale, params.cd_offset,
                     params.induced_drag_factor)
