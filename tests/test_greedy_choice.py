"""The greedy adversary's fast choice is the full scan's, index for index (issue 25).

``greedy_choice`` decides the riskiest candidate from Abramowitz–Stegun bounds of erfc when
they are far enough apart and computes erfc only for the candidates that can still win;
``greedy_choice_scan`` computes every candidate's risk (the definition, as at 0fd880c).  Both
must return the same index on every input: random boxes (half-lines, finite intervals, the
whole line) in 1–3 output dimensions, candidates dense enough that risks differ in the sixth
digit, exact ties (mirror-symmetric candidates, duplicated rows), risks that underflow, and
non-finite outputs.  The test also checks that each of the three paths ran (decided by the
bounds, computed with candidates skipped, every candidate computed), so that it cannot pass by
always taking the scan.
"""

from __future__ import annotations

import numpy as np
import pytest

from repro.core.adversaries import GreedyTables, greedy_choice, greedy_choice_scan, greedy_scratch

INF = np.inf


def tables(boxes_per_q, sig):
    """GreedyTables from a list (per DFA state) of lists of boxes ``(lo, hi)``."""
    qd = len(sig)
    width = max(1, max(len(b) for b in boxes_per_q))
    lo = np.full((len(boxes_per_q), width, qd), INF)
    hi = np.full((len(boxes_per_q), width, qd), -INF)
    n = np.zeros(len(boxes_per_q), np.int64)
    for q, boxes in enumerate(boxes_per_q):
        n[q] = len(boxes)
        for t, (a, b) in enumerate(boxes):
            lo[q, t], hi[q, t] = a, b
    return GreedyTables(np.zeros((1, 1)), lo, hi, n, np.asarray(sig, float))


def path(work) -> str:
    """Which path the last call took, from the sentinels set by :func:`choose` (see the module docstring)."""
    if np.isnan(work.dist).all():
        return "bounds"
    return "pruned" if not work.done.all() else "all"


def choose(mu_y, q, tab):
    """Both choices on one input; the fast one's path."""
    mu_y = np.ascontiguousarray(mu_y, float)
    work = greedy_scratch(tab, mu_y.shape[0])
    work.done[:] = True
    work.dist[:] = np.nan
    fast = greedy_choice(mu_y, q, tab, work)
    return fast, greedy_choice_scan(mu_y, q, tab), path(work)


def check(cases):
    """Every case agrees; the count of each path."""
    seen = {"bounds": 0, "pruned": 0, "all": 0}
    for mu_y, q, tab in cases:
        fast, scan, how = choose(mu_y, q, tab)
        assert fast == scan, (mu_y.tolist(), q, tab, how)
        seen[how] += 1
    return seen


def psi1_tables():
    """The quadrotor ψ1 tables: y ≤ −0.7 or y ≥ 0.7 is bad in q0, nothing in q1; σ_y = 0.02."""
    return tables([[([-INF], [-0.7]), ([0.7], [INF])], []], [0.02])


PSI1_W = np.array([-0.6, -0.55, -0.45, -0.35, -0.25, -0.15, -0.05, 0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.6])


def test_psi1_tables_every_regime():
    """ψ1's shape: 14 candidates 0.0013·w apart around states from deep inside to beyond the boxes."""
    tab = psi1_tables()
    rng = np.random.default_rng(1)
    y = np.concatenate([rng.normal(0, 0.07, 3000), rng.uniform(-0.9, 0.9, 3000), [0.0, 0.7, -0.7, 1e-9, -3e-12]])
    cases = [((yi + 0.0013 * PSI1_W)[:, None], 0, tab) for yi in y]
    cases += [((yi + 0.0013 * PSI1_W)[:, None], 1, tab) for yi in y[:50]]          # no bad box: the scan
    seen = check(cases)
    assert seen["bounds"] > 3000 and seen["pruned"] > 0 and seen["all"] >= 50, seen


def test_mirror_symmetric_candidates_tie_exactly():
    """μ and −μ have the same risk bit for bit under symmetric half-lines: the distance, then the index, decide."""
    tab = psi1_tables()
    rng = np.random.default_rng(2)
    cases = []
    for _ in range(400):
        half = rng.uniform(0, 0.8, rng.integers(1, 6))
        mu = np.concatenate([half, -half[::-1]]) if rng.random() < 0.5 else np.concatenate([-half, half])
        cases.append((mu[:, None], 0, tab))
        cases.append((np.repeat(mu, 2)[:, None], 0, tab))                            # duplicated rows too
    for mu_y, q, t in cases:
        fast, scan, _ = choose(mu_y, q, t)
        assert fast == scan


def test_dense_candidates_close_risks():
    """200 candidates within 10⁻⁴ of each other: the risks differ in the sixth digit, the bounds rarely decide."""
    tab = psi1_tables()
    rng = np.random.default_rng(3)
    cases = []
    for _ in range(300):
        centre = rng.uniform(-0.75, 0.75)
        mu = centre + np.sort(rng.uniform(-1e-4, 1e-4, 200))
        cases.append((mu[:, None], 0, tab))
        cases.append((rng.permutation(mu)[:, None], 0, tab))
    seen = check(cases)
    assert seen["pruned"] > 0, seen


def random_side(rng):
    kind = rng.integers(4)
    a, b = np.sort(rng.normal(0, 1, 2))
    if kind == 0:
        return -INF, b
    if kind == 1:
        return a, INF
    if kind == 2:
        return a, b
    return -INF, INF


@pytest.mark.parametrize("qd", [1, 2, 3])
def test_random_boxes_and_outputs(qd):
    """Random bad boxes (each side a half-line, an interval or the whole line), σ and candidates."""
    rng = np.random.default_rng(10 + qd)
    cases = []
    for _ in range(1500):
        nb = int(rng.integers(1, 4))
        boxes = []
        for _ in range(nb):
            sides = [random_side(rng) for _ in range(qd)]
            boxes.append(([s[0] for s in sides], [s[1] for s in sides]))
        sig = 10.0 ** rng.uniform(-3, 0.5, qd)
        tab = tables([boxes], sig)
        nc = int(rng.integers(2, 30))
        scale = 10.0 ** rng.uniform(-4, 0.7)
        mu = rng.normal(0, 1.5, qd)[None, :] + scale * rng.normal(0, 1, (nc, qd))
        if rng.random() < 0.1:
            mu[rng.integers(nc)] = mu[0]                                                # a duplicate row
        cases.append((mu, 0, tab))
    seen = check(cases)
    assert min(seen.values()) > 0, seen


def test_underflow_and_non_finite_inputs_take_the_scan():
    """Risks that all underflow, NaN or infinite outputs, σ = 0 or ∞, an empty box: the scan's index."""
    tab = psi1_tables()
    far = np.linspace(-0.1, 0.1, 14)[:, None] * 1e-3                                   # risk e^{-600} and less
    tiny = tables([[([-INF], [-0.7]), ([0.7], [INF])]], [1e-4])
    cases = [(far, 0, tiny), (far + 0.3, 0, tiny), (far - 0.3, 0, tiny)]
    for bad in (np.nan, INF, -INF):
        mu = (0.65 + 0.0013 * PSI1_W)[:, None].copy()
        mu[3, 0] = bad
        cases.append((mu, 0, tab))
    for sig in (0.0, INF, 1e-320):
        cases.append(((0.69 + 0.01 * PSI1_W)[:, None], 0, tables([[([-INF], [-0.7]), ([0.7], [INF])]], [sig])))
    cases.append(((0.5 + 0.01 * PSI1_W)[:, None], 0, tables([[([0.7], [0.6]), ([0.7], [INF])]], [0.02])))
    for mu_y, q, t in cases:
        fast, scan, _ = choose(mu_y, q, t)
        assert fast == scan, (mu_y.ravel(), t.sig_y)


def test_factor_bounds_bracket_the_float_factor():
    """The bounds the choice rests on: log L ≤ log P ≤ log U for each factor P of the risk, as floats.

    P is :func:`_gauss_interval`'s float value; U = e^{g − x_lo²} with g at x_lo itself (the
    smallest argument of a one-candidate set), L from ``_tail_log_lower`` at x_hi.  The 10⁻⁹ slack
    is the rounding the choice's margin of 10⁻⁶ absorbs; the A&S gap between U and L is ≥ 10⁻⁵
    here, so a lower bound that is really an upper one fails.
    """
    from repro.core.adversaries import (_DOWN, _FOUR_OVER_PI, _SQRT_PI, _UP, _gauss_interval, _tail_argument,
                                        _tail_log_lower, _tail_log_upper)

    rng = np.random.default_rng(5)
    checked = {"tail": 0, "other": 0}
    for _ in range(20000):
        sigma = float(10.0 ** rng.uniform(-3, 1))
        lo, hi = random_side(rng)
        edge = lo if np.isfinite(lo) else hi if np.isfinite(hi) else 0.0
        mu = float(edge + sigma * rng.normal(0, 1) * rng.choice([0.1, 1, 5, 20]))
        p = _gauss_interval(mu, sigma, lo, hi)
        if not p > 1e-290:
            continue
        inv = 1.0 / (np.sqrt(2.0) * sigma)
        xp = _tail_argument(mu, inv, lo, hi)
        x_lo = xp * _DOWN
        g = -np.log(_SQRT_PI * (x_lo + np.sqrt(x_lo * x_lo + _FOUR_OVER_PI))) if x_lo > 0 else 0.0
        upper = _tail_log_upper(x_lo, g)
        lower = _tail_log_lower(xp * _UP, lo, hi)
        assert lower - 1e-9 <= np.log(p) <= upper + 1e-9, (mu, sigma, lo, hi, p, lower, upper)
        checked["tail" if xp > 0 else "other"] += 1
    assert min(checked.values()) > 1000, checked
