"""The stored policy ρ_k and adversary λ*_k against the operator's definition (issue 12).

For every time k, live DFA state q, cell x̂ and input û, λ*_k(x̂, q, û) must be the
argmin over ŵ (robust satisfaction) or the argmax (worst-case violation) of

    Σ_x̂' V_eff,k+1(x̂') T̂(x̂' | x̂, û, ŵ),

computed here by plain loops on the from-scratch kernel of ``reference.py``, with the
first index on ties.  Ties are built into the data: Ŵ lists some points twice, so
their values are bit-identical in any implementation and the first copy must win.
ρ_k(x̂, q) must attain the max (min) over û of the adversary's reply.

All at δ = 0, where the paper's (1 − δ) operator and the sound δ operator coincide.
"""

from __future__ import annotations

import numpy as np
import pytest

from reference import ref_kernel_of, ref_operator_tables
from repro.core.abstraction import Abstraction, input_points
from repro.core.models import Box
from repro.core.synthesis import synthesize
from systems import (
    partial_band_2d,
    partial_band_shift,
    random_abstraction,
    reach_avoid_spec,
    sequence_spec,
    stay_spec,
    tiny_quadrotor,
    twice_spec,
)

#: the engine's expectations may differ from the reference by ≤ 1e-10 (band truncation)
TOL = 1e-9


def with_duplicates(ab: Abstraction, w_hat: np.ndarray) -> Abstraction:
    """``ab`` with Ŵ = ``w_hat``, repeats included.  Every way in refuses a repeated point (Ŵ is a set:
    tests/test_point_sets.py); the engine's first-index rule on ties is tested here past that check."""
    import repro.core.abstraction as module

    check = module.distinct_points
    module.distinct_points = lambda *args: None
    try:
        return Abstraction(ab.game, ab.grid, ab.u_hat, np.asarray(w_hat, float))
    finally:
        module.distinct_points = check


def quad_w():
    w = input_points(Box([-0.6], [0.6]), 0.3, "w")                 # -0.45, -0.15, 0.15, 0.45
    return np.vstack([w, w[[2, 0]]])                               # 0.15 and -0.45 twice


CASES = {
    "quadrotor-sat": (lambda: with_duplicates(tiny_quadrotor(), quad_w()),
                      lambda: reach_avoid_spec(5, "satisfaction"), 0.02),
    "quadrotor-vio": (lambda: with_duplicates(tiny_quadrotor(), quad_w()),
                      lambda: reach_avoid_spec(5, "violation"), 0.03),
    "quadrotor-sequence": (lambda: with_duplicates(tiny_quadrotor(), quad_w()), lambda: sequence_spec(4), 0.0),
    "2d-sin-sat": (lambda: with_duplicates(random_abstraction(2, 2, nonlinear=True), [[-0.25], [0.25], [-0.25]]),
                   lambda: twice_spec(0.3, 0.8, 4), 0.05),
    "partial-2d-sin-vio": (lambda: with_duplicates(partial_band_2d(5, nonlinear=True),
                                                   [[0.25], [-0.25], [0.0], [0.25]]),
                           lambda: stay_spec(0.6, 3), 0.02),
    "partial-shift-vio": (lambda: with_duplicates(partial_band_shift(), [[-0.3], [0.3], [-0.3]]),
                          lambda: stay_spec(0.2, 4), 0.01),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_adversary_and_policy_are_the_operator_optima(case):
    make_ab, make_spec, eps = CASES[case]
    ab, spec = make_ab(), make_spec()
    sat = spec.problem == "satisfaction"
    res = synthesize(ab, spec, eps, 0.0)
    V_ref, tables = ref_operator_tables(ref_kernel_of(ab), ab.game.output(ab.centers).ravel(), spec, eps)
    np.testing.assert_allclose(res.V, V_ref[:, :-1], atol=TOL, rtol=0)
    w_hat = ab.w_hat
    # copies[w] = index of the first ŵ equal to ŵ[w]
    copies = np.array([int(np.flatnonzero(np.all(w_hat == w_hat[i], axis=1))[0]) for i in range(len(w_hat))])
    assert np.any(copies != np.arange(len(w_hat))), "the test data must contain ties"
    live = np.flatnonzero(spec.dfa.can_reach_accepting() & ~spec.dfa.accepting_mask())
    n_first, n_not_zero = 0, 0
    for k, table in enumerate(tables):
        for q in live:
            val = table[q]                                          # (n_x, n_u, n_w)
            opt = val.min(axis=2) if sat else val.max(axis=2)
            lam = res.adversary[k, q].astype(int)                   # (n_x, n_u)
            got = np.take_along_axis(val, lam[..., None], axis=2)[..., 0]
            np.testing.assert_allclose(got, opt, atol=TOL, rtol=0, err_msg=f"λ*_{k} value, q={q}")
            # first index on ties: among the optimal ŵ, when they are all copies of one
            # point the engine's values are equal bit for bit and the first copy must win
            near = np.abs(val - opt[..., None]) <= TOL               # (n_x, n_u, n_w)
            first = np.argmax(near, axis=2)
            exact_tie = np.all(~near | (copies[None, None, :] == copies[first][..., None]), axis=2)
            np.testing.assert_array_equal(lam[exact_tie], first[exact_tie], err_msg=f"λ*_{k} ties, q={q}")
            n_first += int(np.sum(exact_tie & (near.sum(axis=2) > 1)))
            n_not_zero += int(np.sum(lam != 0))
            # ρ_k attains the optimum over û of the adversary's reply
            best = opt.max(axis=1) if sat else opt.min(axis=1)
            chosen = np.take_along_axis(opt, res.policy[k, q].astype(int)[:, None], axis=1)[:, 0]
            np.testing.assert_allclose(chosen, best, atol=TOL, rtol=0, err_msg=f"ρ_{k}, q={q}")
    assert n_first > 0, "no tie exercised the first-index rule"
    assert n_not_zero > 0, "λ* ≡ 0 would pass: the data must need other ŵ"
