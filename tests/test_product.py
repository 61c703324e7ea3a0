"""The sparse transition rows shared by the Storm and paynt products (repro.crosscheck.product).

They are checked against the dense kernel on tiny grids: every kept entry is
the dense kernel's entry, the exit mass is φ's column, and the dropped mass is
exactly what the dense kernel holds outside the kept cells.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from repro.core.abstraction import Abstraction, UniformGrid, band_truncation, input_points
from repro.core.models import Box, Game
from repro.crosscheck.product import band_transitions, estimate_entries, product_game, product_mdp
from systems import quadrotor_game, random_abstraction, reach_avoid_spec, tiny_quadrotor


def wide_noise_quadrotor() -> Abstraction:
    """σ = 0.5 cells on 20 × 20 cells: the band (half width 4) is narrower than the grid."""
    g = quadrotor_game()
    game = Game(A=g.A, B=g.B, C=g.C, D=g.D, E=[0, 0], F=[0, 0], R=np.eye(2) * 0.05, U=g.U, W=g.W,
                name="wide")
    grid = UniformGrid(Box([-1.0, -1.0], [1.0, 1.0]), [0.1, 0.1])
    return Abstraction(game, grid, input_points(Box([-0.12], [0.12]), 0.08, "u"),
                       input_points(Box([-0.6], [0.6]), 0.4, "w"))


@pytest.mark.parametrize("tolerance", [0.0, 1e-4])
@pytest.mark.parametrize("make", [tiny_quadrotor, wide_noise_quadrotor, lambda: random_abstraction(3, 2),
                                  lambda: random_abstraction(1, 1), lambda: random_abstraction(5, 3)])
def test_rows_match_dense_kernel(make, tolerance):
    abstraction = make()
    T = band_transitions(abstraction, tolerance)
    dense = abstraction.dense_kernel()                       # (n_x, n_u, n_w, n_x + 1)
    kept = T.dense()
    mask = kept > 0
    np.testing.assert_allclose(kept[mask], dense[..., :-1][mask], rtol=1e-13, atol=0)
    np.testing.assert_allclose(T.exit, dense[..., -1].ravel(), rtol=1e-12, atol=1e-15)
    outside_kept = np.where(mask, 0.0, dense[..., :-1]).sum(axis=-1).ravel()
    np.testing.assert_allclose(T.dropped, outside_kept, rtol=1e-9, atol=1e-18)
    if tolerance == 0:   # only the band tails are dropped, within the truncation rule's bound
        rule = band_truncation(abstraction.grid, abstraction.sigma, abstraction.truncation_tolerance)
        assert T.dropped.max() <= rule.bound(range(abstraction.grid.dim)) <= abstraction.truncation_tolerance
    assert T.probs.min() >= tolerance
    assert np.abs(T.row_sums() - 1).max() <= 1e-12
    # columns increase within a row
    rows = np.repeat(np.arange(T.n_rows), np.diff(T.indptr))
    assert np.all(np.diff(T.cells)[np.diff(rows) == 0] > 0)


def test_band_rule_truncates_and_tail_is_bounded():
    """The band drops some in-region mass, at most Q(half·η/σ) per side and axis."""
    abstraction = wide_noise_quadrotor()
    T = band_transitions(abstraction)
    half = band_truncation(abstraction.grid, abstraction.sigma, abstraction.truncation_tolerance).half
    assert all(2 * h + 1 < n for h, n in zip(half, abstraction.grid.shape))
    assert T.dropped.max() > 0
    bound = sum(2 * norm.sf(h * e / s) for h, e, s in zip(half, abstraction.grid.eta, abstraction.sigma))
    assert T.dropped.max() <= bound
    assert np.abs(T.row_sums() - 1).max() <= 1e-12


def test_tolerance_moves_small_entries_to_dropped():
    abstraction = tiny_quadrotor()
    full, cut = band_transitions(abstraction), band_transitions(abstraction, tolerance=1e-6)
    assert cut.nnz < full.nnz
    assert cut.probs.min() >= 1e-6
    np.testing.assert_allclose(cut.row_sums(), 1.0, rtol=0, atol=1e-12)
    assert np.all(cut.dropped >= full.dropped)
    assert estimate_entries(abstraction, 1) >= full.nnz + full.n_rows


def test_products_are_distributions_with_increasing_columns():
    abstraction = tiny_quadrotor()
    spec = reach_avoid_spec(4, "violation")
    nbh = spec.neighbourhood(abstraction.game.output(abstraction.centers), 0.05)
    game = product_game(abstraction, spec, nbh)
    single_w = Abstraction(abstraction.game, abstraction.grid, abstraction.u_hat, np.zeros((1, 1)))
    for model in (game, product_mdp(single_w, spec)):
        rows = model.rows
        sums = np.bincount(rows, weights=model.vals, minlength=model.n_rows)
        assert np.abs(sums - 1).max() <= 1e-12
        assert np.all(np.diff(model.cols.astype(np.int64))[np.diff(rows) == 0] > 0)
        assert np.all(np.diff(model.row_groups) >= 1) and model.row_groups[-1] == model.n_rows
        assert model.goal[model.sink]  # violation: the failure sink is a goal state
    # Player II owns exactly the adversary and chooser layers
    n_one = abstraction.grid.size * spec.dfa.n_states
    assert not game.player[:n_one].any() and game.player[n_one:game.sink].all()
