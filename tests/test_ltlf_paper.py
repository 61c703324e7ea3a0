"""The paper's properties ψ1, ψ2, ψ3, ψ and ψ′ written as formulas (``spec=<name>_formula``).

Each formula's minimal DFA is proven language-equivalent to the hand-written DFA of
``conf/spec/<name>.yaml`` by a product search over the common refinement of the two
partitions of Y (exact interval geometry), and both give the same values: on a coarsened
grid here by default (the running example and the comparison system at their full size,
which is small), at the paper's full size for the quadrotor in the slow test.
"""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from repro.core.synthesis import synthesize
from repro.framework.build import spec_from_config
from repro.framework.stages import build_setup
from repro.spec.dfa_ops import equivalence
from repro.tasks.runner import run as run_experiment

#: spec name → the experiment that uses it, the formula's minimal DFA size, the overrides of the
#: coarsened run (the running example and the comparison system are small already).
#: On the coarse grid the relation's grid-dependent conditions need not hold; only the operators'
#: values on the two DFAs are compared there.
COARSE = ["abstraction.eta=[0.1,0.1]", "relation.allow_unverified=true"]
CASES = {
    "psi1": ("quadrotor_psi1", 2, [*COARSE, "spec.horizon=300"]),
    "psi2": ("quadrotor_psi2", 3, COARSE),
    "psi3": ("quadrotor_psi3", 6, COARSE),
    "psi": ("running_example_psi", 4, []),
    "psi_prime": ("compare_haesaert", 3, []),
}
TOL = 1e-12


def _cfg(compose_config, name: str, formula: bool, extra=()) -> dict:
    experiment = CASES[name][0]
    spec = [f"spec={name}_formula"] if formula else []
    cfg = compose_config([f"experiment={experiment}", *spec, "validation.enabled=false", *extra])
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.mark.parametrize("name", sorted(CASES))
def test_formula_is_language_equivalent_to_the_hand_written_dfa(name, compose_config):
    hand_cfg = _cfg(compose_config, name, False)
    form_cfg = _cfg(compose_config, name, True)
    assert form_cfg["spec"].get("formula") and hand_cfg["spec"].get("formula") is None
    q = np.atleast_2d(np.asarray(hand_cfg["model"]["C"], float)).shape[0]
    hand = spec_from_config(hand_cfg["spec"], output_dim=q)
    form = spec_from_config(form_cfg["spec"], output_dim=q)
    assert form.dfa.n_states == CASES[name][1]
    assert (form.problem, form.horizon) == (hand.problem, hand.horizon)
    res = equivalence(hand, form)
    assert res.equivalent, res.counterexample
    # φ's letters lie in one refined letter: the outside of the region is the same set for both
    assert (hand.labelling.letters[hand.sink_letter], form.labelling.letters[form.sink_letter]) in res.refined_letters


def _initial_values(setup, spec, result) -> np.ndarray:
    """V_H(x̂, τ(q0, L(ĥ(x̂)))) on every cell: the value of starting there."""
    ab = setup.abstraction
    y = ab.centers @ np.atleast_2d(ab.game.C).T
    letters = spec.labelling.label(y if spec.labelling.q > 1 else y[:, 0])
    q0 = spec.dfa.delta[spec.dfa.initial, letters]
    return result.V[q0, np.arange(len(q0))]


def _same_values(compose_config, name: str, extra) -> float:
    hand_cfg = _cfg(compose_config, name, False, extra)
    setup = build_setup(hand_cfg)
    form = spec_from_config(_cfg(compose_config, name, True, extra)["spec"], output_dim=setup.game.q)
    rel = setup.relation
    out = []
    for spec in (setup.spec, form):
        res = synthesize(setup.abstraction, spec, rel.epsilon, rel.delta, store_adversary=False, progress=False)
        out.append(_initial_values(setup, spec, res))
    assert out[0].min() < out[0].max()               # the comparison is not between constants
    return float(np.abs(out[0] - out[1]).max())


@pytest.mark.filterwarnings("ignore:the relation .* does not verify")
@pytest.mark.parametrize("name", sorted(CASES))
def test_formula_gives_the_same_values_on_a_coarse_grid(name, compose_config):
    assert _same_values(compose_config, name, CASES[name][2]) <= TOL


@pytest.mark.slow
# ψ1 (H = 1200) is left to the coarse-grid check above: the same property (formula ≡ DFA, equal values)
@pytest.mark.parametrize("name", ["psi2", "psi3", "psi"])
def test_formula_gives_the_same_guarantee_at_full_size(name, compose_config, tmp_path):
    # the hand-written run is test_paper_quadrotor's (same config: one synthesis, cached per session)
    hand = run_experiment(_cfg(compose_config, name, False), tmp_path / "hand")
    lean = ["synthesis.store_adversary=false", "synthesis.save_policy=false"]   # no Monte Carlo here
    form = run_experiment(_cfg(compose_config, name, True, lean), tmp_path / "formula")
    for key in ("guarantee", "guarantee_best", "value"):
        assert abs(hand[key] - form[key]) <= TOL, (key, hand[key], form[key])
    assert form["dfa"]["formula"] and form["dfa"]["minimal"]
    assert form["sizes"]["dfa_states"] == CASES[name][1]
