"""The Bellman operators of Section 5 on the product D̂ ⊗ A.

Robust satisfaction (eqs. (5.9)–(5.11)), for q ∉ F::

    V_{n+1}(x̂, q) = max_{û ∈ Û′} min_{ŵ ∈ Ŵ} (1 − δ) Σ_x̂' V_n(x̂', q̲(x̂', q)) T̂(x̂' | x̂, û, ŵ),
    q̲(x̂', q)     = argmin_{q' ∈ Q'_ε(x̂', q)} V_n(x̂', q'),

worst-case violation (eqs. (5.17)–(5.19)), for q ∉ F::

    V_{n+1}(x̂, q) = min_{û ∈ Û′} max_{ŵ ∈ Ŵ} [(1 − δ) Σ_x̂' V_n(x̂', q̄(x̂', q)) T̂(x̂' | x̂, û, ŵ) + δ],
    q̄(x̂', q)     = argmax_{q' ∈ Q'_ε(x̂', q)} V_n(x̂', q'),

and V_n(·, q) = 1 for q ∈ F, V_0 = 1_F.  The absorbing state φ moves to φ
with probability one and carries the letter of the region's outside.

States of the DFA from which F cannot be reached ("dead" states) have the
closed form V_n = 0 (satisfaction) or V_n = 1 − (1 − δ)^n (violation) on every
abstract state; they are not iterated.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from .abstraction import Abstraction
from .automata import Spec


def progress_enabled() -> bool:
    """Progress bars are on for interactive terminals and off in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")


@dataclass
class SynthesisResult:
    """Value functions, the Markov policy and the worst-case adversary.

    Attributes
    ----------
    problem
        ``"satisfaction"`` or ``"violation"``.
    V
        V_H on the grid cells, shape ``(|Q|, n_cells)``.
    V_phi
        V_H at φ, shape ``(|Q|,)``.
    policy
        ρ_k(x̂, q) as indices into Û′, shape ``(H, |Q|, n_cells)``: the input
        applied at time k (states in F or dead states hold the input nearest 0).
    adversary
        λ*_k(x̂, q, û) as indices into Ŵ, shape ``(H, |Q|, n_cells, |Û′|)``, or None.
    epsilon, delta
        The relation's ε and δ used by the operator.
    seconds
        Wall time of the value iteration.
    """

    problem: str
    V: np.ndarray
    V_phi: np.ndarray
    policy: np.ndarray
    adversary: np.ndarray | None
    epsilon: float
    delta: float
    seconds: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def horizon(self) -> int:
        """H."""
        return self.policy.shape[0]

    def value_at(self, cell: int, q: int) -> float:
        """V_H(x̂, q) for a cell index (−1 for φ)."""
        return float(self.V_phi[q] if cell < 0 else self.V[q, cell])

    def guarantee(self, value: float) -> float:
        """Probability of satisfying the property implied by an operator value."""
        return value if self.problem == "satisfaction" else 1.0 - value


@numba.njit(parallel=True, cache=True)
def _saddle(E, scale, offset, maximise, V_out, u_out, w_out):  # pragma: no cover - compiled
    """Stackelberg saddle of scale·E + offset over (û, ŵ) for every (q, x̂).

    ``maximise``: V = max_û min_ŵ (robust satisfaction), else V = min_û max_ŵ.
    Ties go to the first index, as ``numpy.argmax`` does.
    """
    L, n_x, n_u, n_w = E.shape
    for idx in numba.prange(L * n_x):
        q = idx // n_x
        x = idx % n_x
        best = -np.inf if maximise else np.inf
        best_u = 0
        for u in range(n_u):
            worst = E[q, x, u, 0]
            worst_w = 0
            for w in range(1, n_w):
                v = E[q, x, u, w]
                if (v < worst) if maximise else (v > worst):
                    worst = v
                    worst_w = w
            w_out[q, x, u] = worst_w
            val = scale * worst + offset
            if (val > best) if maximise else (val < best):
                best = val
                best_u = u
        V_out[q, x] = best
        u_out[q, x] = best_u


def neighbourhood_extreme(V: np.ndarray, nbh: np.ndarray, minimise: bool) -> np.ndarray:
    """min (q̲) or max (q̄) over q' ∈ Q'_ε(x̂', q) of V(x̂', q').

    Parameters
    ----------
    V
        Values on the cells, shape ``(|Q|, n_cells)``.
    nbh
        Q'_ε as a mask ``(n_cells, n_rows, |Q|)`` (rows: the current states q of interest).
    minimise
        True for robust satisfaction (eq. (5.11)), False for worst-case violation (5.19).

    Returns
    -------
    numpy.ndarray
        Shape ``(n_rows, n_cells)``.
    """
    cand = np.where(nbh, V.T[:, None, :], np.inf if minimise else -np.inf)
    return (cand.min(axis=2) if minimise else cand.max(axis=2)).T


def _nearest_zero(points: np.ndarray) -> int:
    return int(np.argmin(np.linalg.norm(points, axis=1)))


def synthesize(abstraction: Abstraction, spec: Spec, epsilon: float, delta: float, *,
               store_adversary: bool = True, progress: bool | None = None) -> SynthesisResult:
    """Run the robust-satisfaction or worst-case-violation operator for H steps.

    Parameters
    ----------
    abstraction
        The finite abstraction D̂ (grid, Û′, Ŵ and its transition operator).
    spec
        The property (A, H) with its labelling and problem kind.
    epsilon, delta
        ε of the relation (it sizes Q'_ε) and δ (it discounts each step).
    store_adversary
        Keep the table λ*_k(x̂, q, û) (|Q|·n_cells·|Û′| entries per step).
    progress
        Show a progress bar; default: only on an interactive terminal outside CI.

    Returns
    -------
    SynthesisResult
    """
    t0 = time.perf_counter()
    dfa = spec.dfa
    nq, n_x, H = dfa.n_states, abstraction.grid.size, spec.horizon
    n_u, n_w = abstraction.u_hat.shape[0], abstraction.w_hat.shape[0]
    satisfaction = spec.problem == "satisfaction"

    y_hat = abstraction.game.output(abstraction.centers)
    nbh = spec.neighbourhood(y_hat, epsilon)            # (n_x, q, q')
    phi_next = dfa.delta[:, spec.phi_letter]             # τ(q, L(φ))
    accepting = dfa.accepting_mask()
    live = dfa.can_reach_accepting() & ~accepting
    dead = ~live & ~accepting
    live_idx = np.flatnonzero(live)
    nbh_live = nbh[:, live_idx, :]                       # (n_x, L, q')

    V = np.repeat(accepting[:, None].astype(float), n_x, axis=1)
    V_phi = accepting.astype(float)
    u_dtype = np.int16 if n_u < 2**15 else np.int32
    w_dtype = np.int8 if n_w < 2**7 else np.int16
    policy = np.full((H, nq, n_x), _nearest_zero(abstraction.u_hat), dtype=u_dtype)
    adversary = np.zeros((H, nq, n_x, n_u), dtype=w_dtype) if store_adversary else None
    V_live = np.empty((live_idx.size, n_x))
    u_star = np.empty((live_idx.size, n_x), dtype=np.int64)
    w_star = np.empty((live_idx.size, n_x, n_u), dtype=np.int64)
    dead_value = 0.0

    show = progress_enabled() if progress is None else progress
    # BLAS threads spin after each call and starve the compiled kernels: one is enough here.
    with threadpool_limits(limits=1, user_api="blas"):
        for n in tqdm(range(H), desc=f"Bellman {spec.name}", disable=not show, leave=False):
            k = H - n - 1
            dead_value = (1 - delta) * dead_value + (0.0 if satisfaction else delta)
            if live_idx.size:
                V_eff = neighbourhood_extreme(V, nbh_live, minimise=satisfaction)   # (L, n_x)
                V_eff_phi = V_phi[phi_next[live_idx]]
                E = abstraction.expect(V_eff, V_eff_phi)                   # (L, n_x, n_u, n_w)
                offset = 0.0 if satisfaction else delta
                _saddle(E, 1.0 - delta, offset, satisfaction, V_live, u_star, w_star)
                V_phi_live = (1 - delta) * V_eff_phi + offset
                policy[k, live_idx] = u_star
                if adversary is not None:
                    adversary[k, live_idx] = w_star
            V_new = np.empty_like(V)
            V_phi_new = np.empty_like(V_phi)
            V_new[accepting], V_phi_new[accepting] = 1.0, 1.0
            V_new[dead], V_phi_new[dead] = dead_value, dead_value
            if live_idx.size:
                V_new[live_idx] = V_live
                V_phi_new[live_idx] = V_phi_live
            V, V_phi = V_new, V_phi_new

    return SynthesisResult(problem=spec.problem, V=V, V_phi=V_phi, policy=policy,
                           adversary=adversary, epsilon=float(epsilon), delta=float(delta),
                           seconds=time.perf_counter() - t0,
                           meta={"live_states": [dfa.states[i] for i in live_idx],
                                 "dead_states": [dfa.states[i] for i in np.flatnonzero(dead)]})
