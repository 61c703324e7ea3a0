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


# ---------------------------------------------------------------------------- the greedy choice
#: :func:`greedy_choice` decides a candidate from bounds only when they are this far apart in
#: log-risk, and only for risks of at least ``_RISK_FLOOR`` (far above the subnormal range, where
#: libm's relative accuracy would not hold); see its docstring.
_LOG_MARGIN = 1e-6
_RISK_FLOOR = 1e-290
_LOG_RISK_FLOOR = math.log(_RISK_FLOOR)
_SQRT_PI = math.sqrt(math.pi)
_FOUR_OVER_PI = 4.0 / math.pi
_LOG_HALF_LOW = math.log(0.4)        # a factor 1 − ½ erfc(b), b ≥ 0, is at least ½
_DOWN = 1.0 - 2.0 ** -50             # x' (1 ∓ 2⁻⁵⁰) brackets the float quotient x' approximates
_UP = 1.0 + 2.0 ** -50


class GreedyScratch(NamedTuple):
    """Work arrays of :func:`greedy_choice`, allocated once per block (see :func:`greedy_scratch`)."""

    inv_r2: np.ndarray  # (q,): fl(1 / fl(√2 σ_j)), the reciprocal of r2 in :func:`_gauss_interval`
    g: np.ndarray      # (n_b, q): log of the A&S 7.1.13 upper prefactor at the smallest tail argument
    l: np.ndarray      # (n_c, n_b): log upper bound of each box's product
    risk: np.ndarray   # (n_c,)
    dist: np.ndarray   # (n_c,)
    done: np.ndarray   # (n_c,) bool: evaluated exactly


@numba.njit(cache=True, error_model="numpy")
def greedy_scratch(tables, n_c):  # pragma: no cover - compiled
    """Work arrays of :func:`greedy_choice` for ``n_c`` candidates (σ = 0 gives 1/r2 = ∞: the scan)."""
    nb = tables.bad_lo.shape[1]
    qd = tables.bad_lo.shape[2]
    inv = np.empty(qd)
    for j in range(qd):
        inv[j] = 1.0 / (math.sqrt(2.0) * tables.sig_y[j])
    return GreedyScratch(inv, np.empty((nb, qd)), np.empty((n_c, nb)), np.empty(n_c), np.empty(n_c),
                         np.zeros(n_c, np.bool_))


@numba.njit(cache=True, inline="always")
def _candidate_risk(mu_y, c, q, bad_lo, bad_hi, bad_n, sig_y):  # pragma: no cover - compiled
    """Risk Σ_t Π_j P{lo ≤ N(μ_cj, σ_j²) ≤ hi} of candidate ``c`` and the distance of μ_c to the nearest bad box."""
    risk = 0.0
    dist = np.inf
    for t in range(bad_n[q]):
        pr = 1.0
        d2 = 0.0
        for j in range(mu_y.shape[1]):
            lo = bad_lo[q, t, j]
            hi = bad_hi[q, t, j]
            m = mu_y[c, j]
            pr *= _gauss_interval(m, sig_y[j], lo, hi)
            if m < lo:
                d2 += (lo - m) ** 2
            elif m > hi:
                d2 += (m - hi) ** 2
        risk += pr
        dd = math.sqrt(d2)
        if dd < dist:
            dist = dd
    return risk, dist


@numba.njit(cache=True)
def greedy_choice_scan(mu_y, q, tables):  # pragma: no cover - compiled
    """Index of the candidate whose predicted outputs ``mu_y[c]`` (n_c, q) maximise the one-step risk.

    The definition: every candidate's risk and distance, then the largest risk, ties to the
    smallest distance, then to the first candidate.  :func:`greedy_choice` returns the same index
    with far fewer erfc evaluations.
    """
    best = 0
    best_r = -1.0
    best_d = np.inf
    for c in range(mu_y.shape[0]):
        risk, dist = _candidate_risk(mu_y, c, q, tables.bad_lo, tables.bad_hi, tables.bad_n, tables.sig_y)
        if risk > best_r or (risk == best_r and dist < best_d):
            best = c
            best_r = risk
            best_d = dist
    return best


@numba.njit(cache=True, inline="always")
def _tail_argument(mu, inv_r2, lo, hi):  # pragma: no cover - compiled
    """x' ≈ the erfc argument x > 0 of :func:`_gauss_interval`'s tail branch, or a number ≤ 0 (no tail).

    For finite μ and r2 = √2 σ the branches of :func:`_gauss_interval` take ½ erfc(x) (a half-line),
    ½ (erfc(x) − erfc(x′)) ≤ ½ erfc(x) (a finite interval) with x = max((lo − μ)/r2, (μ − hi)/r2)
    > 0, and otherwise a factor 1 − … ≤ 1 (x ≤ 0); −((hi − μ)/r2) is (μ − hi)/r2 exactly.  Here the
    quotient is a product with ``inv_r2`` = fl(1/r2): x' = x (1 + θ), |θ| ≤ 3.1·2⁻⁵³, so
    x' (1 − 2⁻⁵⁰) ≤ x ≤ x' (1 + 2⁻⁵⁰) after rounding, and x' has the sign of x.
    """
    return max((lo - mu) * inv_r2, (mu - hi) * inv_r2)


@numba.njit(cache=True, inline="always")
def _tail_log_upper(x, g):  # pragma: no cover - compiled
    """log of the bound e^{−x² + g} of a tail factor with argument ≥ x > 0, or 0 (a factor ≤ 1) for x ≤ 0."""
    return g - x * x if x > 0.0 else 0.0


@numba.njit(cache=True, inline="always")
def _tail_log_lower(x, lo, hi):  # pragma: no cover - compiled
    """log of a lower bound of one factor whose erfc argument is at most x (x ≤ 0: no tail), or −∞.

    A half-line's tail ½ erfc(x): ≥ e^{−x²} / (√π (x + √(x² + 2))) (A&S 7.1.13); its other branch
    1 − ½ erfc(b), b ≥ 0: ≥ ½ > 0.4; the whole line: 1; a finite interval: no bound.
    """
    whole = lo == -math.inf and hi == math.inf
    half = (lo == -math.inf) != (hi == math.inf)
    out = -math.inf
    if whole:
        out = 0.0
    elif half and x > 0.0:
        out = -(x * x + math.log(_SQRT_PI * (x + math.sqrt(x * x + 2.0))))
    elif half:
        out = _LOG_HALF_LOW
    return out


@numba.njit(cache=True, inline="always")
def greedy_index(mu_y, q, bad_lo, bad_hi, bad_n, sig_y, inv_r2, g, lb, risks, dists, done):  # pragma: no cover
    """:func:`greedy_choice_scan`'s index, calling erfc only when bounds do not decide.

    The arrays are the fields of :class:`GreedyTables` and :class:`GreedyScratch`, passed one by
    one and used here without a helper that takes an array: in the kernel's loop an inlined
    helper's array arguments keep reference counts (atomic operations, shared between threads)
    unless the whole region is free of them.

    **Bounds.**  A tail factor of :func:`_gauss_interval` is ½ erfc(x), or ½ (erfc(x) − erfc(x′)) ≤
    ½ erfc(x), for x > 0 (:func:`_tail_argument`); every other factor is at most 1.  For x ≥ m > 0,
    Abramowitz–Stegun 7.1.13 gives ½ erfc(x) ≤ e^{−x²} / (√π (x + √(x² + 4/π))) ≤ e^{−x² + g}
    with g = −log(√π (m + √(m² + 4/π))) (the prefactor decreases in x), m the smallest argument of
    the box side over the candidates.  So box t's product for candidate c is at most e^{l_ct},
    l_ct = Σ_j (g_tj − x_ctj²), and its risk at most e^{U_c}, U_c = l_max + Σ_{t≠max} e^{l_t − l_max}
    (log(1 + s) ≤ s; terms below e^{−50} are bounded by 2·10⁻²²).  The candidate ℓ with the largest
    l also gets a lower bound L_ℓ = max_t Σ_j (log of :func:`_tail_log_lower`).  Arguments are
    computed as x′ = (lo − μ)·fl(1/r2), which brackets the quotient of :func:`_gauss_interval`:
    x′(1 − 2⁻⁵⁰) ≤ x ≤ x′(1 + 2⁻⁵⁰).

    **Decision.**

    1. If L_ℓ ≥ log 10⁻²⁹⁰ and U_c + 2·10⁻⁶ < L_ℓ for every c ≠ ℓ, ℓ is the scan's index: its
       float risk exceeds every other's, so it wins without a tie.  (The float risks differ from the
       true ones by a relative 10⁻¹² at most — libm's erfc is accurate to a few ulps, the products
       and sums add an ulp each — plus an absolute 10⁻³⁰⁰ below the normal range, and the bounds'
       own rounding is below 10⁻⁹ wherever they are near log 10⁻²⁹⁰ or above.)
    2. Otherwise ℓ's risk r is computed exactly (the scan's floats), then every other candidate
       unless U_c + 10⁻⁶ < log r (r the largest exact risk so far): a skipped candidate's float risk
       is below r, so it can neither win nor tie, and the scan's rule (largest risk, then smallest
       distance, then first index) over the computed candidates is the scan's index.
    3. Every candidate is computed (the scan) when a predicted output, σ or 1/(√2 σ) is not finite,
       σ ≤ 0 or a box has lo > hi, and when ℓ's exact risk is below 10⁻²⁹⁰ (every risk underflows:
       the distance decides).
    """
    nc = mu_y.shape[0]
    qd = mu_y.shape[1]
    nb = bad_n[q]
    scan = nb == 0 or nc < 2
    for j in range(qd):
        r2 = math.sqrt(2.0) * sig_y[j]
        if not (0.0 < sig_y[j] < math.inf) or not (r2 < math.inf) or not (inv_r2[j] < math.inf):
            scan = True
        for c in range(nc):
            if not (-math.inf < mu_y[c, j] < math.inf):
                scan = True
        for t in range(nb):
            if not (bad_lo[q, t, j] <= bad_hi[q, t, j]):   # an empty (or NaN) box: no probabilities
                scan = True
    lead = 0
    best = -1
    if not scan:
        for t in range(nb):                    # g: the prefactor at the smallest argument
            for j in range(qd):
                m = math.inf
                for c in range(nc):
                    x = _tail_argument(mu_y[c, j], inv_r2[j], bad_lo[q, t, j], bad_hi[q, t, j]) * _DOWN
                    if x > 0.0 and x < m:
                        m = x
                g[t, j] = 0.0
                if m < math.inf:
                    g[t, j] = -math.log(_SQRT_PI * (m + math.sqrt(m * m + _FOUR_OVER_PI)))
        lead_l = -math.inf
        for c in range(nc):                    # l_ct, and ℓ
            top = -math.inf
            for t in range(nb):
                acc = 0.0
                for j in range(qd):
                    x = _tail_argument(mu_y[c, j], inv_r2[j], bad_lo[q, t, j], bad_hi[q, t, j]) * _DOWN
                    acc += _tail_log_upper(x, g[t, j])
                lb[c, t] = acc
                top = max(top, acc)
            if c == 0 or top > lead_l:
                lead = c
                lead_l = top
        low = -math.inf                        # L_ℓ
        for t in range(nb):
            acc = 0.0
            for j in range(qd):
                lo = bad_lo[q, t, j]
                hi = bad_hi[q, t, j]
                acc += _tail_log_lower(_tail_argument(mu_y[lead, j], inv_r2[j], lo, hi) * _UP, lo, hi)
            low = max(low, acc)
        for c in range(nc):                    # U_c, kept in risks[c] until c is computed
            top = -math.inf
            ti = 0
            for t in range(nb):
                if lb[c, t] > top:
                    top = lb[c, t]
                    ti = t
            bound = top
            if top > -math.inf:
                for t in range(nb):
                    if t != ti:
                        e = lb[c, t] - top
                        bound += math.exp(e) if e > -50.0 else 2e-22
            risks[c] = bound
        if low >= _LOG_RISK_FLOOR:
            best = lead
            for c in range(nc):
                if c != lead and not (risks[c] + 2.0 * _LOG_MARGIN < low):
                    best = -1
    if best < 0:                               # exact risks: ℓ first, then the others in order
        log_r = -math.inf
        for c in range(nc):
            done[c] = False
        for i in range(nc):
            c = lead if i == 0 else (i - 1 if i - 1 < lead else i)
            if scan or i == 0 or risks[c] + _LOG_MARGIN >= log_r:
                risk, dist = _candidate_risk(mu_y, c, q, bad_lo, bad_hi, bad_n, sig_y)
                risks[c] = risk
                dists[c] = dist
                done[c] = True
                if i == 0 and not (risk >= _RISK_FLOOR):
                    scan = True
                if not scan and math.log(risk) > log_r:
                    log_r = math.log(risk)
        best = 0                               # (as the scan starts: a NaN risk never wins)
        best_r = -1.0
        best_d = np.inf
        for c in range(nc):
            if done[c] and (risks[c] > best_r or (risks[c] == best_r and dists[c] < best_d)):
                best = c
                best_r = risks[c]
                best_d = dists[c]
    # every array argument is used once more after the branches, so that numba releases all of them
    # at this one point (a release inside a branch keeps the kernel's reference counts: see above)
    alive = (mu_y.shape[0] + bad_lo.shape[0] + bad_hi.shape[0] + bad_n.shape[0] + sig_y.shape[0] + inv_r2.shape[0]
             + g.shape[0] + lb.shape[0] + risks.shape[0] + dists.shape[0] + done.shape[0])
    return best if alive >= 0 else -1


@numba.njit(cache=True, error_model="numpy")
def greedy_choice(mu_y, q, tables, work):  # pragma: no cover - compiled
    """:func:`greedy_index` on a :class:`GreedyTables` and its :class:`GreedyScratch` (``greedy_scratch``)."""
    return greedy_index(mu_y, q, tables.bad_lo, tables.bad_hi, tables.bad_n, tables.sig_y, work.inv_r2, work.g,
                        work.l, work.risk, work.dist, work.done)
