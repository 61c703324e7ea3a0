"""The robust operator of Haesaert and Soudjani (2021), eqs. (41)–(43) (paper Section 6.4).

The baseline of Section 6.4 and of Lemma 5.5 / Corollary 5.6, on the same
finite abstraction D̂ and with the same transition operator
(:meth:`repro.core.abstraction.Abstraction.expect`) as our operator
(:func:`repro.core.synthesis.synthesize`), so that the two computations differ only
in the Bellman operator::

    V_0(x̂, q)     = 0
    W_k(x̂', q')   = max{1_F(q'), V_k(x̂', q')}
    V_{k+1}(x̂, q) = L( max_û Σ_x̂' T̂(x̂'|x̂,û) · min_{q'∈τ̄(q,x̂')} W_k(x̂', q') − δ ),   L = clip_[0,1]
    S(x̂0)         = min_{q0'∈τ̄(q0,x̂0)} W_H(x̂0, q0')

with τ̄(q, x̂') = {τ(q, α) : α ∈ L(N_ε(ĥ(x̂')))} — exactly the set Q'_ε(x̂', q)
of our operator (:meth:`repro.spec.automata.Spec.neighbourhood`).  Eq. (41) is the
policy-evaluation form (û = ρ_{H−k−1}(x̂, q) given); eq. (42) takes the max over
û ∈ Û′ explicitly.  δ is subtracted after the max and the truncation is at 0.

Conventions (the same as ours, so that only the operator differs)
-----------------------------------------------------------------
* **Time indexing.**  V_k is the value with k steps to go: after n iterations
  the input chosen at iteration n+1 is the one applied at time H − n − 1, so
  ``policy[t]`` (t = 0, …, H−1) is ρ_t.  V_H is the value at time 0 and S is
  evaluated on V_H.  This is a fixed horizon H, not the iteration to
  convergence of the public implementations (SySCoRe).
* **φ** (the absorbing state for leaving the region) carries the letter
  ``spec.sink_letter`` and moves to φ with probability one.  The mass
  T̂(φ|x̂,û) is weighted with W_k(φ, τ(q, L(φ))) — as in our operator, φ's
  letter is exact (no ε-neighbourhood: it has no output) — and
  V_{k+1}(φ, q) = L(W_k(φ, τ(q, L(φ))) − δ).
* **Accepting states.**  V_k(·, q) for q ∈ F is iterated by the same formula;
  it only ever enters through W_k = max{1_F, V_k} = 1.
* **Adversary.**  The operator is for systems without a rational adversary
  (Ŵ = {0}).  If the abstraction has several ŵ the minimum over ŵ is taken
  (a robust reading, documented here; Section 6.4 has |Ŵ| = 1).
* The kernel is the one of our abstraction: no truncation of small Gaussian
  cell probabilities.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from repro.core.abstraction import Abstraction
from repro.core.synthesis import OperatorResult, neighbourhood_extreme
from repro.spec.automata import Spec

__all__ = ["HaesaertResult", "haesaert_operator", "haesaert_step", "effective_values"]


@dataclass(kw_only=True)
class HaesaertResult(OperatorResult):
    """Value functions of the Haesaert–Soudjani operator after H steps (an :class:`OperatorResult`).

    Attributes (besides :class:`~repro.core.synthesis.OperatorResult`'s)
    -----------------------------------------------------------------
    S
        S(x̂0) of eq. (43) for every start cell, shape ``(n_cells,)`` (q0 = the DFA's initial state).
    S_all
        min_{q'∈τ̄(q,x̂)} W_H(x̂, q') for every DFA state q taken as the start, shape ``(|Q|, n_cells)``
        (``S_all[dfa.initial] == S``).

    ``policy`` is the argmax (first index on ties), or the given policy when one was evaluated.
    """

    S: np.ndarray
    S_all: np.ndarray


def effective_values(V: np.ndarray, V_phi: np.ndarray, nbh: np.ndarray, accepting: np.ndarray,
                     phi_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """min_{q'∈τ̄(q,x̂')} max{1_F(q'), V(x̂',q')} on the cells and at φ.

    Parameters
    ----------
    V, V_phi
        Shapes ``(|Q|, n_cells)`` and ``(|Q|,)``.
    nbh
        τ̄ as a mask ``(n_cells, |Q|, |Q|)``.
    accepting
        1_F, shape ``(|Q|,)`` bool.
    phi_next
        τ(q, L(φ)), shape ``(|Q|,)``.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Shapes ``(|Q|, n_cells)`` and ``(|Q|,)``.
    """
    W = np.maximum(V, accepting[:, None].astype(float))
    W_phi = np.maximum(V_phi, accepting.astype(float))
    return neighbourhood_extreme(W, nbh, minimise=True), W_phi[phi_next]


def haesaert_step(abstraction: Abstraction, V_eff: np.ndarray, V_eff_phi: np.ndarray, delta: float,
                  policy_t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One application of eq. (41)/(42) to given effective values.

    Returns ``(V_next (|Q|, n_cells), V_next_phi (|Q|,), u_index (|Q|, n_cells))``.
    """
    E = abstraction.expect(V_eff, V_eff_phi).min(axis=3)       # (q, n_x, n_u): min over ŵ
    if policy_t is None:
        u_idx = np.argmax(E, axis=2)
    else:
        u_idx = np.asarray(policy_t, dtype=np.int64)
    best = np.take_along_axis(E, u_idx[..., None], axis=2)[..., 0]
    V_next = np.clip(best - delta, 0.0, 1.0)
    V_next_phi = np.clip(V_eff_phi - delta, 0.0, 1.0)
    return V_next, V_next_phi, u_idx


def haesaert_operator(abstraction: Abstraction, spec: Spec, epsilon: float, delta: float, *,
                      horizon: int | None = None, policy: np.ndarray | None = None) -> HaesaertResult:
    """Run the Haesaert–Soudjani operator for H steps and evaluate S (eq. (43)).

    Parameters
    ----------
    abstraction
        The finite abstraction D̂ (the same object our operator uses).
    spec
        The property; it must be a satisfaction problem (F = good prefixes), as in eq. (41).
    epsilon, delta
        ε of the relation (it sizes τ̄) and δ (subtracted at every step).
    horizon
        H; default ``spec.horizon``.
    policy
        A Markov policy ρ of shape ``(H, |Q|, n_cells)`` (indices into Û′) to evaluate
        (eq. (41)); None maximises over Û′ (eq. (42)).

    Returns
    -------
    HaesaertResult
    """
    if spec.problem != "satisfaction":
        raise ValueError("the Haesaert–Soudjani operator (41)–(43) is for satisfaction (co-safe) properties")
    t0 = time.perf_counter()
    dfa = spec.dfa
    H = int(spec.horizon if horizon is None else horizon)
    nq, n_x = dfa.n_states, abstraction.grid.size
    y_hat = abstraction.game.output(abstraction.centers)
    nbh = spec.neighbourhood(y_hat, epsilon)
    accepting = dfa.accepting_mask()
    phi_next = np.asarray(dfa.delta[:, spec.sink_letter])
    if policy is not None:
        policy = np.asarray(policy)
        if policy.shape != (H, nq, n_x):
            raise ValueError(f"policy has shape {policy.shape}, expected {(H, nq, n_x)}")

    V = np.zeros((nq, n_x))
    V_phi = np.zeros(nq)
    pol = np.zeros((H, nq, n_x), dtype=np.int16 if abstraction.u_hat.shape[0] < 2**15 else np.int32)
    for n in range(H):
        t = H - n - 1
        V_eff, V_eff_phi = effective_values(V, V_phi, nbh, accepting, phi_next)
        V, V_phi, u_idx = haesaert_step(abstraction, V_eff, V_eff_phi, delta,
                                        None if policy is None else policy[t])
        pol[t] = u_idx
    S_all, _ = effective_values(V, V_phi, nbh, accepting, phi_next)
    return HaesaertResult(V=V, V_phi=V_phi, S=S_all[dfa.initial].copy(), S_all=S_all, policy=pol,
                          epsilon=float(epsilon), delta=float(delta),
                          seconds=time.perf_counter() - t0,
                          meta={"horizon": H, "evaluated_policy": policy is not None})
