"""The transition model against a reference written from scratch (issue 12).

``reference.py`` recomputes T̂(x̂' | x̂, û, ŵ) from the model's equations, σ from
R Rᵀ and ``scipy.stats.norm`` cell masses, sharing no code with
:mod:`repro.core.abstraction`.  Compared here:

* ``dense_kernel()`` entry by entry (no truncation there: only rounding differs);
* the fast operator ``expect`` on random value functions, within 1e-10 (the fast path
  may drop band tails of at most ~1e-12 per row);
* φ alone (V = 0, V(φ) = 1) and the constant 1;
* ``Game.step(x̂, û, ŵ, 0)`` against the written-out means;
* a Monte Carlo histogram of ``Game.step`` against T̂, with binomial bounds at a
  family-wise level of 1e-7 (a correct model fails them with probability < 1e-7 for
  any seed; the seed is fixed anyway).

Systems: the tiny full-band grids shared by the other tests, and grids with many cells
per σ (``partial_band_*``), where a row's mass covers a few cells of a long axis.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom, chi2

from reference import ref_centers, ref_kernel_of, ref_mean, ref_means, ref_sigma
from systems import partial_band_1d, partial_band_2d, partial_band_shift, random_abstraction, tiny_quadrotor

#: dense_kernel vs the reference: rounding only.  μ differs by ~1e-16 (another order of
#: summation) and moves a cell mass by up to 1e-16 times the density 1/(σ√(2π)) ≈ 100 at σ = 0.004.
EXACT = 1e-13
#: expectations of the fast path: the band truncation may drop ≤ ~1e-12 per row.
EXPECT_TOL = 1e-10

SYSTEMS = {
    "quadrotor-shift": tiny_quadrotor,
    "1d-sin": lambda: random_abstraction(0, 1, nonlinear=True),
    "2d-dense": lambda: random_abstraction(1, 2),
    "2d-sin": lambda: random_abstraction(2, 2, nonlinear=True),
    "3d-dense": lambda: random_abstraction(3, 3),
    "partial-1d-sin": partial_band_1d,
    "partial-2d-dense": lambda: partial_band_2d(3),
    "partial-2d-sin": lambda: partial_band_2d(5, nonlinear=True),
    "partial-2d-shift": partial_band_shift,
}
PARTIAL = [k for k in SYSTEMS if k.startswith("partial")]


@pytest.fixture(scope="module", params=sorted(SYSTEMS))
def system(request):
    ab = SYSTEMS[request.param]()
    return request.param, ab, ref_kernel_of(ab)


def test_partial_systems_have_bands_narrower_than_the_axes():
    """The premise of the partial-band systems: ±10σ covers less than half of every axis."""
    for name in PARTIAL:
        ab = SYSTEMS[name]()
        sigma = ref_sigma(ab.game)
        sides = ab.grid.box.hi - ab.grid.box.lo
        assert np.all(20 * sigma < 0.5 * sides), name
        assert ab.grid.size >= 200, name


def test_reference_grid_is_the_documented_one(system):
    _, ab, _ = system
    np.testing.assert_array_equal(ab.centers, ref_centers(ab.grid))


def test_dense_kernel_matches_reference(system):
    name, ab, T_ref = system
    T = ab.dense_kernel()
    assert T.shape == T_ref.shape
    np.testing.assert_allclose(T, T_ref, atol=EXACT, rtol=0)
    # not vacuous: rows spread over several cells and some mass leaves the region
    assert T_ref[..., :-1].max() < 0.999 and T_ref[..., -1].max() > 0.01, name


def test_expect_matches_reference(system):
    name, ab, T_ref = system
    rng = np.random.default_rng(12)
    V = rng.random((3, ab.grid.size))
    v_phi = rng.random(3)
    want = np.einsum("xuwj,bj->bxuw", T_ref, np.concatenate([V, v_phi[:, None]], axis=1))
    np.testing.assert_allclose(ab.expect(V, v_phi), want, atol=EXPECT_TOL, rtol=0)
    # φ alone, the cells alone and the constant 1
    zeros, ones = np.zeros((1, ab.grid.size)), np.ones((1, ab.grid.size))
    np.testing.assert_allclose(ab.expect(zeros, np.ones(1))[0], T_ref[..., -1], atol=EXPECT_TOL, rtol=0)
    np.testing.assert_allclose(ab.expect(ones, np.zeros(1))[0], T_ref[..., :-1].sum(-1), atol=EXPECT_TOL, rtol=0)
    np.testing.assert_allclose(ab.expect(ones, np.ones(1)), 1.0, atol=EXPECT_TOL, rtol=0)


def test_game_step_without_noise_is_the_reference_mean(system):
    _, ab, _ = system
    g = ab.game
    want = ref_means(g, ab.centers, ab.u_hat, ab.w_hat)
    for i in range(0, ab.grid.size, max(1, ab.grid.size // 25)):
        for iu, u in enumerate(ab.u_hat):
            for iw, w in enumerate(ab.w_hat):
                got = g.step(ab.centers[i], u, w, np.zeros(g.d))
                np.testing.assert_allclose(got, ref_mean(g, ab.centers[i], u, w), rtol=0, atol=1e-15)
                np.testing.assert_allclose(got, want[i, iu, iw], rtol=0, atol=1e-15)


# ----------------------------------------------------------------------------- Monte Carlo histogram
def histogram_bounds(counts: np.ndarray, p: np.ndarray, n: int, alpha: float) -> np.ndarray:
    """Cells whose count lies outside the two-sided binomial bounds (Bonferroni over cells)."""
    a = alpha / (2 * p.size)
    lo = binom.ppf(a, n, p)
    hi = binom.isf(a, n, p)
    return np.flatnonzero((counts < lo) | (counts > hi))


def spread_rows(T: np.ndarray, n_rows: int, n: int) -> list[tuple[int, int, int]]:
    """Rows (x̂, û, ŵ) with ≥ 4 cells expecting ≥ 50 of n hits; first the one with most mass to φ."""
    flat = T.reshape(-1, T.shape[-1])
    ok = (n * flat[:, :-1] >= 50).sum(axis=1) >= 4
    picks = [int(np.argmax(np.where(ok & (flat[:, -1] < 0.7), flat[:, -1], -1.0)))]
    picks += np.random.default_rng(5).choice(np.flatnonzero(ok), size=n_rows - 1, replace=False).tolist()
    return [tuple(int(v) for v in np.unravel_index(r, T.shape[:3])) for r in picks]


@pytest.mark.parametrize("make", [tiny_quadrotor, lambda: random_abstraction(2, 2, nonlinear=True),
                                  partial_band_shift, lambda: partial_band_2d(5, nonlinear=True)],
                         ids=["quadrotor-shift", "2d-sin", "partial-2d-shift", "partial-2d-sin"])
def test_monte_carlo_histogram_of_game_step(make):
    """Sample x' = Game.step(x̂, û, ŵ, ς), count cells (φ outside) and compare with T̂.

    Bounds: every cell's count within its two-sided binomial quantiles, and a chi-square
    test over the cells expecting ≥ 50 hits, each at a family-wise level of 1e-7.
    """
    ab = make()
    g = ab.game
    T = ab.dense_kernel()
    n = 400_000
    rng = np.random.default_rng(2024)
    alpha = 1e-7
    rows = spread_rows(T, 3, n)
    assert T[rows[0]][-1] > 0.05                  # some mass leaves the region
    for i, iu, iw in rows:
        x, u, w = ab.centers[i], ab.u_hat[iu], ab.w_hat[iw]
        xs = g.step(np.broadcast_to(x, (n, g.s)), np.broadcast_to(u, (n, g.m)),
                    np.broadcast_to(w, (n, g.p)), rng.standard_normal((n, g.d)))
        cells = ab.grid.locate(xs)
        counts = np.bincount(np.where(cells < 0, ab.grid.size, cells), minlength=ab.grid.size + 1)
        p = T[i, iu, iw]
        bad = histogram_bounds(counts, p, n, alpha / 2)
        assert bad.size == 0, (i, iu, iw, bad[:10], counts[bad[:10]], n * p[bad[:10]])
        big = n * p >= 50
        assert big.sum() >= 4, "the row must spread over several cells"
        obs = np.append(counts[big], counts[~big].sum())
        exp = np.append(n * p[big], n * p[~big].sum())
        keep = exp > 0
        stat = float(np.sum((obs[keep] - exp[keep]) ** 2 / exp[keep]))
        assert chi2.sf(stat, keep.sum() - 1) > alpha / 2, (i, iu, iw, stat)
