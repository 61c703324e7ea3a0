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

The operator is :data:`HAESAERT`, an instance of the protocol of :mod:`repro.core.operators`: it runs
the backward induction of :func:`repro.core.synthesis.synthesize` (the same kernel, saddle and
transform as ours, with L = clip_[0,1] and δ subtracted as the transform's offset) with its own value
convention — V_0 = 0, every DFA state updated, W_k = max{1_F, V_k} before each step, φ a DFA-labelled
state.  :func:`haesaert_operator` adds S of eq. (43).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from repro.core.abstraction import Abstraction
from repro.core.operators import BellmanOperator, ProductFacts, StepTransform
from repro.core.synthesis import OperatorResult, neighbourhood_extreme, synthesize
from repro.spec.automata import Spec

__all__ = ["HAESAERT", "HaesaertOperator", "HaesaertResult", "haesaert_operator", "effective_values"]


@dataclass(kw_only=True, frozen=True)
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


def _with_accepting(V: np.ndarray, V_phi: np.ndarray, accepting: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W = max{1_F(q'), V(x̂', q')} on the cells and at φ."""
    return np.maximum(V, accepting[:, None].astype(float)), np.maximum(V_phi, accepting.astype(float))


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
    W, W_phi = _with_accepting(V, V_phi, accepting)
    return neighbourhood_extreme(W, nbh, minimise=True), W_phi[phi_next]


@dataclass(frozen=True)
class HaesaertOperator(BellmanOperator):
    """L(Σ_x̂' T̂ · min_{q'∈τ̄} W_k − δ), W_k = max{1_F, V_k}, V_0 = 0: eqs. (41)–(42), satisfaction only.

    Its value convention (see :mod:`repro.core.operators`): every DFA state is updated (no dead
    rule), W_k = max{1_F, V_k} is the value before each step, and φ is the state labelled
    ``spec.sink_letter`` whose one successor is φ."""

    def transform(self, delta: float, rounding: float, satisfaction: bool) -> StepTransform:
        return StepTransform(1.0, -float(delta), False)           # L(· − δ): δ after the max, clip at 0

    def updated_states(self, product: ProductFacts) -> np.ndarray:
        return np.arange(product.accepting.size)

    def initial_values(self, product: ProductFacts) -> tuple[np.ndarray, np.ndarray]:
        nq = product.accepting.size
        return np.zeros((nq, product.n_cells)), np.zeros(nq)

    def values_before_step(self, V: np.ndarray, V_phi: np.ndarray, product: ProductFacts,
                           rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W, W_phi = _with_accepting(V, V_phi, product.accepting)
        return W, W_phi[product.sink_next[rows]]                 # φ's letter is exact: τ(q, L(φ))

    def values_after_step(self, V_rows: np.ndarray, V: np.ndarray, V_phi: np.ndarray, w_phi: np.ndarray | None,
                          product: ProductFacts, rows: np.ndarray, dead_value: float,
                          step: StepTransform) -> tuple[np.ndarray, np.ndarray]:
        V_new, V_phi_new = V.copy(), V_phi.copy()
        V_new[rows] = V_rows
        V_phi_new[rows] = step.apply(w_phi, product.satisfaction)   # φ moves to φ: V(φ, q) = L(w(φ, q) − δ)
        return V_new, V_phi_new


#: The Haesaert–Soudjani operator (a baseline: no certificate; the sound operator evaluates its policy).
HAESAERT = HaesaertOperator("haesaert", theorem="Haesaert & Soudjani (2021), eqs. (41)–(43)",
                            certificate=False, certified_by="sound", problems=("satisfaction",))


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

    Raises
    ------
    ConfigError
        For a violation problem (a ``ValueError``).
    DimensionError
        For a policy of the wrong shape or with indices outside Û′ (a ``ValueError``).
    """
    t0 = time.perf_counter()
    H = int(spec.horizon if horizon is None else horizon)
    res = synthesize(abstraction, spec if H == spec.horizon else replace(spec, horizon=H), epsilon, delta,
                     operator=HAESAERT, policy=policy, store_adversary=False, progress=False)
    dfa = spec.dfa
    nbh = spec.neighbourhood(abstraction.game.output(abstraction.centers), epsilon)
    S_all, _ = effective_values(res.V, res.V_phi, nbh, dfa.accepting_mask(), np.asarray(dfa.delta[:, spec.sink_letter]))
    return HaesaertResult(V=res.V, V_phi=res.V_phi, S=S_all[dfa.initial].copy(), S_all=S_all, policy=res.policy,
                          epsilon=float(epsilon), delta=float(delta), seconds=time.perf_counter() - t0,
                          meta={"horizon": H, "evaluated_policy": policy is not None})
