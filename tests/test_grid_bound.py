"""Tests of the grid-based baseline bound (paper Section 6.3, Table 5)."""

from __future__ import annotations

import numpy as np
import pytest

from repro.baselines import (
    dense_kernel_memory_gib,
    global_lipschitz_bound,
    global_lipschitz_constant,
    grid_bound_table,
    per_dimension_bound,
    required_eta,
)
from repro.baselines.grid_bound import (
    factor_lipschitz_constants,
    number_of_cells,
    per_dimension_constants,
    region_lengths_of,
)
from repro.errors import DimensionError, GridError, NoiseError
from repro.framework.testing import quadrotor_game

# ---- the quadrotor of Section 6.1 (model data, not results) ---------------
QUAD = quadrotor_game()
A_QUAD = QUAD.A
SIGMA_QUAD = np.diag(QUAD.R).copy()  # R = 0.4 dt I
ETA_QUAD = (0.02, 0.02)
N_INPUTS = 25 * 12  # |U^| * |W^|
PROPS = {
    "psi1": (region_lengths_of([(-0.7, 0.7), (-0.5, 0.5)]), 1200),
    "psi2": (region_lengths_of([(-1.0, 1.0), (-0.75, 0.75)]), 100),
    "psi3": (region_lengths_of([(-0.8, 0.8), (-0.55, 0.55)]), 40),
}

# ---- paper targets (Section 6.3 text and Table 5) --------------------------
PAPER_E = {"psi1": "3.586e+04", "psi2": "4.356e+03", "psi3": "1.345e+03"}
PAPER_ETA_1E6 = {"psi1": (0.492, 0.644), "psi2": (4.132, 5.166), "psi3": (12.915, 17.512)}
PAPER_MEM = {"psi1": "2.184e+19", "psi2": "2.207e+16", "psi3": "6.768e+13"}
NOTES_E_GLOBAL_PSI1 = "5.88e+05"

# The paper's psi2 row is one unit off in the last printed digit of e and of
# eta_1 (we get 4355.47 -> 4.355e3 and 4.13273 -> 4.133).  No single constant
# reconciles it with the psi1/psi3 rows (eta_1 of psi2 is exactly 8.4 times
# eta_1 of psi1 and 8.4/26.25 times eta_1 of psi3, whose printed digits pin it
# to [4.13264, 4.13296]), so these two are recorded as known mismatches: our
# own digits are asserted, and that they differ from the print.
OURS_E = {"psi2": "4.355e+03"}
OURS_ETA_1E6 = {"psi2": (4.133, 5.166)}


@pytest.fixture(scope="module")
def table():
    return grid_bound_table(A_QUAD, SIGMA_QUAD, ETA_QUAD, N_INPUTS, PROPS)


# ---- reproduction -----------------------------------------------------------
@pytest.mark.parametrize("name", ["psi1", "psi2", "psi3"])
def test_e_reproduces_paper(table, name):
    assert f"{table[name].e:.3e}" == OURS_E.get(name, PAPER_E[name])
    assert (f"{table[name].e:.3e}" == PAPER_E[name]) == (name not in OURS_E)


@pytest.mark.parametrize("name", ["psi1", "psi2", "psi3"])
def test_eta2_reproduces_paper(table, name):
    assert round(table[name].eta_required[1] * 1e6, 3) == PAPER_ETA_1E6[name][1]


@pytest.mark.parametrize("name", ["psi1", "psi2", "psi3"])
def test_eta1_reproduces_paper(table, name):
    ours = OURS_ETA_1E6.get(name, PAPER_ETA_1E6[name])[0]
    assert round(table[name].eta_required[0] * 1e6, 3) == ours
    assert (ours == PAPER_ETA_1E6[name][0]) == (name not in OURS_ETA_1E6)


@pytest.mark.parametrize("name", ["psi1", "psi2", "psi3"])
def test_memory_reproduces_paper(table, name):
    assert f"{table[name].memory_gib_required:.3e}" == PAPER_MEM[name]


def test_global_lipschitz_psi1_reproduces_notes(table):
    assert f"{table['psi1'].e_global:.2e}" == NOTES_E_GLOBAL_PSI1


#: the table at full digits, from the formulas of NOTES.md written out in notes_row (below)
FULL_DIGITS = {
    "psi1": dict(e=35860.06137373704, e_global=587886.3957395004,
                 eta=(4.919918278717256e-07, 6.437276252527249e-07), memory=2.183822696080855e19),
    "psi2": dict(e=4355.4730413445795, e_global=104979.7135249108,
                 eta=(4.132731354122494e-06, 5.165914192653117e-06), memory=2.2067602832604932e16),
    "psi3": dict(e=1345.3572283264366, e_global=24635.2394405124,
                 eta=(1.2914785481632794e-05, 1.7511573534417345e-05), memory=67683369911699.445),
}


def notes_row(lengths, horizon):
    """e, the global bound, the required η and its memory by the formulas of NOTES.md, by loops."""
    n = 2
    H = [[abs(A_QUAD[i, j]) * np.exp(-0.5) / (np.sqrt(2 * np.pi) * SIGMA_QUAD[i] ** 2) * lengths[i]
          for j in range(n)] for i in range(n)]
    e = horizon * sum(H[i][j] * ETA_QUAD[j] for i in range(n) for j in range(n))
    eta = tuple(1.0 / (n * horizon * sum(H[i][j] for i in range(n))) for j in range(n))
    cells = (lengths[0] / eta[0]) * (lengths[1] / eta[1])
    memory = cells ** 2 * N_INPUTS * 4 / 2 ** 30
    # Abate et al. (2010): e = N · h · L(X) · ‖η‖, h = ‖A‖₂ e^{-1/2} / ((2π) σ_min σ_1 σ_2)
    h = np.linalg.svd(A_QUAD, compute_uv=False)[0] * np.exp(-0.5) / (
        2 * np.pi * SIGMA_QUAD.min() * SIGMA_QUAD.prod())
    e_global = horizon * h * lengths[0] * lengths[1] * np.hypot(*ETA_QUAD)
    return dict(e=e, e_global=e_global, eta=eta, memory=memory)


@pytest.mark.parametrize("name", ["psi1", "psi2", "psi3"])
def test_table_against_formulas_written_out(table, name):
    lengths, horizon = PROPS[name]
    want = notes_row(lengths, horizon)
    row = table[name]
    for key, got in (("e", row.e), ("e_global", row.e_global), ("memory", row.memory_gib_required)):
        assert got == pytest.approx(want[key], rel=1e-12), key
        assert got == pytest.approx(FULL_DIGITS[name][key], rel=1e-12), key
    np.testing.assert_allclose(row.eta_required, want["eta"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(row.eta_required, FULL_DIGITS[name]["eta"], rtol=1e-12, atol=0)


# ---- properties of the per-dimension bound ---------------------------------
def _random_model(rng, n):
    A = rng.normal(size=(n, n))
    sigma = rng.uniform(0.05, 0.5, size=n)
    lengths = rng.uniform(0.5, 3.0, size=n)
    eta = rng.uniform(0.01, 0.1, size=n)
    return A, sigma, lengths, eta


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_e_is_linear_in_eta_and_horizon(n):
    rng = np.random.default_rng(n)
    A, sigma, lengths, eta = _random_model(rng, n)
    eta2 = rng.uniform(0.01, 0.1, size=n)
    e = per_dimension_bound(A, sigma, lengths, eta, 7)
    assert per_dimension_bound(A, sigma, lengths, 3.5 * eta, 7) == pytest.approx(3.5 * e)
    assert per_dimension_bound(A, sigma, lengths, eta + eta2, 7) == pytest.approx(
        e + per_dimension_bound(A, sigma, lengths, eta2, 7)
    )
    assert per_dimension_bound(A, sigma, lengths, eta, 21) == pytest.approx(3 * e)
    assert per_dimension_bound(A, sigma, lengths, eta, 0) == 0.0


def test_e_is_zero_when_A_is_zero():
    rng = np.random.default_rng(0)
    _, sigma, lengths, eta = _random_model(rng, 3)
    assert per_dimension_bound(np.zeros((3, 3)), sigma, lengths, eta, 50) == 0.0
    assert global_lipschitz_bound(np.zeros((3, 3)), sigma, lengths, eta, 50) == 0.0


def test_e_matches_explicit_double_sum():
    rng = np.random.default_rng(1)
    n = 3
    A, sigma, lengths, eta = _random_model(rng, n)
    N = 13
    total = 0.0
    for i in range(n):
        for j in range(n):
            h = abs(A[i, j]) * np.exp(-0.5) / (np.sqrt(2 * np.pi) * sigma[i] ** 2)
            total += h * lengths[i] * eta[j]
    assert per_dimension_bound(A, sigma, lengths, eta, N) == pytest.approx(N * total)


def test_factor_constant_is_sup_of_gaussian_derivative():
    sigma = np.array([0.3, 0.02])
    h = factor_lipschitz_constants(np.eye(2), sigma)
    for i, s in enumerate(sigma):
        z = np.linspace(-6 * s, 6 * s, 200_001)
        dphi = z / s**2 * np.exp(-(z**2) / (2 * s**2)) / (np.sqrt(2 * np.pi) * s)
        assert h[i, i] == pytest.approx(np.abs(dphi).max(), rel=1e-8)


def test_global_constant_is_sup_of_kernel_gradient():
    # sup_z ||Sigma^{-1} z|| phi_Sigma(z) on a fine grid, anisotropic noise
    sigma = np.array([0.2, 0.5])
    g = np.linspace(-3, 3, 1201)
    z1, z2 = np.meshgrid(g * sigma[0], g * sigma[1], indexing="ij")
    phi = np.exp(-0.5 * ((z1 / sigma[0]) ** 2 + (z2 / sigma[1]) ** 2)) / (
        2 * np.pi * sigma.prod()
    )
    grad = np.hypot(z1 / sigma[0] ** 2, z2 / sigma[1] ** 2) * phi
    assert global_lipschitz_constant(np.eye(2), sigma) == pytest.approx(grad.max(), rel=1e-5)
    A = np.array([[1.0, 0.3], [-0.2, 0.7]])
    assert global_lipschitz_constant(A, sigma) == pytest.approx(
        np.linalg.norm(A, 2) * grad.max(), rel=1e-5
    )


def test_global_bound_is_linear_in_eta_norm_and_horizon():
    rng = np.random.default_rng(2)
    A, sigma, lengths, eta = _random_model(rng, 2)
    e = global_lipschitz_bound(A, sigma, lengths, eta, 10)
    assert global_lipschitz_bound(A, sigma, lengths, 2 * eta, 10) == pytest.approx(2 * e)
    assert global_lipschitz_bound(A, sigma, lengths, eta, 30) == pytest.approx(3 * e)


# ---- required eta ------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3, 4])
@pytest.mark.parametrize("target", [1.0, 0.05])
def test_required_eta_meets_target(n, target):
    rng = np.random.default_rng(10 + n)
    A, sigma, lengths, _ = _random_model(rng, n)
    eta = required_eta(A, sigma, lengths, 25, target)
    assert per_dimension_bound(A, sigma, lengths, eta, 25) == pytest.approx(target, rel=1e-12)


def test_required_eta_meets_target_quadrotor():
    for lengths, horizon in PROPS.values():
        eta = required_eta(A_QUAD, SIGMA_QUAD, lengths, horizon)
        assert per_dimension_bound(A_QUAD, SIGMA_QUAD, lengths, eta, horizon) == pytest.approx(
            1.0, rel=1e-12
        )


@pytest.mark.parametrize("n", [2, 3])
def test_required_eta_minimises_cells(n):
    rng = np.random.default_rng(100 + n)
    A, sigma, lengths, _ = _random_model(rng, n)
    horizon, target = 30, 1.0
    eta_star = required_eta(A, sigma, lengths, horizon, target)
    best = number_of_cells(lengths, eta_star)
    cost = horizon * per_dimension_constants(A, sigma, lengths).sum(axis=0)
    # random feasible allocations on the constraint sum_j c_j eta_j = target
    shares = rng.dirichlet(np.ones(n), size=20_000)
    etas = shares * target / cost
    assert np.allclose(etas @ cost, target)
    cells = np.prod(lengths / etas, axis=1)
    assert np.all(cells >= best * (1 - 1e-12))
    # and small perturbations along the constraint are strictly worse
    for _ in range(50):
        d = rng.normal(size=n)
        d -= (d @ cost) / (cost @ cost) * cost  # tangent to the constraint
        eta = eta_star + 1e-3 * eta_star.min() * d / np.linalg.norm(d)
        assert number_of_cells(lengths, eta) > best


def test_required_eta_quadrotor_fewer_cells_than_random():
    lengths, horizon = PROPS["psi1"]
    eta_star = required_eta(A_QUAD, SIGMA_QUAD, lengths, horizon)
    cost = horizon * per_dimension_constants(A_QUAD, SIGMA_QUAD, lengths).sum(axis=0)
    rng = np.random.default_rng(7)
    shares = rng.dirichlet([1.0, 1.0], size=5000)
    cells = np.prod(lengths / (shares / cost), axis=1)
    assert cells.min() >= number_of_cells(lengths, eta_star) * (1 - 1e-12)


def test_required_eta_rejects_unconstrained_axis():
    A = np.array([[1.0, 0.0], [0.0, 0.0]])  # axis 1 never enters the bound
    with pytest.raises(GridError):
        required_eta(A, (0.1, 0.1), (1.0, 1.0), 10)


# ---- memory -------------------------------------------------------------------
def test_memory_formula():
    assert dense_kernel_memory_gib((1.0, 1.0), (0.5, 0.25), 3) == pytest.approx(
        8**2 * 3 * 4 / 2**30
    )
    assert dense_kernel_memory_gib((2.0,), (0.5,), 1) == pytest.approx(16 * 4 / 2**30)


# ---- input checking ----------------------------------------------------------
def test_input_errors():
    with pytest.raises(DimensionError):
        per_dimension_bound(np.ones((2, 3)), (1, 1), (1, 1), (0.1, 0.1), 1)
    with pytest.raises(DimensionError):
        per_dimension_bound(np.eye(2), (1, 1, 1), (1, 1), (0.1, 0.1), 1)
    with pytest.raises(NoiseError):
        per_dimension_bound(np.eye(2), (1, 0), (1, 1), (0.1, 0.1), 1)
    with pytest.raises(GridError):
        per_dimension_bound(np.eye(2), (1, 1), (1, 1), (0.1, 0.0), 1)
    with pytest.raises(GridError):
        region_lengths_of([(1.0, 0.0)])
