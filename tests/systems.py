"""Brute-force references of the tests; the systems they run on live in :mod:`repro.framework.testing`.

Every operator and backend must match the plain-loop references below on these.
"""

from __future__ import annotations

import numpy as np

from repro.core.abstraction import Abstraction
from repro.framework.testing import (  # noqa: F401
    partial_band_1d,
    partial_band_2d,
    partial_band_shift,
    quadrotor_game,
    random_abstraction,
    random_game,
    reach_avoid_spec,
    reach_spec,
    sequence_spec,
    stay_spec,
    tiny_quadrotor,
    twice_spec,
)
from repro.spec.automata import Spec


def brute_force_operator(abstraction: Abstraction, spec: Spec, eps: float, delta: float,
                         operator: str = "sound"):
    """The operators of Section 5 (and the sound variant) with the dense kernel and plain loops.

    ``operator="sound"``: V = max_û min_ŵ max(0, ΣVT̂ − δ − r) (satisfaction), min_û max_ŵ
    min(1, ΣVT̂ + δ + r) (violation) with r the kernel's rounding bound per step
    (``Abstraction.rounding_bound``), dead DFA states 0; ``"paper"``: (1 − δ)ΣVT̂ (+ δ), dead
    states of a violation spec 1 − (1 − δ)^n.  Leaving the region (φ) is failure in both:
    value 0 (satisfaction) or 1 (violation) for every q ∉ F.

    Returns V_H over (cells + φ) for every DFA state, shape (|Q|, n_x + 1), the
    policy of the first step, shape (|Q|, n_x), and the value of each input at
    the first step (after the adversary's reply), shape (|Q|, n_x, n_u).
    """
    T = abstraction.dense_kernel()                     # (n_x, n_u, n_w, n_x + 1)
    n_x, n_u, n_w, _ = T.shape
    dfa, lab = spec.dfa, spec.labelling
    nq = dfa.n_states
    y = abstraction.game.output(abstraction.centers)
    sat = spec.problem == "satisfaction"
    # states that can reach F (plain fixed point)
    reach = set(dfa.accepting)
    changed = True
    while changed:
        changed = False
        for q in range(nq):
            if q not in reach and any(int(dfa.delta[q, a]) in reach for a in range(len(lab.letters))):
                reach.add(q)
                changed = True
    dead = [q for q in range(nq) if q not in reach]
    # Q'_eps per (cell, current q)
    succ = []
    for j in range(n_x):
        near = lab.letters_near(y[j], eps)
        succ.append([{int(dfa.delta[q, a]) for a in range(len(lab.letters)) if near[a]} for q in range(nq)])
    fail = 0.0 if sat else 1.0
    V = np.zeros((nq, n_x + 1))
    for q in range(nq):
        V[q, n_x] = 1.0 if q in dfa.accepting else (0.0 if q in dead else fail)
    for q in dfa.accepting:
        V[q] = 1.0
    policy = np.zeros((nq, n_x), dtype=int)
    per_input = np.zeros((nq, n_x, n_u))
    dead_value = 0.0

    charge = delta + abstraction.rounding_bound    # the sound operator charges the rounding bound too

    def step_value(dot: float) -> float:
        if operator == "sound":
            return max(0.0, dot - charge) if sat else min(1.0, dot + charge)
        return (1 - delta) * dot if sat else (1 - delta) * dot + delta

    for _ in range(spec.horizon):
        if operator == "paper" and not sat:
            dead_value = (1 - delta) * dead_value + delta
        Vn = V.copy()
        for q in range(nq):
            if q in dfa.accepting:
                continue
            if q in dead:
                Vn[q, :n_x] = dead_value
                Vn[q, n_x] = dead_value
                continue
            eff = np.array([(min if sat else max)(V[qq, j] for qq in succ[j][q]) for j in range(n_x)]
                           + [fail])
            for i in range(n_x):
                best, best_u = None, 0
                for u in range(n_u):
                    inner = None
                    for w in range(n_w):
                        val = step_value(float(np.dot(T[i, u, w], eff)))
                        if inner is None or (val < inner if sat else val > inner):
                            inner = val
                    per_input[q, i, u] = inner
                    if best is None or (inner > best if sat else inner < best):
                        best, best_u = inner, u
                Vn[q, i] = best
                policy[q, i] = best_u
        V = Vn
    return V, policy, per_input
