"""Independent cross-check of the Bellman engine with Storm (issue 7).

In the MDP special case (Ŵ a single point, ε = 0, δ = 0) the robust
satisfaction operator is Storm's ``Pmax=? [F<=H "accept"]`` and the
worst-case violation operator ``Pmin=? [F<=H "accept"]`` on the explicit
product MDP of :mod:`repro.crosscheck.storm_check` (built sparsely by :mod:`repro.crosscheck.product`
from the band rule, not from the engine's factorised operator nor the dense kernel).  Storm's value at product state (x̂, q) counts
step 0, and the engine's V_H(x̂, q) is the value after q has read x̂'s label,
so the two are compared state by state with no shift (see the module
docstring of :mod:`repro.crosscheck.storm_check`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.synthesis import synthesize
from repro.crosscheck.product import cell_letters
from repro.crosscheck.storm_check import build_product
from repro.spec.automata import Spec
from systems import quadrotor_game, reach_avoid_spec, sequence_spec

stormpy = pytest.importorskip("stormpy", reason="test extra missing: stormpy (install with pip install -e '.[test]')")
from repro.crosscheck.storm_check import storm_bounded_reachability  # noqa: E402

SPEC_DIR = Path(__file__).parents[1] / "src" / "repro" / "conf" / "spec"
TOL = 1e-9


def paper_spec(name: str, horizon: int) -> Spec:
    cfg = yaml.safe_load((SPEC_DIR / f"{name}.yaml").read_text())
    cfg["horizon"] = horizon
    return Spec.from_config(cfg)


def no_adversary(game: Game, region: Box, eta, u_box: Box, u_eta: float) -> Abstraction:
    return Abstraction(game, UniformGrid(region, eta), input_points(u_box, u_eta, "u"),
                       np.zeros((1, game.p)))


def running_example_reduced() -> Game:
    """The reduced 1-D running example (Section 4.3) with the published R̂_r = 0.8256."""
    return Game(A=[[0.55]], B=[[1.0]], C=[[0.1686]], D=[[1.0]], E=[0.32], F=[[0.7957]],
                R=[[0.8256]], U=Box([-1.5], [1.5]), W=Box([0.0], [0.0]), nonlinearity="sin",
                name="running_example_reduced")


def compare(abstraction: Abstraction, spec: Spec) -> float:
    ours = synthesize(abstraction, spec, 0.0, 0.0)
    V, V_phi = storm_bounded_reachability(abstraction, spec)
    assert np.all(np.isfinite(V))
    diff = max(float(np.abs(V - ours.V).max()), float(np.abs(V_phi - ours.V_phi).max()))
    # the check must not be vacuous: some values strictly inside (0, 1) (the running
    # example's violation values are tiny, about 1e-11, away from the region's edge)
    assert np.any((ours.V > 1e-12) & (ours.V < 1 - 1e-12))
    return diff


CASES = {
    # Quadrotor ψ1 (violation, Pmin) on its region with cells (0.1, 0.1), full Û grid.
    "quadrotor_psi1_cells0.1": lambda: (
        no_adversary(quadrotor_game(), Box([-0.7, -0.5], [0.7, 0.5]), [0.1, 0.1],
                     Box([-0.25], [0.25]), 0.02), paper_spec("psi1", 12)),
    # Quadrotor ψ1 with cells (0.05, 0.05) and a coarser Û.
    "quadrotor_psi1_cells0.05": lambda: (
        no_adversary(quadrotor_game(), Box([-0.7, -0.5], [0.7, 0.5]), [0.05, 0.05],
                     Box([-0.25], [0.25]), 0.05), paper_spec("psi1", 8)),
    # Quadrotor ψ2 (satisfaction, Pmax) on its region with cells (0.1, 0.1).
    "quadrotor_psi2_cells0.1": lambda: (
        no_adversary(quadrotor_game(), Box([-1.0, -0.75], [1.0, 0.75]), [0.1, 0.1],
                     Box([-0.25], [0.25]), 0.05), paper_spec("psi2", 10)),
    # Running example ψ (violation, 4 DFA states) on the reduced 1-D abstraction of Table 2.
    "running_example_psi": lambda: (
        no_adversary(running_example_reduced(), Box([-12.0], [12.0]), [0.24],
                     Box([-1.5], [1.5]), 0.06), paper_spec("psi", 20)),
    # Several live DFA states on a tiny quadrotor grid.
    "tiny_sequence": lambda: (
        no_adversary(quadrotor_game(), Box([-0.2, -0.12], [0.2, 0.12]), [0.04, 0.04],
                     Box([-0.12], [0.12]), 0.08), sequence_spec(6)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_engine_matches_storm(case):
    abstraction, spec = CASES[case]()
    diff = compare(abstraction, spec)
    print(f"{case}: max |V_storm - V_engine| = {diff:.3e}")
    assert diff <= TOL


def test_violation_reading_matches_storm():
    """The violation reading of the reach-avoid spec (Pmin) on the tiny quadrotor."""
    abstraction = no_adversary(quadrotor_game(), Box([-0.2, -0.12], [0.2, 0.12]), [0.04, 0.04],
                               Box([-0.12], [0.12]), 0.08)
    for problem in ("satisfaction", "violation"):
        assert compare(abstraction, reach_avoid_spec(6, problem)) <= TOL


def test_product_rows_are_distributions():
    """Every choice of the explicit product is a distribution (the sink holds exit and tail)."""
    abstraction, spec = CASES["quadrotor_psi1_cells0.1"]()
    product = build_product(abstraction, spec)
    sums = np.bincount(product.rows, weights=product.vals, minlength=product.n_rows)
    assert np.all(product.vals > 0)
    assert np.abs(sums - 1).max() <= 1e-12
    assert product.row_groups.size == product.n_states + 1
    assert np.all(np.diff(product.cols.astype(np.int64))[np.diff(product.rows) == 0] > 0)
    # the letters of the product agree with the engine's ε = 0 neighbourhood
    letters = cell_letters(abstraction, spec)
    y = abstraction.game.output(abstraction.centers)
    nbh = spec.neighbourhood(y, 0.0)
    expected = spec.dfa.delta[:, letters].T                # (n_x, q)
    assert np.array_equal(nbh.sum(axis=2), np.ones_like(expected))
    assert np.array_equal(nbh.argmax(axis=2), expected)


def test_initial_state_convention():
    """Storm's value at (x̂0, τ(q0, L(x̂0))) is the engine's value of a run from x̂0.

    The engine's V_H(x̂, q) already includes x̂'s label in q; Storm's bounded
    reachability counts the state itself at step 0.  So a cell whose own label
    sends q0 into F has value 1 in both, at any horizon (even H = 0 for Storm).
    """
    abstraction, spec = CASES["quadrotor_psi2_cells0.1"]()
    letters = cell_letters(abstraction, spec)
    q0_bar = spec.dfa.delta[spec.dfa.initial, letters]
    ours = synthesize(abstraction, spec, 0.0, 0.0)
    V, _ = storm_bounded_reachability(abstraction, spec)
    cells = np.arange(abstraction.grid.size)
    np.testing.assert_allclose(V[q0_bar, cells], ours.V[q0_bar, cells], atol=TOL, rtol=0)
    in_target = spec.dfa.accepting_mask()[q0_bar]
    assert in_target.any() and np.all(V[q0_bar[in_target], cells[in_target]] == 1.0)
    V0, _ = storm_bounded_reachability(abstraction, spec, horizon=0)
    assert np.array_equal(V0 == 1.0, np.broadcast_to(spec.dfa.accepting_mask()[:, None], V0.shape))
