"""An independent check of the Bellman engine with Storm (stormpy), MDP case only.

Storm builds stochastic games but does not solve them, so the check covers the
special case without an adversary (Ŵ a single point) and with ε = 0, δ = 0.
There the robust-satisfaction operator is bounded reachability of F in the
product MDP D̂ ⊗ A, maximised over Player I's inputs, and the worst-case
violation operator the same reachability minimised.  The game with an
adversary and Q′_ε is checked by paynt (:mod:`repro.crosscheck.game_check`).

The product MDP
---------------
:func:`repro.crosscheck.product.product_mdp` builds it sparsely from the band rule of the
kernel (never from the dense kernel):

* states (x̂, q) for every cell x̂ and DFA state q, indexed ``x̂ · |Q| + q``, and
  one failure sink (last);
* in an active (x̂, q) (see :func:`repro.crosscheck.product.active_states`) one action per
  û ∈ Û′, with ``P((x̂', q') | (x̂, q), û) = T̂(x̂' | x̂, û)`` for
  ``q' = τ(q, L(ĥ(x̂')))`` on the band cells, and the mass to φ plus the band's
  dropped tail to the sink: leaving the region is failure, whatever letter φ
  carries (losing in satisfaction, violating in violation);
* states with q ∈ F, the other states and the sink loop on themselves;
* label ``"goal"`` on the states with q ∈ F (and on the sink in violation).

Initial-state convention
------------------------
The engine's V_H(x̂, q) is the value of the product state (x̂, q) *after* q has
read x̂'s own label: V_0(x̂, q) = 1_F(q), and a run from x0 uses
V_H(x̂0, τ(q0, L(ĥ(x̂0)))).  Storm's ``P=? [F<=H "goal"]`` at a state s is
the probability of visiting a ``"goal"`` state within H steps *counting s
itself* (step 0), so Storm's value at product state (x̂, q) is exactly
V_H(x̂, q): same state, same horizon, no shift.  (A product whose states
hold the DFA state before reading the current label would need H + 1 steps
and the pre-read state instead.)  The ``"init"`` label is put on
(x̂0, τ(q0, L(ĥ(x̂0)))) for a chosen x̂0; values are read for all states.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from repro.core.abstraction import Abstraction
from repro.crosscheck.product import ExplicitModel, ProductValues, cell_letters, product_mdp, read_values, to_storm
from repro.spec.automata import Spec


@dataclass(frozen=True)
class StormRun:
    """Storm's values on a product MDP, with its sizes and timings.

    Attributes
    ----------
    values
        Storm's values in the engine's layout.
    states, choices, transitions
        Sizes of the product MDP.
    horizon
        The bound k of ``F<=k``.
    seconds_product, seconds_storm_build, seconds_solve
        Building our sparse product, handing it to Storm, and Storm's model checking.
    """

    values: ProductValues
    states: int
    choices: int
    transitions: int
    horizon: int
    seconds_product: float
    seconds_storm_build: float
    seconds_solve: float


def build_product(abstraction: Abstraction, spec: Spec, tolerance: float = 0.0) -> ExplicitModel:
    """The sparse product MDP of an abstraction without adversary (|Ŵ| = 1)."""
    return product_mdp(abstraction, spec, tolerance=tolerance)


def solve_mdp(model: ExplicitModel, spec: Spec, horizon: int, init_state: int = 0
              ) -> tuple[np.ndarray, float, float]:
    """Storm's ``Pmax=? [F<=k "goal"]`` (satisfaction) or ``Pmin=?`` (violation) at every state.

    Returns the values, the seconds to hand the model to Storm and the seconds of model checking.
    """
    import stormpy

    t0 = time.perf_counter()
    mdp = to_storm(model, init_state)
    t1 = time.perf_counter()
    opt = "Pmax" if spec.problem == "satisfaction" else "Pmin"
    prop = stormpy.parse_properties(f'{opt}=? [F<={int(horizon)} "goal"]')[0]
    result = stormpy.model_checking(mdp, prop, only_initial_states=False)
    flat = np.asarray(result.get_value_vector(), dtype=float)
    return flat, t1 - t0, time.perf_counter() - t1


def storm_run(abstraction: Abstraction, spec: Spec, horizon: int | None = None, init_cell: int = 0,
              tolerance: float = 0.0) -> StormRun:
    """Build the product MDP sparsely and solve it with Storm; see :class:`StormRun`."""
    H = spec.horizon if horizon is None else int(horizon)
    t0 = time.perf_counter()
    model = build_product(abstraction, spec, tolerance)
    t_product = time.perf_counter() - t0
    letters = cell_letters(abstraction, spec)
    q0_bar = int(spec.dfa.delta[spec.dfa.initial, letters[init_cell]])
    flat, t_build, t_solve = solve_mdp(model, spec, H, model.state(init_cell, q0_bar))
    return StormRun(read_values(model, spec, flat), model.n_states, model.n_rows, model.nnz, H,
                    t_product, t_build, t_solve)


def storm_bounded_reachability(abstraction: Abstraction, spec: Spec, horizon: int | None = None,
                               init_cell: int = 0, tolerance: float = 0.0
                               ) -> tuple[np.ndarray, np.ndarray]:
    """Storm's values in the engine's layout: (|Q|, n_x) on the cells and (|Q|,) at φ."""
    run = storm_run(abstraction, spec, horizon, init_cell, tolerance)
    return run.values.V, run.values.V_phi
