"""An independent check of the Bellman engine with Storm (stormpy), MDP case only.

Storm builds stochastic games but does not solve them, so the check covers the
special case without an adversary (Ŵ a single point) and with ε = 0, δ = 0.
There the robust-satisfaction operator is bounded reachability of F in the
product MDP D̂ ⊗ A, maximised over Player I's inputs, and the worst-case
violation operator the same reachability minimised.

The product MDP built here
--------------------------
* states (x̂, q) for every cell x̂ and for φ, and every DFA state q, indexed
  ``q · (n_x + 1) + j`` with ``j = n_x`` for φ;
* in a cell state one action per û ∈ Û′ (in the order of ``abstraction.u_hat``),
  with ``P((x̂', q') | (x̂, q), û) = T̂(x̂' | x̂, û, ŵ)`` for
  ``q' = τ(q, L(ĥ(x̂')))``, the letter of φ being ``spec.phi_letter``; the
  transition probabilities are those of :meth:`Abstraction.dense_kernel`
  (φ's column holds the mass outside the region);
* in (φ, q) a single action to (φ, τ(q, L(φ))) with probability one;
* label ``"accept"`` on the states with q ∈ F.

Initial-state convention
------------------------
The engine's V_H(x̂, q) is the value of the product state (x̂, q) *after* q has
read x̂'s own label: V_0(x̂, q) = 1_F(q), and a run from x0 uses
V_H(x̂0, τ(q0, L(ĥ(x̂0)))).  Storm's ``P=? [F<=H "accept"]`` at a state s is
the probability of visiting an ``"accept"`` state within H steps *counting s
itself* (step 0), so Storm's value at product state (x̂, q) is exactly
V_H(x̂, q): same state, same horizon, no shift.  (A product whose states
hold the DFA state before reading the current label would need H + 1 steps
and the pre-read state instead.)  The ``"init"`` label is put on
(x̂0, τ(q0, L(ĥ(x̂0)))) for a chosen x̂0; values are read for all states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .abstraction import Abstraction
from .automata import Spec


@dataclass
class ProductMDP:
    """The explicit product MDP as sparse rows (row groups = states).

    Attributes
    ----------
    rows, cols, vals
        Non-zero entries of the transition matrix (rows are choices).
    row_groups
        First row of each state's group, shape ``(n_states,)``.
    n_rows, n_states
        Sizes.
    accept
        States with q ∈ F.
    n_cells, n_q
        Cells of the grid (φ not included) and DFA states.
    """

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    row_groups: np.ndarray
    n_rows: int
    n_states: int
    accept: np.ndarray
    n_cells: int
    n_q: int

    def state(self, cell: int, q: int) -> int:
        """Index of (x̂, q); ``cell = -1`` (or n_cells) for φ."""
        j = self.n_cells if cell < 0 else cell
        return q * (self.n_cells + 1) + j

    def as_values(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-state values → (V on cells (|Q|, n_x), V at φ (|Q|,)), the engine's layout."""
        table = np.asarray(flat, float).reshape(self.n_q, self.n_cells + 1)
        return table[:, :-1], table[:, -1]


def cell_letters(abstraction: Abstraction, spec: Spec) -> np.ndarray:
    """L(ĥ(x̂)) for every cell, then φ's letter: shape ``(n_x + 1,)``."""
    y = abstraction.game.output(abstraction.centers)
    lab = spec.labelling
    letters = lab.label(y if lab.q > 1 else y.reshape(-1))
    if np.any(letters < 0):
        raise ValueError("some cell outputs carry no letter")
    return np.append(letters, spec.phi_letter).astype(np.int64)


def build_product(abstraction: Abstraction, spec: Spec) -> ProductMDP:
    """The explicit product MDP of an abstraction without adversary (|Ŵ| = 1)."""
    T = abstraction.dense_kernel()
    n_x, n_u, n_w, _ = T.shape
    if n_w != 1:
        raise ValueError(f"the Storm check needs a single adversary input, got |Ŵ| = {n_w}")
    T = T[:, :, 0, :]
    # dense_kernel computes φ's mass as 1 − Σ cells: clip rounding below zero.
    T[..., -1] = np.maximum(T[..., -1], 0.0)
    delta = spec.dfa.delta
    nq = spec.dfa.n_states
    letters = cell_letters(abstraction, spec)
    N = n_x + 1
    rows, cols, vals, groups = [], [], [], []
    r = 0
    for q in range(nq):
        target = delta[q, letters] * N + np.arange(N)   # column of (x̂', τ(q, L(x̂')))
        # cells: one row per input (columns must be ascending within a row)
        order = np.argsort(target, kind="stable")
        for j in range(n_x):
            groups.append(r)
            P = T[j][:, order]                           # (n_u, N)
            uu, kk = np.nonzero(P)
            rows.append(r + uu)
            cols.append(target[order][kk])
            vals.append(P[uu, kk])
            r += n_u
        groups.append(r)                                 # φ: one action to (φ, τ(q, L(φ)))
        rows.append(np.array([r]))
        cols.append(np.array([delta[q, spec.phi_letter] * N + n_x]))
        vals.append(np.array([1.0]))
        r += 1
    accept = np.zeros(nq * N, dtype=bool)
    for q in spec.dfa.accepting:
        accept[q * N:(q + 1) * N] = True
    return ProductMDP(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals),
                      np.asarray(groups, dtype=np.int64), r, nq * N, accept, n_x, nq)


def to_storm(product: ProductMDP, init_state: int = 0):
    """A ``stormpy.models.SparseMdp[float]`` of the product (needs stormpy)."""
    import stormpy.datastructures as ds
    import stormpy.models as md

    builder = ds.SparseMatrixBuilder[float](
        rows=product.n_rows, columns=product.n_states, entries=int(product.vals.size),
        force_dimensions=True, has_custom_row_grouping=True, row_groups=product.n_states)
    builder.add_next_values(product.rows.tolist(), product.cols.tolist(), product.vals.tolist(),
                            product.row_groups.tolist())
    matrix = builder.build()
    labels = md.StateLabeling(product.n_states)
    labels.add_label("accept")
    for s in np.flatnonzero(product.accept):
        labels.add_label_to_state("accept", int(s))
    labels.add_label("init")
    labels.add_label_to_state("init", int(init_state))
    components = md.SparseModelComponents[float](transition_matrix=matrix, state_labeling=labels)
    return md.SparseMdp[float](components)


def storm_bounded_reachability(abstraction: Abstraction, spec: Spec, horizon: int | None = None,
                               init_cell: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Storm's ``Pmax=? [F<=H "accept"]`` (satisfaction) or ``Pmin=?`` (violation).

    Returns the values in the engine's layout: (|Q|, n_x) on the cells and (|Q|,) at φ.
    """
    import stormpy

    H = spec.horizon if horizon is None else int(horizon)
    product = build_product(abstraction, spec)
    letters = cell_letters(abstraction, spec)
    q0_bar = int(spec.dfa.delta[spec.dfa.initial, letters[init_cell]])
    mdp = to_storm(product, product.state(init_cell, q0_bar))
    opt = "Pmax" if spec.problem == "satisfaction" else "Pmin"
    prop = stormpy.parse_properties(f'{opt}=? [F<={H} "accept"]')[0]
    result = stormpy.model_checking(mdp, prop, only_initial_states=False)
    flat = np.array([result.get_value(s) for s in range(product.n_states)])
    return product.as_values(flat)
