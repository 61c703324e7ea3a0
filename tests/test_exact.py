"""The exact arithmetic the verifier decides with (repro.relation.exact), against independent answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flint import arb, fmpq
from scipy.special import chdtri

from repro.relation.exact import (
    ceil_bits,
    chi2_radius_upper,
    definiteness,
    float_above,
    lambda_max_upper,
    precision,
    q,
    qmat,
    upper_float,
)


@pytest.mark.parametrize("seed", range(8))
def test_definiteness_matches_the_spectrum_away_from_zero(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 7))
    A = rng.normal(size=(n, n))
    X = A @ A.T
    lam = np.linalg.eigvalsh(X)
    for shift in (lam[0] * (1 - 1e-6), lam[0] * (1 + 1e-6) + 1e-9):   # just PD, just indefinite
        Y = X - shift * np.eye(n)
        Y = 0.5 * (Y + Y.T)
        psd, pd = definiteness(qmat(Y))
        want = bool(np.linalg.eigvalsh(Y)[0] > 0)
        assert psd == pd == want


def test_semidefinite_and_nonsymmetric_matrices_exactly():
    v = np.array([[1.0, 2.0, 3.0]])
    assert definiteness(qmat(v.T @ v)) == (True, False)           # rank 1: PSD, not PD
    assert definiteness(qmat(-(v.T @ v))) == (False, False)
    assert definiteness(qmat([[0.0, 0.0], [0.0, 1.0]])) == (True, False)
    assert definiteness(qmat([[0.0, 1.0], [1.0, 1.0]])) == (False, False)   # zero pivot, nonzero column
    assert definiteness(qmat([[1.0, 0.0], [1e-300, 1.0]])) == (False, False)   # not exactly symmetric
    u = 2.0 ** -52                                    # determinants of one ulp: decided exactly
    assert definiteness(qmat([[1.0, 1.0], [1.0, 1.0 + u]])) == (True, True)          # det = u > 0
    assert definiteness(qmat([[1.0, 1.0 + u], [1.0 + u, 1.0]])) == (False, False)    # det = −2u − u² < 0


def test_rounding_helpers_are_exact():
    third = fmpq(1, 3)
    f = float_above(third)
    assert q(f) >= third and q(math.nextafter(f, -math.inf)) < third
    for x in (1e-300, 0.1, 1.0, 3.0e10):
        c = ceil_bits(x, 12)
        assert c >= x and math.frexp(c)[0] * 2 ** 12 == int(math.frexp(c)[0] * 2 ** 12)
        assert ceil_bits(c, 12) == c


def test_lambda_max_upper_is_a_certificate():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4))
    X = A @ A.T
    Y = np.eye(4) + 0.1 * np.diag(rng.uniform(size=4))
    guess = float(np.max(np.linalg.eigvals(np.linalg.solve(Y, X)).real))
    t = lambda_max_upper(qmat(0.5 * (X + X.T)), qmat(Y), guess)
    assert definiteness(t * qmat(Y) - qmat(0.5 * (X + X.T)))[0]
    assert float(t) >= guess and float(t) <= guess * (1 + 1e-9)
    with pytest.raises(ArithmeticError):
        lambda_max_upper(qmat(X), qmat(-np.eye(4)), guess)          # no t works for Y ≺ 0


@pytest.mark.parametrize("delta,d", [(1e-3, 1), (0.1, 2), (1e-9, 3), (0.3, 1)])
def test_the_chi2_radius_bound_is_above_the_quantile_and_tight(delta, d):
    with precision():
        c = chi2_radius_upper(delta, d, "sqrt")
        # P(χ²_d ≤ c²) ≥ 1 − δ, checked again in ball arithmetic
        assert (c * c / 2).gamma_lower(arb(d) / 2, regularized=1) >= arb(1) - arb(q(delta))
    assert upper_float(c) == pytest.approx(math.sqrt(chdtri(d, delta)), rel=1e-10)
    assert chi2_radius_upper(0.0, d, "sqrt") is None
