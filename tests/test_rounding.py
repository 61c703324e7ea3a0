"""The floating-point error of the certified arithmetic is bounded, in the sound direction (issue 21 §2).

The kernels that compute Σ V T̂ round in both directions (they are compiled with fastmath, which
reassociates sums).  The sound operator subtracts (satisfaction) or adds (violation) the per-step
bound ``Abstraction.rounding_bound``; here an exact evaluation in ball arithmetic (arb, 128 bits)
checks that bound on V ≡ 1, where the exact value of a row is a product of telescoped Gaussian
masses, and the assumption about scipy's ndtr that the bound rests on.
"""

from __future__ import annotations

import numpy as np
import pytest
from flint import arb, ctx
from scipy.special import ndtr

from repro.core.abstraction import NDTR_REL, U_ROUND
from repro.core.synthesis import synthesize
from repro.framework.testing import partial_band_2d, partial_band_shift, stay_spec, tiny_quadrotor


def _phi_exact(z: arb) -> arb:
    return (-z / arb(2).sqrt()).erfc() / 2


def test_ndtr_meets_the_accuracy_the_rounding_bound_assumes():
    """|ndtr(z) − Φ(z)| ≤ NDTR_REL(1 + z²)u·Φ(z) for z ≤ 0 and ≤ 4u for z > 0 (see NDTR_REL)."""
    rng = np.random.default_rng(7)
    z = np.concatenate([rng.uniform(-37.0, 0.0, 1500), rng.uniform(0.0, 8.3, 500), [-37.0, -20.0, -1.0, 0.0]])
    old = ctx.prec
    ctx.prec = 128
    try:
        for zi, fi in zip(z, ndtr(z)):
            ref = _phi_exact(arb(float(zi)))
            err = abs(arb(float(fi)) - ref)
            bound = NDTR_REL * (1 + zi * zi) * U_ROUND * ref + arb(2.0 ** -1070) if zi <= 0 else arb(4 * U_ROUND)
            assert err < bound, (zi, float(err.mid()))
    finally:
        ctx.prec = old


def _exact_in_region_mass(ab, row: int) -> arb:
    """T̂(region | x̂, û, ŵ) exactly: the Gaussian mass of the box, from the exact mean of the float data."""
    n_u, n_w = ab.u_hat.shape[0], ab.w_hat.shape[0]
    x, rest = divmod(row, n_u * n_w)
    u, w = divmod(rest, n_w)
    g = ab.game
    xc, uc, wc = ab.centers[x], ab.u_hat[u], ab.w_hat[w]
    total = arb(1)
    for k in range(g.s):                     # linear games here: μ = Ax̂ + Bû + Dŵ + c, exactly
        mu = sum((arb(float(g.A[k, j])) * arb(float(xc[j])) for j in range(g.s)), arb(0))
        mu += sum((arb(float(g.B[k, j])) * arb(float(uc[j])) for j in range(g.m)), arb(0))
        mu += sum((arb(float(g.D[k, j])) * arb(float(wc[j])) for j in range(g.p)), arb(0))
        mu += arb(float(np.ravel(g.c)[k]))
        sig = arb(float(ab.sigma[k]))
        a = (arb(float(ab.grid.box.lo[k])) - mu) / sig
        b = (arb(float(ab.grid.box.hi[k])) - mu) / sig
        total *= _phi_exact(b) - _phi_exact(a)
    return total


@pytest.mark.parametrize("make", [tiny_quadrotor, partial_band_shift, partial_band_2d],
                         ids=["quadrotor-shift", "partial-band-shift", "partial-band-dense"])
def test_certified_one_step_value_with_V_one_never_exceeds_the_exact_one(make):
    """V ≡ 1 on the cells: the exact row value is the in-region mass m (the kernel keeps all of it
    but at most ``dropped_mass_bound``), so E − bound ≤ m ≤ E + dropped + bound; with V(φ) = 1 the
    exact value is 1 and the certified sum never exceeds it (the issue's case: row sums of
    1 + 4.4e-16 before the bound)."""
    ab = make()
    bound, dropped = ab.rounding_bound, ab.dropped_mass_bound
    assert 0 < bound < 1e-10
    V = np.ones((1, ab.grid.size))
    E = ab.expect(V, np.zeros(1)).reshape(-1)
    E_all = ab.expect(V, np.ones(1)).reshape(-1)
    assert np.all(E_all - bound <= 1.0) and np.all(E_all + dropped + bound >= 1.0)
    rows = np.random.default_rng(0).choice(E.size, size=min(E.size, 60), replace=False)
    old = ctx.prec
    ctx.prec = 128
    try:
        for r in rows:
            exact = _exact_in_region_mass(ab, int(r))
            assert arb(float(E[r]) - bound) < exact, (int(r), float(exact.mid()), E[r])
            assert exact < arb(float(E[r]) + dropped + bound), (int(r), float(exact.mid()), E[r])
    finally:
        ctx.prec = old


def test_the_sound_operator_charges_the_rounding_bound_towards_the_safe_side():
    """One Bellman step with V ≡ 1 in-region: satisfaction subtracts, violation adds at least the bound."""
    ab = tiny_quadrotor()
    bound = ab.rounding_bound
    spec = stay_spec(10.0, 1)                  # every output is "safe": one step stays iff it stays in the region
    viol = synthesize(ab, spec, 0.0, 0.0, store_adversary=False)
    E_phi = ab.expect(np.zeros((1, ab.grid.size)), np.ones(1)).reshape(ab.grid.size, ab.u_hat.shape[0], -1)
    # violation value ≥ min_û max_ŵ (T̂(φ) + dropped) + bound: never below the exact exit probability
    raw = np.min(np.max(E_phi + ab.dropped_mass_bound, axis=2), axis=1)
    assert np.all(viol.V[0] >= raw + bound)
    assert viol.meta["rounding_bound_per_step"] == pytest.approx(bound)


def test_the_output_rounding_bound_covers_the_exact_outputs_of_the_cell_centres():
    """Q'_ε is sized around the exact ĥ(x̂) = Ĉx̂: the synthesis widens ε by ‖fl(Ĉx̂) − Ĉx̂‖, computed exactly."""
    from fractions import Fraction

    from repro.core.models import Box, Game

    g = Game(A=np.eye(2) * 0.5, B=np.eye(2), C=[[0.1, 0.2], [0.3, -0.7]], D=[[0.0], [0.0]], E=[0.0, 0.0],
             F=[0.0, 0.0], R=np.eye(2) * 0.1, U=Box([-1.0, -1.0], [1.0, 1.0]), W=Box([0.0], [0.0]))
    x = np.random.default_rng(0).uniform(-1, 1, (400, 2))
    bound = g.output_rounding(x)
    y = g.output(x)
    worst = max(sum((Fraction(float(y[i, k])) - sum(Fraction(float(g.C[k, j])) * Fraction(float(x[i, j]))
                                                      for j in range(2))) ** 2 for k in range(2)) for i in range(400))
    assert Fraction(bound) ** 2 >= worst and worst > 0
    assert tiny_quadrotor().game.output_rounding(tiny_quadrotor().centers) == 0.0     # C = [1, 0]: exact
