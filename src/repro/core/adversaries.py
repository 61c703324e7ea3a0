"""Player II's strategies in the closed-loop Monte Carlo (Section 6, Table 4).

``uniform``     w(k) i.i.d. uniform in W (the paper's setting);
``lo``, ``hi``  constant w = W.lo, resp. W.hi;
``extremes``    constant extremes, alternating by realisation: even realisations
                play W.lo, odd ones W.hi;
``worst_case``  the abstract λ* table: w(k) = Ŵ[λ*_k(x̂, q, û)] (held while x̂ = φ);
``greedy``      one-step risk maximisation: among Ŵ and the vertices of W, the w
                maximising P{C x(k+1) ∈ a set whose letter leads to a bad DFA state | x(k), u(k)}
                (bad = F for violation, the states from which F is unreachable for
                satisfaction).  The bad sets are boxes in R^q; the output noise C R ς is
                taken per coordinate (its marginal standard deviations), which is exact when
                C R Rᵀ Cᵀ is diagonal and a heuristic otherwise — the adversary only has to be
                strong, not optimal.  Ties (e.g. when every risk underflows) go to the w
                whose predicted output is nearest to the bad set.

A game without adversary (W = {0}) ignores the strategy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

#: Player II strategies of the compiled kernel.
ADVERSARY_CODES = {"none": 0, "uniform": 1, "lo": 2, "hi": 3, "extremes": 4,
                   "worst_case": 5, "greedy": 6}


class GreedyTables(NamedTuple):
    """What the greedy adversary needs: candidates, bad boxes per DFA state, output σ per coordinate."""

    cands: np.ndarray    # (n_c, p)
    bad_lo: np.ndarray   # (|Q|, n_b, q)
    bad_hi: np.ndarray   # (|Q|, n_b, q)
    bad_n: np.ndarray    # (|Q|,)
    sig_y: np.ndarray    # (q,)


def bad_states(spec) -> np.ndarray:
    """States Player II wants to reach: F for violation, the dead states (F unreachable) for satisfaction."""
    dfa = spec.dfa
    if spec.problem == "violation":
        return dfa.accepting_mask()
    return ~dfa.can_reach_accepting()


def bad_boxes(spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per DFA state q, the output boxes whose letter leads to a bad state: ``(lo, hi, n)``.

    ``lo``/``hi`` have shape (|Q|, n_b, q) (unused slots are empty boxes), ``n`` (|Q|,).
    """
    lab = spec.labelling
    bad = bad_states(spec)
    nq = spec.dfa.n_states
    per_q: list[list[tuple[list[float], list[float]]]] = []
    for q in range(nq):
        boxes = []
        if not bad[q]:
            for a, regions in enumerate(lab.regions):
                if bad[spec.dfa.delta[q, a]]:
                    for reg in regions:
                        if not reg.empty:
                            boxes.append(([s.lo for s in reg.sides], [s.hi for s in reg.sides]))
        per_q.append(boxes)
    width = max(1, max(len(v) for v in per_q))
    lo = np.full((nq, width, lab.q), np.inf)
    hi = np.full((nq, width, lab.q), -np.inf)
    n = np.zeros(nq, np.int64)
    for q, boxes in enumerate(per_q):
        n[q] = len(boxes)
        for t, (a, b) in enumerate(boxes):
            lo[q, t], hi[q, t] = a, b
    return lo, hi, n


def greedy_tables(game, abstraction, spec) -> GreedyTables:
    """The tables of the greedy adversary for a game, its abstraction (Ŵ) and a property."""
    cands = np.unique(np.vstack([abstraction.w_hat, game.W.vertices()]), axis=0)
    lo, hi, n = bad_boxes(spec)
    cov = game.C @ game.R @ game.R.T @ game.C.T
    return GreedyTables(np.ascontiguousarray(cands), lo, hi, n, np.sqrt(np.clip(np.diag(cov), 0.0, None)))


def empty_greedy_tables(p: int, q: int) -> GreedyTables:
    """Placeholder tables for strategies other than greedy (the kernel's argument types stay fixed)."""
    return GreedyTables(np.zeros((1, p)), np.zeros((1, 1, q)), np.zeros((1, 1, q)), np.zeros(1, np.int64),
                        np.ones(q))


@numba.njit(cache=True, inline="always")
def _gauss_interval(mu, sigma, lo, hi):  # pragma: no cover - compiled
    """P{lo ≤ N(μ, σ²) ≤ hi}, accurate in both tails (1 or 0 for σ = 0).

    A half-line (lo = −∞ or hi = +∞) takes one erfc: the other term, erfc(±∞) = 0 exactly, is
    dropped, which leaves every result bit for bit as the two-sided formula gives it
    (x − 0.0 = x); ``tests/test_adversaries_exact.py`` pins it to that formula.
    """
    if sigma <= 0.0:
        return 1.0 if lo <= mu <= hi else 0.0
    r2 = math.sqrt(2.0) * sigma
    finite = -math.inf < mu < math.inf and r2 < math.inf   # (else the two-sided formula: its NaN path)
    if finite and lo == -math.inf and hi != math.inf:
        b = (hi - mu) / r2
        if b < 0.0:
            return 0.5 * math.erfc(-b)
        return 1.0 - 0.5 * math.erfc(b)
    if finite and hi == math.inf and lo != -math.inf:
        a = (lo - mu) / r2
        if a > 0.0:
            return 0.5 * math.erfc(a)
        return 1.0 - 0.5 * math.erfc(-a)
    a = (lo - mu) / r2
    b = (hi - mu) / r2
    if a > 0.0:
        return 0.5 * (math.erfc(a) - math.erfc(b))
    if b < 0.0:
        return 0.5 * (math.erfc(-b) - math.erfc(-a))
    return 1.0 - 0.5 * math.erfc(-a) - 0.5 * math.erfc(b)


@numba.njit(cache=True)
def greedy_choice(mu_y, q, tables):  # pragma: no cover - compiled
    """Index of the candidate whose predicted outputs ``mu_y[c]`` (n_c, q) maximise the one-step risk."""
    best = 0
    best_r = -1.0
    best_d = np.inf
    for c in range(mu_y.shape[0]):
        risk = 0.0
        dist = np.inf
        for t in range(tables.bad_n[q]):
            pr = 1.0
            d2 = 0.0
            for j in range(mu_y.shape[1]):
                lo = tables.bad_lo[q, t, j]
                hi = tables.bad_hi[q, t, j]
                m = mu_y[c, j]
                pr *= _gauss_interval(m, tables.sig_y[j], lo, hi)
                if m < lo:
                    d2 += (lo - m) ** 2
                elif m > hi:
                    d2 += (m - hi) ** 2
            risk += pr
            dd = math.sqrt(d2)
            if dd < dist:
                dist = dd
        if risk > best_r or (risk == best_r and dist < best_d):
            best = c
            best_r = risk
            best_d = dist
    return best
