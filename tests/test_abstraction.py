"""The factorised transition operator against the dense kernel (brute force)."""

import numpy as np
import pytest

from reference import ref_means, ref_phi_mass, ref_sigma
from repro.core.abstraction import Abstraction, GaussianGridKernel, UniformGrid, input_points, shift_axes
from repro.core.models import Box, Game
from repro.errors import DimensionError, GridError, NoiseError
from systems import partial_band_1d, quadrotor_game, random_abstraction, tiny_quadrotor


def dense_expectation(ab: Abstraction, V: np.ndarray, v_phi: np.ndarray) -> np.ndarray:
    T = ab.dense_kernel()
    full = np.concatenate([V, v_phi[:, None]], axis=1)
    out = np.zeros((V.shape[0],) + T.shape[:3])
    for b in range(V.shape[0]):          # plain loops over the batch and the means
        for i in range(T.shape[0]):
            for u in range(T.shape[1]):
                for w in range(T.shape[2]):
                    out[b, i, u, w] = sum(T[i, u, w, j] * full[b, j] for j in range(T.shape[3]))
    return out


@pytest.mark.parametrize("make", [
    lambda: tiny_quadrotor(),
    lambda: random_abstraction(0, 1, nonlinear=True),
    lambda: random_abstraction(1, 2),
    lambda: random_abstraction(2, 2, nonlinear=True),
    lambda: random_abstraction(3, 3),
], ids=["quadrotor-shift", "1d-sin", "2d-dense", "2d-sin", "3d-dense"])
def test_kernel_matches_dense_brute_force(make):
    ab = make()
    rng = np.random.default_rng(7)
    V = rng.random((3, ab.grid.size))
    v_phi = rng.random(3)
    np.testing.assert_allclose(ab.expect(V, v_phi), dense_expectation(ab, V, v_phi), atol=1e-12, rtol=0)


def test_quadrotor_uses_the_shift_structure():
    ab = tiny_quadrotor()
    assert shift_axes(ab.game) == [0, 1]
    assert ab.kernel.steps[-1].sliding
    # one band per distinct rest: far fewer than one per mean
    assert ab.kernel.band_entries < ab.kernel.n_means * ab.kernel.steps[-1].probs.shape[1] / 4


def test_rows_are_probability_distributions():
    for ab in (tiny_quadrotor(), random_abstraction(4, 2, nonlinear=True), partial_band_1d()):
        T = ab.dense_kernel()
        assert np.all(T >= 0) and np.all(np.isfinite(T))
        np.testing.assert_allclose(T.sum(-1), 1.0, atol=1e-12)
        # the operator applied to V ≡ 1 (cells and φ) is 1: tail mass accounted to φ
        ones = ab.expect(np.ones((1, ab.grid.size)), np.ones(1))
        np.testing.assert_allclose(ones, 1.0, atol=1e-12)
        # the φ mass, of the dense kernel and of the fast path, is 1 − Π_k P{lo_k ≤ μ_k + σ_k ς ≤ hi_k}
        # from scipy.stats.norm at the means written out (tests/reference.py)
        want = ref_phi_mass(ab.grid, ref_means(ab.game, ab.centers, ab.u_hat, ab.w_hat), ref_sigma(ab.game))
        assert want.max() > 0.05 and want.min() < 0.01          # some rows leave the region, some barely
        np.testing.assert_allclose(T[..., -1], want, atol=1e-13, rtol=0)
        phi = ab.expect(np.zeros((1, ab.grid.size)), np.ones(1))[0]
        np.testing.assert_allclose(phi, want, atol=1e-10, rtol=0)      # the fast path may truncate


def test_far_outside_mass_goes_to_phi():
    grid = UniformGrid(Box([-0.1, -0.1], [0.1, 0.1]), [0.02, 0.02])
    kernel = GaussianGridKernel(grid, np.array([[5.0, 5.0], [0.0, 0.0]]), np.array([0.02, 0.02]))
    out = kernel.expect(np.ones((1, *grid.shape)), np.zeros(1))[0]
    assert out[0] == pytest.approx(0.0, abs=1e-300)
    assert kernel.phi_mass[0] == 1.0
    assert out[1] > 0.99


def test_grid_step_must_divide_region():
    with pytest.raises(GridError, match="does not divide"):
        UniformGrid(Box([-1.0], [1.0]), [0.3])
    grid = UniformGrid(Box([-0.7, -0.5], [0.7, 0.5]), [0.02, 0.02])
    assert grid.shape == (70, 50) and grid.size == 3500


def test_locate_half_open_cells_and_phi():
    grid = UniformGrid(Box([0.0], [1.0]), [0.25])
    idx = grid.locate(np.array([[0.0], [0.2499], [0.25], [1.0], [-0.01], [1.01]]))
    assert idx.tolist() == [0, 0, 1, 3, -1, -1]


def test_correlated_noise_is_refused():
    g = quadrotor_game()
    bad = Game(A=g.A, B=g.B, C=g.C, D=g.D, E=g.E, F=g.F, R=[[0.02, 0.01], [0.0, 0.02]], U=g.U, W=g.W)
    grid = UniformGrid(Box([-0.2, -0.2], [0.2, 0.2]), [0.04, 0.04])
    with pytest.raises(NoiseError, match="not diagonal"):
        Abstraction(bad, grid, np.zeros((1, 1)), np.zeros((1, 1)))


def test_dimension_mismatch_is_named():
    g = quadrotor_game()
    grid = UniformGrid(Box([-0.2], [0.2]), [0.04])
    with pytest.raises(DimensionError, match="grid has 1 axes"):
        Abstraction(g, grid, np.zeros((1, 1)), np.zeros((1, 1)))


def test_input_points_are_cell_centres():
    u = input_points(Box([-0.25], [0.25]), 0.02, "u")
    assert u.shape == (25, 1)
    np.testing.assert_allclose(u[[0, -1], 0], [-0.24, 0.24])
    w = input_points(Box([-0.6], [0.6]), 0.1, "w")
    assert w.shape == (12, 1)
    assert input_points(Box([0.0], [0.0]), None, "w").tolist() == [[0.0]]
