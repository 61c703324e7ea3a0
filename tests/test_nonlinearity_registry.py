"""The nonlinearity registry (``repro.core.models.NONLINEARITIES``) and every copy of φ pinned to it.

φ is written once per consumer that cannot call numpy: the compiled kernels (``_phi``, ``_slope``,
``_drift`` of :mod:`repro.core.controller`), the exported numpy-only runtime and the verifier's
ball arithmetic.  Each is checked here against the registry's ``fn`` for every registered φ, so a
new φ is one registry entry, its compiled twins, and nothing else to remember.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from flint import arb

from repro.core import controller as C
from repro.core.models import NONLINEARITIES, Box, Game
from repro.export import runtime as RT
from repro.relation.verify import arb_phi

NAMES = sorted(NONLINEARITIES)
Z = np.concatenate([np.linspace(-6, 6, 241), np.random.default_rng(0).normal(0, 3, 200), [0.0, 1e-300, -1e-12]])


def test_the_codes_are_distinct_and_the_registry_is_keyed_by_name():
    assert len({NONLINEARITIES[n].code for n in NAMES}) == len(NAMES)
    assert all(NONLINEARITIES[n].name == n for n in NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_slope_bounds_and_sup_hold_for_the_registered_function(name):
    """(φ(a) − φ(c))/(a − c) ∈ [b_lo, b_hi] (eq. (4.3)) and |φ(z)| ≤ min(sup, |z|), sampled."""
    phi = NONLINEARITIES[name]
    a, c = np.meshgrid(Z, Z)
    keep = np.abs(a - c) > 1e-6
    q = (phi.fn(a[keep]) - phi.fn(c[keep])) / (a[keep] - c[keep])
    lo, hi = phi.slope
    assert q.min() >= lo - 1e-9 and q.max() <= hi + 1e-9
    f = np.abs(phi.fn(Z))
    assert np.all(f <= phi.sup) and np.all(f <= np.abs(Z))


@pytest.mark.parametrize("name", NAMES)
def test_compiled_and_exported_phi_are_the_registry_function(name):
    phi = NONLINEARITIES[name]
    want = phi.fn(Z)
    compiled = np.array([C._phi(phi.code, float(z)) for z in Z])
    exported = np.array([RT._phi(phi.code, float(z)) for z in Z])
    assert np.array_equal(compiled, exported)                  # the same libm calls
    np.testing.assert_allclose(compiled, want, rtol=4e-16, atol=0)   # numpy's φ to an ulp or so


@pytest.mark.parametrize("name", NAMES)
def test_compiled_and_exported_slope_agree_and_stay_in_the_bounds(name):
    phi = NONLINEARITIES[name]
    lo, hi = phi.slope
    rng = np.random.default_rng(1)
    for _ in range(300):
        fpx = float(rng.normal(0, 2))
        fe = float(rng.choice([rng.normal(0, 2), rng.normal(0, 1e-6), 1e-17, 5e-324, -5e-324]))   # h = fe/2 = 0
        fx = fpx + fe
        b = C._slope(phi.code, fx, fpx, fe, lo, hi)
        assert b == RT._slope(phi.code, fx, fpx, fe, lo, hi)
        assert lo <= b <= hi
        if abs(fe) > 1e-3:
            assert b == pytest.approx((phi.fn(fx) - phi.fn(fpx)) / fe, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_ball_arithmetic_phi_contains_the_registry_function(name):
    fn, sup = arb_phi(name)
    assert sup == NONLINEARITIES[name].sup
    for z in Z[::7]:
        ball = fn(arb(float(z)))
        v = float(NONLINEARITIES[name].fn(z))
        assert ball.contains(arb(v)) or abs(float(ball.mid()) - v) <= 2 * math.ulp(abs(v) or 1e-300)


@pytest.mark.parametrize("name", NAMES)
def test_compiled_drift_is_game_mean_on_random_states(name):
    """The Monte Carlo's successor A x + B u + E φ(F x) + D w + c equals ``Game.mean`` to rounding."""
    rng = np.random.default_rng(2)
    game = Game(A=rng.normal(0, 0.5, (3, 3)), B=rng.normal(0, 1, (3, 2)), C=np.eye(3), D=rng.normal(0, 1, (3, 1)),
                E=rng.normal(0, 1, (3, 1)), F=rng.normal(0, 1, (1, 3)), R=np.eye(3) * 0.1, c=rng.normal(0, 1, 3),
                U=Box([-1, -1], [1, 1]), W=Box([-1], [1]), nonlinearity=name)
    dyn = C._dynamics(game, NONLINEARITIES[name].code)
    for _ in range(200):
        x, u, w = rng.normal(0, 3, 3), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 1)
        out = np.empty(3)
        C._drift(x, u, w, dyn, out)
        np.testing.assert_allclose(out, game.mean(x, u, w), rtol=1e-13, atol=1e-13)
