"""Bounded weighted least-squares control allocation, for 2 or 3 unknowns, on floats or batches.

    minimise  |gamma * Wv (G du - v)|^2 + |Wu (du - du_pref)|^2   subject to  lo <= du <= hi

``gamma`` multiplies the residual rows, so the objective weight of meeting v is gamma^2 (the
original implementation's ``gamma_sq`` was this gamma: its name misled). With Wu > 0 the problem
is strictly convex, so it has one solution even when G is rank deficient.

Solver: a primal active-set method on the normal equations (Härkegård's WLS, restated). From the
box midpoint with every control free, each iteration solves the free controls' equations exactly;
a step that would leave the box stops at the first bound and fixes that control there; a feasible
step is accepted and the fixed control with the most negative Lagrange multiplier is freed; it stops
when every multiplier is non-negative (the KKT conditions hold). For n <= 3 this terminates in a
few iterations and is exact to rounding. Every quantity is a separate float or (N,) array and the
2x2/3x3 systems are solved in closed form, so one code path serves one aircraft and a batch.

The original implementation's variant (feasibility slack 1.0 in radians, at most 10 iterations,
freeing every negative multiplier at once) is available through the arguments, as a reproduction
aid only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .backend import NUMPY

Matrix = Sequence[Sequence[Any]]
EXACT_MAX_ITERATIONS = 40
ANCHOR_FEASIBILITY_TOL = 1.0
ANCHOR_MAX_ITERATIONS = 10
MULTIPLIER_RTOL = 1e-12
COMPACT_FRACTION = 0.5    # batch: continue on the unfinished rows alone once they are this few


@dataclass
class WlsSolution:
    """du, each control's bound status (-1 lower, +1 upper, 0 free), iterations, KKT reached."""

    du: list[Any]
    status: list[Any]
    iterations: int
    converged: Any


def normal_equations(G: Matrix, v: Sequence[Any], wv: Sequence[float], wu: Sequence[float],
                     gamma: float, du_pref: Sequence[Any]) -> tuple[list[list[Any]], list[Any]]:
    """H = A'A and f = A'b for A = [gamma Wv G; Wu], b = [gamma Wv v; Wu du_pref]."""
    m, n = len(G), len(G[0])
    rw = [(gamma * wv[k]) ** 2 for k in range(m)]
    H: list[list[Any]] = [[None] * n for _ in range(n)]
    f: list[Any] = [None] * n
    for i in range(n):
        for j in range(i, n):
            h = rw[0] * G[0][i] * G[0][j]
            for k in range(1, m):
                h = h + rw[k] * G[k][i] * G[k][j]
            if i == j:
                h = h + wu[i] * wu[i]
            H[i][j] = h
            H[j][i] = h
        acc = rw[0] * G[0][i] * v[0]
        for k in range(1, m):
            acc = acc + rw[k] * G[k][i] * v[k]
        f[i] = acc + wu[i] * wu[i] * du_pref[i]
    return H, f


def _masked_solve(H: list[list[Any]], r: list[Any], free: list[Any], xp: Any) -> list[Any]:
    """p with H_FF p_F = r_F on the free controls and p = 0 on the fixed ones (closed form)."""
    n = len(r)
    if n == 2:
        a = xp.where(free[0], H[0][0], 1.0)
        d = xp.where(free[1], H[1][1], 1.0)
        b = xp.where(free[0] & free[1], H[0][1], 0.0)
        r0 = xp.where(free[0], r[0], 0.0)
        r1 = xp.where(free[1], r[1], 0.0)
        return list(_solve2(a, b, d, r0, r1))
    a = xp.where(free[0], H[0][0], 1.0)
    e = xp.where(free[1], H[1][1], 1.0)
    i_ = xp.where(free[2], H[2][2], 1.0)
    b = xp.where(free[0] & free[1], H[0][1], 0.0)
    c = xp.where(free[0] & free[2], H[0][2], 0.0)
    f = xp.where(free[1] & free[2], H[1][2], 0.0)
    r0 = xp.where(free[0], r[0], 0.0)
    r1 = xp.where(free[1], r[1], 0.0)
    r2 = xp.where(free[2], r[2], 0.0)
    return list(_solve3(a, b, c, e, f, i_, r0, r1, r2))


def _solve2(a: Any, b: Any, d: Any, r0: Any, r1: Any) -> tuple[Any, Any]:
    """[[a, b], [b, d]] p = r in closed form (floats or arrays alike)."""
    det = a * d - b * b
    return (d * r0 - b * r1) / det, (a * r1 - b * r0) / det


def _solve3(a: Any, b: Any, c: Any, e: Any, f: Any, i_: Any, r0: Any, r1: Any, r2: Any) -> tuple[Any, Any, Any]:
    """[[a, b, c], [b, e, f], [c, f, i]] p = r by cofactors (floats or arrays alike)."""
    A00 = e * i_ - f * f
    A01 = c * f - b * i_
    A02 = b * f - c * e
    A11 = a * i_ - c * c
    A12 = b * c - a * f
    A22 = a * e - b * b
    det = a * A00 + b * A01 + c * A02
    return ((A00 * r0 + A01 * r1 + A02 * r2) / det,
            (A01 * r0 + A11 * r1 + A12 * r2) / det,
            (A02 * r0 + A12 * r1 + A22 * r2) / det)


def _first_min(values: list[Any], xp: Any) -> list[Any]:
    """One-hot flags of the first smallest entry."""
    n = len(values)
    flags = []
    for i in range(n):
        is_min = True
        for j in range(n):
            if j < i:
                is_min = is_min & (values[i] < values[j])
            elif j > i:
                is_min = is_min & (values[i] <= values[j])
        flags.append(is_min)
    return flags


def solve_box_qp(H: list[list[Any]], f: list[Any], lo: list[Any], hi: list[Any], xp: Any = NUMPY, *,
                 feasibility_tol: float = 0.0, max_iterations: int = EXACT_MAX_ITERATIONS,
                 free_all_negative: bool = False, initial_status: list[Any] | None = None,
                 needed: Any = True, initial_x: list[Any] | None = None) -> WlsSolution:
    """Minimise 0.5 x'Hx - f'x subject to lo <= x <= hi (H symmetric positive definite).

    Rows of a batch where ``needed`` is false are not iterated (their answer is not used).

    ``initial_status`` warm-starts the active set (e.g. with the previous step's): the controls it
    fixes start at their bounds, the others at the box midpoint. The optimum is unique, so a warm
    start changes only how many iterations it takes.
    """
    n = len(f)
    if xp.name == "numpy" and initial_x is None:
        shape = _common_shape((*f, *lo, *hi))
        if len(shape) == 1:
            done0 = np.logical_not(needed) | np.zeros(shape, dtype=bool)
            xs, ss, its, dn = _box_qp_stacked(
                _stacked([h for row in H for h in row], shape).reshape((n, n) + shape), _stacked(f, shape),
                _stacked(lo, shape), _stacked(hi, shape), feasibility_tol, max_iterations, free_all_negative,
                None if initial_status is None else np.array(initial_status), done0, None,
                initial_status is not None)
            return WlsSolution(list(xs), list(ss), its, dn)
    x = [0.5 * (lo[i] + hi[i]) for i in range(n)]
    if initial_status is None:
        status: list[Any] = [xp.int_zeros(x[0]) for _ in range(n)]
    else:
        status = list(initial_status)
        x = [xp.where(status[i] < 0, lo[i], xp.where(status[i] > 0, hi[i], x[i])) for i in range(n)]
    if initial_x is not None:
        x = list(initial_x)
    done: Any = xp.logical_not(needed) | xp.falses(x[0])
    inf = float("inf")
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        if xp.name == "numpy" and (iterations > 1 or initial_x is None):
            pending = np.flatnonzero(np.logical_not(done))
            if 0 < len(pending) <= COMPACT_FRACTION * len(done):
                # Few rows still iterating: continue on those alone, then put them back.
                take = lambda a: a[pending]
                sub = solve_box_qp([[take(h) for h in row] for row in H], [take(a) for a in f],
                                   [take(a) for a in lo], [take(a) for a in hi], xp,
                                   feasibility_tol=feasibility_tol,
                                   max_iterations=max_iterations - iterations + 1,
                                   free_all_negative=free_all_negative, initial_x=[take(a) for a in x],
                                   initial_status=[take(a) for a in status])
                for i in range(n):
                    x[i] = x[i].copy()
                    x[i][pending] = sub.du[i]
                    status[i] = status[i].copy()
                    status[i][pending] = sub.status[i]
                done = done.copy()
                done[pending] = sub.converged
                iterations += sub.iterations - 1
                break
        g = [sum_row(H[i], x) - f[i] for i in range(n)]
        free = [status[i] == 0 for i in range(n)]
        p = _masked_solve(H, [-g[i] for i in range(n)], free, xp)
        xt = [x[i] + p[i] for i in range(n)]
        below = [free[i] & (xt[i] < lo[i] - feasibility_tol) for i in range(n)]
        above = [free[i] & (xt[i] > hi[i] + feasibility_tol) for i in range(n)]
        infeasible = below[0] | above[0]
        for i in range(1, n):
            infeasible = infeasible | below[i] | above[i]

        # Infeasible step: go as far as the first bound, fix that control there.
        frac = [xp.where(below[i], (lo[i] - x[i]) / xp.where(below[i], p[i], 1.0),
                         xp.where(above[i], (hi[i] - x[i]) / xp.where(above[i], p[i], 1.0), inf))
                for i in range(n)]
        frac = [xp.clip(fr, 0.0, 1.0) for fr in frac]
        blocking = _first_min(frac, xp)
        step = frac[0]
        for i in range(1, n):
            step = xp.minimum(step, frac[i])
        x_block = [xp.where(blocking[i], xp.where(below[i], lo[i], hi[i]), x[i] + step * p[i])
                   for i in range(n)]
        s_block = [xp.where(blocking[i], xp.where(below[i], -1, 1), status[i]) for i in range(n)]

        # Feasible step: accept it; free the fixed control whose multiplier is most negative.
        g_new = [g[i] + sum_row(H[i], p) for i in range(n)]
        lam = [xp.where(status[i] < 0, g_new[i], xp.where(status[i] > 0, -g_new[i], inf)) for i in range(n)]
        tol = [MULTIPLIER_RTOL * (1.0 + xp.abs(f[i]) + abs_row(H[i], xt, xp)) for i in range(n)]
        negative = [lam[i] < -tol[i] for i in range(n)]
        optimal = xp.logical_not(negative[0])
        for i in range(1, n):
            optimal = optimal & xp.logical_not(negative[i])
        release = negative if free_all_negative else [
            fl & ng for fl, ng in zip(_first_min(lam, xp), negative)]
        s_free = [xp.where(release[i], 0, status[i]) for i in range(n)]

        active = xp.logical_not(done)
        take_block = active & infeasible
        take_step = active & xp.logical_not(infeasible)
        x = [xp.where(take_block, x_block[i], xp.where(take_step, xt[i], x[i])) for i in range(n)]
        status = [xp.where(take_block, s_block[i], xp.where(take_step, s_free[i], status[i]))
                  for i in range(n)]
        done = done | (take_step & optimal)
        if xp.all(done):
            break
    return WlsSolution(x, status, iterations, done)


def _stacked(values: Sequence[Any], shape: tuple[int, ...]) -> np.ndarray:
    """(len(values),) + shape float array holding the values (a scalar entry repeated)."""
    out = np.empty((len(values),) + shape)
    for i, value in enumerate(values):
        out[i] = value
    return out


def _common_shape(values: Sequence[Any]) -> tuple[int, ...]:
    shapes = {np.shape(a) for a in values}
    return shapes.pop() if len(shapes) == 1 else np.broadcast_shapes(*shapes)


def _weights(values: Sequence[Any], shape: tuple[int, ...]) -> np.ndarray:
    """Per-equation weights as a (k, 1) column, or as a (k, N) stack where one is per row."""
    if all(isinstance(w, float) for w in values):
        return np.array(values)[:, None]
    return _stacked(values, shape)


def _normal_equations_stacked(G: Matrix, v: Sequence[Any], wv: Sequence[float], wu: Sequence[float],
                              gamma: float, du_pref: Sequence[Any], shape: tuple[int, ...]
                              ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`normal_equations` as (n, n, N) and (n, N) stacks: every entry the same sum of the same
    products, in the same order (the lower triangle copied from the upper, as there)."""
    m, n = len(G), len(G[0])
    rw = _weights([(gamma * wv[k]) ** 2 for k in range(m)], shape)[:, None]    # a weight may be per row
    Gs = _stacked([g for row in G for g in row], shape).reshape((m, n) + shape)
    rg = rw * Gs                                     # rw[k] * G[k][i]
    terms = rg[:, :, None] * Gs[:, None, :]           # (rw[k] * G[k][i]) * G[k][j]
    H = terms[0]
    for k in range(1, m):
        H = H + terms[k]
    for i in range(n):
        for j in range(i + 1, n):
            H[j, i] = H[i, j]
    wu2 = _weights([wu[i] * wu[i] for i in range(n)], shape)
    for i in range(n):
        H[i, i] += wu2[i]
    fv = rg * _stacked(v, shape)[:, None]             # (rw[k] * G[k][i]) * v[k]
    acc = fv[0]
    for k in range(1, m):
        acc = acc + fv[k]
    return H, acc + wu2 * _stacked(du_pref, shape)


def _masked_solve_stacked(H: np.ndarray, H_diag: np.ndarray, r: np.ndarray, free: np.ndarray,
                          out: np.ndarray) -> np.ndarray:
    """:func:`_masked_solve` on (n, N) stacks (the same operations, elementwise), into ``out``."""
    n = len(r)
    diag = np.where(free, H_diag, 1.0)
    rf = np.where(free, r, 0.0)
    if n == 2:
        a, d = diag
        b = np.where(free[0] & free[1], H[0, 1], 0.0)
        out[0], out[1] = _solve2(a, b, d, *rf)
        return out
    a, e, i_ = diag
    b = np.where(free[0] & free[1], H[0, 1], 0.0)
    c = np.where(free[0] & free[2], H[0, 2], 0.0)
    f = np.where(free[1] & free[2], H[1, 2], 0.0)
    out[0], out[1], out[2] = _solve3(a, b, c, e, f, i_, *rf)
    return out


_DIAG = {2: (np.arange(2), np.arange(2)), 3: (np.arange(3), np.arange(3))}


def _rows_dot(H: np.ndarray, x: np.ndarray) -> np.ndarray:
    """sum_row(H[i], x) for every i at once (the same sums, in the same order)."""
    acc = H[:, 0] * x[0]
    for j in range(1, len(x)):
        acc = acc + H[:, j] * x[j]
    return acc


def _rows_abs_dot(H: np.ndarray, x: np.ndarray) -> np.ndarray:
    """abs_row(H[i], x) for every i at once."""
    acc = np.abs(H[:, 0] * x[0])
    for j in range(1, len(x)):
        acc = acc + np.abs(H[:, j] * x[j])
    return acc


def _first_min_stacked(values: np.ndarray) -> np.ndarray:
    """:func:`_first_min` on an (n, N) stack: the same comparisons, as an (n, N) bool stack."""
    n = len(values)
    flags = np.empty(values.shape, dtype=bool)
    for i in range(n):
        is_min = None
        for j in range(n):
            if j != i:
                c = values[i] < values[j] if j < i else values[i] <= values[j]
                is_min = c if is_min is None else is_min & c
        flags[i] = is_min
    return flags


def _any_row(flags: np.ndarray) -> np.ndarray:
    """Whether any of the n rows is set, per column (cheaper than np.any(axis=0) at these sizes)."""
    acc = flags[0]
    for i in range(1, len(flags)):
        acc = acc | flags[i]
    return acc


def _box_qp_stacked(H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, feasibility_tol: float,
                    max_iterations: int, free_all_negative: bool, status: np.ndarray | None, done: np.ndarray,
                    initial_x: np.ndarray | None, initial_status_given: bool
                    ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """:func:`solve_box_qp` on numpy stacks — H (n, n, N), f, lo, hi (n, N) — one array operation
    per step for all n controls instead of one per control; every element sees the same floating-
    point operations in the same order, so the answer is the same to the bit."""
    n = len(f)
    if status is None:
        status = np.zeros(f.shape, dtype=int)
    if initial_x is not None:
        x = initial_x
    else:
        x = 0.5 * (lo + hi)
        if initial_status_given:
            x = np.where(status < 0, lo, np.where(status > 0, hi, x))
    lo_tol, hi_tol = lo - feasibility_tol, hi + feasibility_tol
    inf = float("inf")
    iterations = 0
    p = np.empty(f.shape)
    H_diag = None
    for iterations in range(1, max_iterations + 1):
        if iterations > 1 or initial_x is None:
            pending = np.flatnonzero(np.logical_not(done))
            if 0 < len(pending) <= COMPACT_FRACTION * len(done):
                # Few rows still iterating: continue on those alone, then put them back.
                sx, ss, sub_iterations, sdone = _box_qp_stacked(
                    H[..., pending], f[:, pending], lo[:, pending], hi[:, pending], feasibility_tol,
                    max_iterations - iterations + 1, free_all_negative, status[:, pending],
                    np.zeros(len(pending), dtype=bool), x[:, pending], True)
                x = x.copy()
                x[:, pending] = sx
                status = status.copy()
                status[:, pending] = ss
                done = done.copy()
                done[pending] = sdone
                iterations += sub_iterations - 1
                break
        g = _rows_dot(H, x) - f
        free = status == 0
        if H_diag is None:
            H_diag = H[_DIAG[n]]
        _masked_solve_stacked(H, H_diag, -g, free, p)
        xt = x + p
        below = free & (xt < lo_tol)
        above = free & (xt > hi_tol)
        infeasible = _any_row(below | above)

        # Infeasible step: go as far as the first bound, fix that control there.
        frac = np.where(below, (lo - x) / np.where(below, p, 1.0),
                        np.where(above, (hi - x) / np.where(above, p, 1.0), inf))
        frac = np.minimum(np.maximum(frac, 0.0), 1.0)
        blocking = _first_min_stacked(frac)
        step = frac[0]
        for i in range(1, n):
            step = np.minimum(step, frac[i])
        x_block = np.where(blocking, np.where(below, lo, hi), x + step * p)
        s_block = np.where(blocking, np.where(below, -1, 1), status)

        # Feasible step: accept it; free the fixed control whose multiplier is most negative.
        g_new = g + _rows_dot(H, p)
        lam = np.where(status < 0, g_new, np.where(status > 0, -g_new, inf))
        tol = MULTIPLIER_RTOL * (1.0 + np.abs(f) + _rows_abs_dot(H, xt))
        negative = lam < -tol
        optimal = np.logical_not(_any_row(negative))
        release = negative if free_all_negative else _first_min_stacked(lam) & negative
        s_free = np.where(release, 0, status)

        active = np.logical_not(done)
        take_block = active & infeasible
        take_step = active & np.logical_not(infeasible)
        x = np.where(take_block, x_block, np.where(take_step, xt, x))
        status = np.where(take_block, s_block, np.where(take_step, s_free, status))
        done = done | (take_step & optimal)
        if done.all():
            break
    return x, status, iterations, done


def sum_row(row: Sequence[Any], x: Sequence[Any]) -> Any:
    acc = row[0] * x[0]
    for j in range(1, len(x)):
        acc = acc + row[j] * x[j]
    return acc


def abs_row(row: Sequence[Any], x: Sequence[Any], xp: Any) -> Any:
    acc = xp.abs(row[0] * x[0])
    for j in range(1, len(x)):
        acc = acc + xp.abs(row[j] * x[j])
    return acc


def solve_wls(G: Matrix, v: Sequence[Any], wv: Sequence[float], wu: Sequence[float], gamma: float,
              du_pref: Sequence[Any], lo: Sequence[Any], hi: Sequence[Any], xp: Any = NUMPY, *,
              anchor: bool = False, initial_status: list[Any] | None = None,
              needed: Any = True) -> WlsSolution:
    """The allocation problem of the module docstring; ``anchor`` selects the original's solver
    (always cold-started, as the original was)."""
    n = len(G[0])
    shape = _common_shape((*lo, *hi, *v, *du_pref)) if xp.name == "numpy" else ()
    if len(shape) == 1:
        # the batch: the same arithmetic on (n, N) stacks, one array operation for all controls
        Hs, fs = _normal_equations_stacked(G, v, wv, wu, gamma, du_pref, shape)
        done0 = np.logical_not(needed) | np.zeros(shape, dtype=bool)
        if anchor:
            tol, iters, free_all, status = ANCHOR_FEASIBILITY_TOL, ANCHOR_MAX_ITERATIONS, True, None
        else:
            tol, iters, free_all, status = 0.0, EXACT_MAX_ITERATIONS, False, initial_status
        xs, ss, its, dn = _box_qp_stacked(Hs, fs, _stacked(lo, shape), _stacked(hi, shape), tol, iters, free_all,
                                          None if status is None else np.array(status), done0, None,
                                          status is not None)
        return WlsSolution(list(xs), list(ss), its, dn)
    H, f = normal_equations(G, v, wv, wu, gamma, du_pref)
    if anchor:
        return solve_box_qp(H, f, list(lo), list(hi), xp, feasibility_tol=ANCHOR_FEASIBILITY_TOL,
                            max_iterations=ANCHOR_MAX_ITERATIONS, free_all_negative=True, needed=needed)
    return solve_box_qp(H, f, list(lo), list(hi), xp, initial_status=initial_status, needed=needed)
