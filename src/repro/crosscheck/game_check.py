"""An independent check of the robust operator with a game solver (paynt), δ = 0.

With δ = 0 the robust-satisfaction operator of Section 5,

    V_{n+1}(x̂, q) = max_û min_ŵ Σ_x̂′ T̂(x̂′ | x̂, û, ŵ) min_{q′ ∈ Q′_ε(x̂′, q)} V_n(x̂′, q′),

(for the live q; V = 1 on F, V_0 = 1_F, and the mass that leaves the region
counts 0), is bounded reachability of F in a turn-based stochastic game on
D̂ ⊗ A, and so is worst-case violation (min_û max_ŵ … max_{q′}, leaving the
region counts 1).  :func:`repro.crosscheck.product.product_game` builds that game
sparsely from the band rule of the kernel, three moves per Bellman step
(Player I picks û; Player II picks ŵ and nature draws x̂′; Player II picks
q′ ∈ Q′_ε(x̂′, q)), and paynt (``payntbind.synthesis.model_check_smg``, on
stormpy's sparse games) solves

    <<0>> Pmax=? [F<=3H "goal"]     (satisfaction: Player I = player 0 maximises)
    <<0>> Pmin=? [F<=3H "goal"]     (violation: player 0 minimises, Player II maximises)

at every state.

Horizon and labels
------------------
The engine's V_H(x̂, q) is the value *after* q has read x̂'s own label (a run
from x0 starts in (x̂0, τ(q0, L(ĥ(x̂0))))).  The game's Player-I state (x̂, q)
has the same meaning, and the solver's bounded reachability counts the state
itself as step 0, so the value of ``F<=3H`` at Player-I state (x̂, q) is
V_H(x̂, q), with no shift: Player-I states of F are reached only after a
multiple of three moves, and the failure sink (a goal state in violation) two
moves into the Bellman step whose nature draw leaves the region, so within the
bound whenever that step is one of the H.  The labels (``"goal"``, ``"init"``)
and the initial state are on the Player-I layer (the sink aside).

δ > 0 is not covered: the sound operator's discount of each step by δ is not
a reachability objective of this game.

The solver's early stop
-----------------------
paynt's game value iteration for ``F<=k`` stops before k iterations as soon as
no value moves by more than its game precision (Storm's ``game:precision``,
1e-6, read from the settings of paynt's own bundled copy of Storm, which
stormpy cannot set).  On long horizons (ψ1, H = 1200) that stop leaves errors
of about 1e-3.  :func:`with_clock` therefore appends a *clock*: a chain of k + 1
states s_0 → s_1 → … → s_k with s_k a goal, disconnected from the game.  In
iteration j the value of s_{k−j} jumps from 0 to 1, so the stopping test cannot
fire before the k-th iteration, and the value 1 at s_0 afterwards proves that
all k iterations were done.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from repro.base.schemas import CheckSchema
from repro.core.abstraction import Abstraction
from repro.core.synthesis import synthesize
from repro.crosscheck.product import (
    ExplicitModel,
    ProductValues,
    band_transitions,
    cell_letters,
    product_game,
    read_values,
    to_storm,
)
from repro.errors import MissingDependencyError
from repro.spec.automata import Spec

#: Agreement required between the engine and the game solver (the schema's ``check.atol``).
DEFAULT_ATOL = CheckSchema.atol


def require_paynt() -> str:
    """Import paynt's bindings; return ``"paynt <version>"`` or raise :class:`MissingDependencyError`."""
    try:
        import payntbind  # noqa: F401
        import stormpy  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(
            f"the game check needs paynt (payntbind) and stormpy, which are not installed ({exc})",
            key="task", fix="pip install -e '.[test]' (or '.[storm]'): paynt 0.5 pins stormpy 2.0.0") from None
    from importlib.metadata import version
    return f"paynt {version('paynt')} (payntbind.synthesis.model_check_smg, stormpy {version('stormpy')})"


def game_formula(spec: Spec, steps: int) -> str:
    """The bounded reachability formula of the game for ``steps`` moves (3 per Bellman step)."""
    opt = "Pmax" if spec.problem == "satisfaction" else "Pmin"
    return f'<<0>> {opt}=? [F<={int(steps)} "goal"]'


def with_clock(model: ExplicitModel, steps: int) -> ExplicitModel:
    """The model with a disconnected clock chain s_0 → … → s_k (k = ``steps``, s_k a goal) appended.

    The chain's states are ``model.n_states + i``; they belong to player 0.
    """
    k = int(steps)
    first = model.n_states
    nxt = np.append(np.arange(first + 1, first + k + 1), first + k)   # s_i → s_{i+1}, s_k loops
    indptr = np.concatenate([model.indptr, model.indptr[-1] + np.arange(1, k + 2)])
    row_groups = np.concatenate([model.row_groups, model.row_groups[-1] + np.arange(1, k + 2)])
    goal = np.concatenate([model.goal, np.arange(k + 1) == k])
    return ExplicitModel(indptr, np.concatenate([model.cols, nxt.astype(model.cols.dtype)]),
                         np.concatenate([model.vals, np.ones(k + 1)]), row_groups,
                         np.concatenate([model.player, np.zeros(k + 1, dtype=model.player.dtype)]),
                         goal, model.n_cells, model.n_q, model.sink, model.steps_per_bellman)


def solve_game(model: ExplicitModel, spec: Spec, horizon: int, init_state: int = 0
               ) -> tuple[np.ndarray, float, float]:
    """paynt's value of :func:`game_formula` at every state of the game.

    The game is solved with a clock appended (:func:`with_clock`), which forces
    all 3H iterations; its values are dropped from the result.

    Returns the values, the seconds to hand the game to stormpy and the seconds of paynt's solve.

    Raises
    ------
    RuntimeError
        If the clock shows that the solver stopped before 3H iterations.
    """
    require_paynt()
    import payntbind
    import stormpy

    steps = model.steps_per_bellman * int(horizon)
    t0 = time.perf_counter()
    smg = to_storm(with_clock(model, steps), init_state)
    t1 = time.perf_counter()
    formula = stormpy.parse_properties(game_formula(spec, steps))[0].get_raw_formula()
    result = payntbind.synthesis.model_check_smg(smg, formula, only_initial_states=False,
                                                 set_produce_schedulers=False, env=stormpy.Environment())
    flat = np.asarray(result.get_value_vector(), dtype=float)
    t2 = time.perf_counter()
    if steps > 0 and flat[model.n_states] != 1.0:
        raise RuntimeError(f"paynt stopped before the {steps} iterations of F<={steps} "
                           f"(clock value {flat[model.n_states]})")
    return flat[: model.n_states], t1 - t0, t2 - t1


@dataclass(frozen=True)
class GameCheck:
    """The game solver's values against the engine's, with the game's sizes and timings.

    Attributes
    ----------
    solver
        Name and version of the game solver.
    states, choices, transitions
        Sizes of the game.
    horizon
        The bound k = 3H of ``F<=k``; ``bellman_horizon`` is H.
    max_abs_diff
        max |V_solver − V_engine| over every product state (x̂, q) and φ.
    seconds_ours
        The engine's synthesis (:func:`repro.core.synthesis.synthesize`, δ = 0).
    seconds_solver
        paynt's model checking.
    seconds_product, seconds_storm_build
        Our sparse game build and handing it to stormpy.
    dropped_max
        Largest failure mass of a row that lies inside the region (band tails and
        entries below ``tolerance``).
    values, ours
        The solver's and the engine's values in the engine's layout.
    """

    solver: str
    formula: str
    states: int
    choices: int
    transitions: int
    horizon: int
    bellman_horizon: int
    max_abs_diff: float
    seconds_ours: float
    seconds_solver: float
    seconds_product: float
    seconds_storm_build: float
    tolerance: float
    dropped_max: float
    values: ProductValues
    ours: ProductValues

    def agrees(self, atol: float = DEFAULT_ATOL) -> bool:
        """Whether the two agree to ``atol`` everywhere."""
        return bool(self.max_abs_diff <= atol)

    def summary(self) -> dict[str, Any]:
        """The numbers of ``game_check.json``."""
        return {"solver": self.solver, "formula": self.formula, "states": self.states,
                "choices": self.choices, "transitions": self.transitions, "horizon": self.horizon,
                "bellman_horizon": self.bellman_horizon, "max_abs_diff": self.max_abs_diff,
                "seconds_ours": self.seconds_ours, "seconds_solver": self.seconds_solver,
                "seconds_product": self.seconds_product, "seconds_storm_build": self.seconds_storm_build,
                "drop_below": self.tolerance, "dropped_mass_max": self.dropped_max,
                "interior_states": self.interior_states}

    @property
    def interior_states(self) -> int:
        """Product states (x̂, q) whose engine value lies strictly inside (0, 1): the check's non-trivial part."""
        return int(np.count_nonzero((self.ours.V > 1e-12) & (self.ours.V < 1 - 1e-12)))


def max_abs_diff(a: ProductValues, b: ProductValues) -> float:
    """max |a − b| over the cells and φ."""
    return max(float(np.abs(a.V - b.V).max()), float(np.abs(a.V_phi - b.V_phi).max()))


def check_game(abstraction: Abstraction, spec: Spec, epsilon: float,
               neighbourhood: np.ndarray | None = None, tolerance: float = 0.0,
               init_cell: int = 0) -> GameCheck:
    """Solve the game of :func:`repro.crosscheck.product.product_game` with paynt and compare with the engine.

    Parameters
    ----------
    abstraction, spec
        The abstraction and the property (horizon ``spec.horizon``).
    epsilon
        The relation's ε; the engine runs with it and δ = 0.
    neighbourhood
        Q′_ε for the game, shape ``(n_x, |Q|, |Q|)``; default :meth:`Spec.neighbourhood`
        (tests pass one computed independently).
    tolerance
        Drop transition entries below it; their mass counts as failure.
    init_cell
        Cell of the ``"init"`` label (with q̄0 = τ(q0, L(ĥ(x̂0)))); values are read everywhere.
    """
    solver = require_paynt()
    y_hat = abstraction.game.output(abstraction.centers)
    nbh = spec.neighbourhood(y_hat, epsilon) if neighbourhood is None else np.asarray(neighbourhood, bool)
    t0 = time.perf_counter()
    T = band_transitions(abstraction, tolerance)
    model = product_game(abstraction, spec, nbh, transitions=T)
    t_product = time.perf_counter() - t0
    q0_bar = int(spec.dfa.delta[spec.dfa.initial, cell_letters(abstraction, spec)[init_cell]])
    flat, t_build, t_solve = solve_game(model, spec, spec.horizon, model.state(init_cell, q0_bar))
    values = read_values(model, spec, flat)
    # the engine's plain recursion (the paper operator at δ = 0: no rounding charge, as paynt)
    result = synthesize(abstraction, spec, float(epsilon), 0.0, operator="paper", store_adversary=False,
                        progress=False)
    ours = ProductValues(result.V, result.V_phi)
    inside_failure = float(T.dropped.max()) if T.n_rows else 0.0
    steps = model.steps_per_bellman * spec.horizon
    return GameCheck(solver=solver, formula=game_formula(spec, steps), states=model.n_states,
                     choices=model.n_rows, transitions=model.nnz, horizon=steps,
                     bellman_horizon=spec.horizon, max_abs_diff=max_abs_diff(values, ours),
                     seconds_ours=result.seconds, seconds_solver=t_solve, seconds_product=t_product,
                     seconds_storm_build=t_build, tolerance=float(tolerance), dropped_max=inside_failure,
                     values=values, ours=ours)
