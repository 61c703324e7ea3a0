"""Monte Carlo tests that can fail: Player II strategies against exact probabilities (issue 12).

With P_e = 100 % (the paper's cases) any guarantee passes, and so do a zeroed λ* table or
a greedy adversary that does nothing.  Here a 1-D game with a strong adversary gives
P_e between 0.3 and 0.9, and for each strategy the probability is also computed
*exactly*, by quadrature over the first noise sample (the pattern of ``exact_two_step``
in test_validation.py), from the definitions:

* ``worst_case``: w(k) = Ŵ[λ*_k(x̂(k), q(k), û(k))], with λ* an argmax (violation) or
  argmin (satisfaction) over ŵ of the operator's per-(û, ŵ) value recomputed by
  ``reference.py`` (the stored choice where it is optimal, the first optimum where it is
  not), held while x̂ = φ;
* ``greedy``: among Ŵ and the vertices of W, the w maximising the one-step probability
  that the output's letter leads to a bad DFA state (F for violation, states that cannot
  reach F for satisfaction), ties to the w whose predicted output is nearest the bad set.

The empirical P_e must contain the exact value in its Clopper–Pearson interval at level
1 − 1e-6 (the seed is fixed; a correct simulator fails with probability < 1e-6 whatever
the seed), and both strategies must come out below the uniform adversary by a margin.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr
from scipy.stats import beta, binom

from reference import ref_kernel_of, ref_operator_tables
from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.synthesis import synthesize
from repro.core.validation import clopper_pearson, monte_carlo
from repro.relation import Relation
from systems import reach_spec, stay_spec

SIGMA = 0.1
K_GAIN = -0.5
LEVEL = 1 - 1e-6
N_RUNS = 40_000


def cp_interval(k: int, n: int, level: float) -> tuple[float, float]:
    a = 1 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def build(spec):
    """x⁺ = x + u + w + 0.1 ς on [-1, 1] (cells 0.05), |û| ≤ 0.075, W = [-0.1, 0.1], Ŵ 4 points."""
    W = Box([-0.1], [0.1])
    g = Game(A=[[1.0]], B=[[1.0]], C=[[1.0]], D=[[1.0]], E=[[0.0]], F=[[0.0]], R=[[SIGMA]],
             U=Box([-1.0], [1.0]), W=W)
    ab = Abstraction(g, UniformGrid(Box([-1.0], [1.0]), [0.05]), input_points(Box([-0.1], [0.1]), 0.05, "u"),
                     input_points(W, 0.05, "w"))
    rel = Relation(M=np.eye(1), K=[[K_GAIN]], L=None, epsilon=0.05, delta=0.0)
    syn = synthesize(ab, spec, rel.epsilon, 0.0, progress=False)
    return g, ab, spec, rel, syn


def intervals_to(spec, q: int, targets: np.ndarray) -> list[tuple[float, float]]:
    """Output intervals whose letter moves q into one of ``targets`` (a mask over states)."""
    out = []
    for a, regions in enumerate(spec.labelling.regions):
        if targets[spec.dfa.delta[q, a]]:
            out += [(r.sides[0].lo, r.sides[0].hi) for r in regions if not r.empty]
    return out


def prob_in(mu, ivs) -> np.ndarray:
    return sum((ndtr((hi - mu) / SIGMA) - ndtr((lo - mu) / SIGMA) for lo, hi in ivs), np.zeros_like(mu))


def exact_probability(g, ab, spec, rel, syn, x0: float, adversary: str) -> float:
    """P{the DFA run on y(0..2) reaches F} for H = 2, by quadrature over ς(0)."""
    assert spec.horizon == 2
    sat = spec.problem == "satisfaction"
    dfa = spec.dfa
    acc = dfa.accepting_mask()
    bad = acc if not sat else ~dfa.can_reach_accepting()
    u_hat, w_hat = ab.u_hat[:, 0], ab.w_hat[:, 0]
    lam = []
    for k, t in enumerate(ref_operator_tables(ref_kernel_of(ab), ab.centers[:, 0], spec, rel.epsilon)[1]):
        # λ*_k: an argmin (argmax) of the reference values; the stored choice where it is one
        # (within 1e-9: near-ties may go either way), else the first reference optimum
        opt = t.min(axis=3) if sat else t.max(axis=3)
        stored = syn.adversary[k].astype(int)
        ok = np.abs(np.take_along_axis(t, stored[..., None], axis=3)[..., 0] - opt) <= 1e-9
        lam.append(np.where(ok, stored, t.argmin(axis=3) if sat else t.argmax(axis=3)))
    cands = np.unique(np.concatenate([w_hat, g.W.lo, g.W.hi]))
    u0_idx = int(np.argmin(np.abs(u_hat)))

    def letter(y):
        return spec.labelling.label(np.atleast_1d(y))

    def greedy(mu_free, q):
        """argmax over candidates of P{letter → bad}; ties to the smallest distance to the bad set."""
        best_w = np.full(mu_free.shape, np.nan)
        for qq in np.unique(q):
            sel = q == qq
            ivs = intervals_to(spec, int(qq), bad)
            risks = np.stack([prob_in(mu_free[sel] + c, ivs) for c in cands])
            dist = np.stack([np.min([np.maximum(np.maximum(lo - (mu_free[sel] + c), (mu_free[sel] + c) - hi), 0)
                                     for lo, hi in ivs] or [np.full(sel.sum(), np.inf)], axis=0) for c in cands])
            top = risks.max(axis=0)
            tied = risks == top
            pick = np.argmin(np.where(tied, dist, np.inf), axis=0)
            best_w[sel] = cands[pick]
        return best_w

    cell0 = int(ab.grid.locate([[x0]])[0])
    xh0 = ab.centers[cell0, 0]
    q0 = int(dfa.delta[dfa.initial, letter(x0)[0]])
    if acc[q0]:
        return 1.0
    ui0 = int(syn.policy[0, q0, cell0])
    u0 = K_GAIN * (x0 - xh0) + u_hat[ui0]
    if adversary == "worst_case":
        w0 = w_hat[lam[0][q0, cell0, ui0]]
    else:
        w0 = float(greedy(np.array([x0 + u0]), np.array([q0]))[0])
    wh0 = w_hat[np.argmin(np.abs(w_hat - w0))]                      # Π_w (first on ties)
    z = np.linspace(-10, 10, 1_000_001)                              # Riemann sum, error ≲ 1e-4
    wz = np.exp(-0.5 * z ** 2) / np.sqrt(2 * np.pi) * (z[1] - z[0])
    x1 = x0 + u0 + w0 + SIGMA * z
    q1 = dfa.delta[q0, letter(x1)]
    cell1 = ab.grid.locate((xh0 + u_hat[ui0] + wh0 + SIGMA * z)[:, None])   # the coupling
    inside = cell1 >= 0
    safe = np.where(inside, cell1, 0)
    ui1 = np.where(inside, syn.policy[1, q1, safe], u0_idx)
    xh1 = np.where(inside, ab.centers[safe, 0], x1)                  # φ: x̄ = x (P = I)
    u1 = K_GAIN * (x1 - xh1) + u_hat[ui1]
    if adversary == "worst_case":
        w1 = np.where(inside, w_hat[lam[1][q1, safe, ui1]], w0)      # held while x̂ = φ
    else:
        w1 = greedy(x1 + u1, q1)
    mu2 = x1 + u1 + w1
    p2 = np.zeros_like(z)
    for qq in np.unique(q1):
        sel = q1 == qq
        p2[sel] = prob_in(mu2[sel], intervals_to(spec, int(qq), acc))
    hit = np.where(acc[q1], 1.0, p2)
    return float(np.sum(wz * hit))


CASES = {
    # ψ1 in miniature: stay in [-0.3, 0.3] for two steps, starting near the edge
    "stay": (lambda: stay_spec(0.3, 2), 0.22),
    # ψ2 in miniature: reach [-0.1, 0.1] within two steps inside [-0.5, 0.5]
    "reach": (lambda: reach_spec(0.1, 0.5, 2), 0.15),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    make_spec, x0 = CASES[request.param]
    return (*build(make_spec()), x0)


def run(case, adversary):
    g, ab, spec, rel, syn, x0 = case
    return monte_carlo(g, ab, spec, rel, syn, None, [x0], n_runs=N_RUNS, seed=12, adversary=adversary,
                       executor="serial", latency_steps=0)


@pytest.mark.parametrize("adversary", ["worst_case", "greedy"])
def test_strategy_matches_exact_probability_and_beats_uniform(case, adversary):
    g, ab, spec, rel, syn, x0 = case
    hit = exact_probability(g, ab, spec, rel, syn, x0, adversary)
    exact = hit if spec.problem == "satisfaction" else 1 - hit
    res = run(case, adversary)
    lo, hi = cp_interval(res.successes, res.n_runs, LEVEL)
    assert lo <= exact <= hi, (adversary, exact, res.p, lo, hi)
    assert 0.3 < res.p < 0.9 and 0.3 < exact < 0.9
    uni = run(case, "uniform")
    u_lo, _ = cp_interval(uni.successes, uni.n_runs, LEVEL)
    assert hi < u_lo - 0.02, (adversary, res.p, uni.p)            # Player II's strategy matters
    assert res.input_faults == 0


def test_greedy_is_not_worst_case_here(case):
    """The two strategies differ on these systems, so each comparison above tests its own code."""
    g, ab, spec, rel, syn, x0 = case
    a = exact_probability(g, ab, spec, rel, syn, x0, "worst_case")
    b = exact_probability(g, ab, spec, rel, syn, x0, "greedy")
    assert abs(a - b) > 0.03


# ----------------------------------------------------------------------------- confidence intervals
@pytest.mark.parametrize("k,n", [(1, 10), (37, 100), (500, 1000), (9990, 10_000), (0, 50), (50, 50)])
def test_clopper_pearson_is_the_99_percent_interval(k, n):
    """The default level is 99 %: each end leaves α/2 = 0.005 of binomial tail (or is 0 / 1)."""
    lo, hi = clopper_pearson(k, n)
    if k > 0:
        assert binom.sf(k - 1, n, lo) == pytest.approx(0.005, rel=1e-6)      # P{X ≥ k | p = lo}
    else:
        assert lo == 0.0
    if k < n:
        assert binom.cdf(k, n, hi) == pytest.approx(0.005, rel=1e-6)         # P{X ≤ k | p = hi}
    else:
        assert hi == 1.0


def test_summary_interval_is_the_99_percent_interval(case):
    res = run(case, "uniform")
    s = res.summary()
    k, n = res.successes, res.n_runs
    assert s["p"] == k / n
    assert binom.sf(k - 1, n, s["ci_low"]) == pytest.approx(0.005, rel=1e-6)
    assert binom.cdf(k, n, s["ci_high"]) == pytest.approx(0.005, rel=1e-6)
    assert res.interval() == (s["ci_low"], s["ci_high"])


def _two_sided(mu, sigma, lo, hi):
    """The greedy adversary's interval probability as first written (both erfc terms always), pinned."""
    import math
    if sigma <= 0.0:
        return 1.0 if lo <= mu <= hi else 0.0
    r2 = math.sqrt(2.0) * sigma
    a = (lo - mu) / r2
    b = (hi - mu) / r2
    if a > 0.0:
        return 0.5 * (math.erfc(a) - math.erfc(b))
    if b < 0.0:
        return 0.5 * (math.erfc(-b) - math.erfc(-a))
    return 1.0 - 0.5 * math.erfc(-a) - 0.5 * math.erfc(b)


def test_gauss_interval_on_half_lines_is_the_two_sided_formula_bit_for_bit():
    """One erfc on a half-line (the other is erfc(±∞) = 0): every value as the two-sided formula gives it."""
    from repro.core.adversaries import _gauss_interval

    rng = np.random.default_rng(7)
    bounds = [-np.inf, np.inf, -0.7, 0.7, 0.0, -1e-300, 5.0]
    mus = np.concatenate([rng.normal(0, 1, 300), rng.normal(0, 30, 100), [0.0, -0.7, 0.7, np.inf, -np.inf, np.nan]])
    for sigma in (0.0, 1e-3, 0.02, 1.0, 50.0, np.inf):
        for lo in bounds:
            for hi in bounds:
                for mu in mus:
                    mu = float(mu)          # Python floats: inf − inf is NaN without a warning
                    got, want = _gauss_interval(mu, sigma, lo, hi), _two_sided(mu, sigma, lo, hi)
                    assert (np.isnan(got) and np.isnan(want)) or got == want, (mu, sigma, lo, hi, got, want)
