"""The bounded WLS allocator against scipy.optimize.lsq_linear on random problems with active bounds."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from saos_companion.control.allocation import solve_wls
from saos_companion.control.backend import NUMPY, SCALAR

GAMMA = 1000.0


def random_problems(rng, count, n, m):
    scale = rng.uniform(0.1, 20.0, (count, 1, 1))
    G = rng.normal(size=(count, m, n)) * scale
    v = rng.normal(size=(count, m)) * 5.0
    pref = rng.normal(size=(count, n)) * 0.5
    lo = -rng.uniform(0.01, 1.0, (count, n))
    hi = rng.uniform(0.01, 1.0, (count, n))
    wv = tuple(rng.uniform(0.5, 5.0, m))
    wu = tuple(rng.uniform(0.5, 3.0, n))
    return G, v, pref, lo, hi, wv, wu


def as_lists(G, v, pref, lo, hi):
    m, n = G.shape[1], G.shape[2]
    return ([[G[:, i, j] for j in range(n)] for i in range(m)], [v[:, i] for i in range(m)],
            [pref[:, j] for j in range(n)], [lo[:, j] for j in range(n)], [hi[:, j] for j in range(n)])


def reference_solution(G, v, pref, lo, hi, wv, wu):
    A = np.vstack([GAMMA * np.diag(wv) @ G, np.diag(wu)])
    b = np.concatenate([GAMMA * np.asarray(wv) * v, np.asarray(wu) * pref])
    res = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-15, lsmr_tol=None)
    return res, A, b


@pytest.mark.parametrize("n", [3, 2])
def test_matches_lsq_linear_on_random_bounded_problems(n):
    rng = np.random.default_rng(42 + n)
    count = 1600
    G, v, pref, lo, hi, wv, wu = random_problems(rng, count, n, n)
    Gl, vl, pl, lol, hil = as_lists(G, v, pref, lo, hi)
    sol = solve_wls(Gl, vl, wv, wu, GAMMA, pl, lol, hil, NUMPY)
    du = np.stack(sol.du, axis=-1)
    assert np.all(sol.converged)
    assert np.all(du >= lo) and np.all(du <= hi), "bounds violated"
    active = 0
    worst = 0.0
    for k in range(count):
        ref, A, b = reference_solution(G[k], v[k], pref[k], lo[k], hi[k], wv, wu)
        cost = np.sum((A @ du[k] - b) ** 2)
        cost_ref = np.sum((A @ ref.x - b) ** 2)
        worst = max(worst, (cost - cost_ref) / max(cost_ref, 1e-12))
        active += bool(np.any(ref.active_mask != 0))
        status = np.stack([s[k] for s in sol.status])
        np.testing.assert_array_equal(status, ref.active_mask)
    assert worst < 1e-8
    assert active >= 1000, "at least 1000 of the problems must have active bounds"


def test_scalar_backend_gives_the_batch_answer():
    rng = np.random.default_rng(7)
    G, v, pref, lo, hi, wv, wu = random_problems(rng, 200, 3, 3)
    batch = solve_wls(*[x for x in as_lists(G, v, pref, lo, hi)][:2], wv, wu, GAMMA,
                      *as_lists(G, v, pref, lo, hi)[2:], NUMPY)
    for k in range(200):
        one = solve_wls([[float(G[k, i, j]) for j in range(3)] for i in range(3)], list(map(float, v[k])),
                        wv, wu, GAMMA, list(map(float, pref[k])), list(map(float, lo[k])),
                        list(map(float, hi[k])), SCALAR)
        np.testing.assert_allclose(one.du, [d[k] for d in batch.du], rtol=1e-12, atol=1e-15)
        assert one.status == [int(s[k]) for s in batch.status]


def test_rank_deficient_effectiveness_gives_finite_bounded_answer():
    """xy variant at psi = 0 without drag: the pitch column has no x or y entry."""
    L = -9.81
    G = [[0.0, 0.0], [-L, 0.0]]          # rows x, y; columns roll, pitch
    for v in ([3.0, 0.5], [-2.0, -4.0], [0.0, 0.0]):
        sol = solve_wls(G, v, (1.0, 1.0), (1.0, 1.0), GAMMA, [0.1, -0.05], [-0.5, -0.3], [0.5, 0.2], SCALAR)
        assert all(np.isfinite(sol.du))
        assert -0.5 <= sol.du[0] <= 0.5 and -0.3 <= sol.du[1] <= 0.2
        assert sol.du[1] == pytest.approx(-0.05)   # pitch has no authority: it takes its preference
    zero = solve_wls([[0.0] * 3] * 3, [1.0, 2.0, 3.0], (1, 1, 1), (1, 1, 1), GAMMA, [0.0, 0.0, 0.0],
                     [-1.0] * 3, [1.0] * 3, SCALAR)
    assert zero.du == [0.0, 0.0, 0.0]


def test_anchor_solver_lets_controls_pass_their_bounds_by_its_tolerance():
    """The original's feasibility slack of 1.0: a control may end up to 1.0 beyond its bound."""
    G = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    v = [0.8, 0.1, -0.1]                 # roll wants 0.8 against a bound of 0.3
    lo, hi = [-0.3, -0.3, -0.3], [0.3, 0.3, 0.3]
    exact = solve_wls(G, v, (1, 1, 1), (1, 1, 1), GAMMA, [0, 0, 0], lo, hi, SCALAR)
    anchor = solve_wls(G, v, (1, 1, 1), (1, 1, 1), GAMMA, [0, 0, 0], lo, hi, SCALAR, anchor=True)
    assert exact.du[0] == pytest.approx(0.3) and exact.status[0] == 1
    assert anchor.du[0] == pytest.approx(0.8, abs=1e-5) and anchor.status[0] == 0
    np.testing.assert_allclose(anchor.du[1:], exact.du[1:], atol=1e-5)
