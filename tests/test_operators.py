"""The Bellman operators as objects (``repro.core.operators``): the registry, the pairing of an operator
with its certificate, and a new operator added as one instance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from repro.baselines.haesaert import HAESAERT
from repro.core.operators import (OPERATORS, PAPER, SOUND, BellmanOperator, SoundOperator, StepTransform,
                                  operator_named)
from repro.core.synthesis import synthesize
from repro.errors import ConfigError
from repro.framework.testing import counterexample


def test_every_operator_is_a_certificate_or_names_one():
    for op in OPERATORS.values():
        assert isinstance(op, BellmanOperator) and OPERATORS[op.name] is op
        if op.certificate:
            assert op.charges_rounding, f"{op.name}: a certificate must charge the rounding of Σ V T̂"
        else:
            assert op.certified_by in OPERATORS and OPERATORS[op.certified_by].certificate
        assert op.compared_with is None or op.compared_with in OPERATORS


def test_unknown_operator_is_refused_with_the_key():
    with pytest.raises(ConfigError, match="synthesis.operator"):
        operator_named("optimistic")


@pytest.mark.parametrize("satisfaction", [True, False])
def test_the_sound_step_charges_delta_and_rounding_rounded_up(satisfaction):
    delta, r = 0.1, 3e-12
    t = SOUND.transform(delta, r, satisfaction)
    charge = abs(t.offset)
    assert t.scale == 1.0 and t.outward and charge >= delta + r and charge == np.nextafter(delta + r, 1)
    assert (t.offset < 0) == satisfaction
    assert SOUND.dead_value(0.0, delta, satisfaction) == 0.0


def test_the_paper_step_and_its_dead_state_recursion():
    t = PAPER.transform(0.1, 1.0, satisfaction=False)          # the rounding is not charged
    assert (t.scale, t.offset, t.outward) == (0.9, 0.1, False)
    v = 0.0
    for n in range(1, 4):
        v = PAPER.dead_value(v, 0.1, satisfaction=False)
        assert v == pytest.approx(1 - 0.9 ** n)
    assert PAPER.dead_value(0.0, 0.1, satisfaction=True) == 0.0


def test_an_operator_object_and_its_name_give_the_same_result():
    game, reduction, relation, abstraction, spec = counterexample()
    for op in OPERATORS.values():
        a = synthesize(abstraction, spec, relation.epsilon, relation.delta, operator=op.name, progress=False)
        b = synthesize(abstraction, spec, relation.epsilon, relation.delta, operator=op, progress=False)
        assert np.array_equal(a.V, b.V) and np.array_equal(a.policy, b.policy) and a.operator == b.operator


def test_a_new_operator_is_one_instance():
    """A stricter sound operator (charging 2δ) is one object; its values lie below the sound ones."""
    class DoubleDelta(SoundOperator):
        def transform(self, delta, rounding, satisfaction):
            return SoundOperator.transform(self, 2 * delta, rounding, satisfaction)

    strict = DoubleDelta("double_delta", theorem="Theorem 4.5 with 2δ", certificate=True, charges_rounding=True)
    game, reduction, relation, abstraction, spec = counterexample()
    rel_delta = 0.05
    s = synthesize(abstraction, spec, relation.epsilon, rel_delta, operator=SOUND, progress=False)
    d = synthesize(abstraction, spec, relation.epsilon, rel_delta, operator=strict, progress=False)
    assert d.operator == "double_delta"
    assert np.all(d.V <= s.V) and np.any(d.V < s.V)


def test_a_new_operator_with_its_own_transform_is_one_instance():
    """A toy operator from the bare protocol (V ← E*/2) runs through synthesize: after one step its
    values are exactly half the plain DP's (the paper operator at δ = 0), on every live state."""
    @dataclass(frozen=True)
    class Half(BellmanOperator):
        def transform(self, delta, rounding, satisfaction):
            return StepTransform(0.5, 0.0, False)

    half = Half("half", theorem="none (a test)", certificate=False, certified_by="sound")
    game, reduction, relation, abstraction, spec = counterexample(horizon=1)
    h = synthesize(abstraction, spec, relation.epsilon, 0.0, operator=half, progress=False)
    dp = synthesize(abstraction, spec, relation.epsilon, 0.0, operator=PAPER, progress=False)
    live = h.meta["live_states"]
    rows = [spec.dfa.states.index(q) for q in live]
    assert h.operator == "half" and rows
    np.testing.assert_array_equal(h.V[rows], 0.5 * dp.V[rows])
    np.testing.assert_array_equal(h.policy, dp.policy)


def test_the_haesaert_baseline_is_an_instance_outside_the_run_registry():
    assert isinstance(HAESAERT, BellmanOperator) and not HAESAERT.certificate
    assert HAESAERT.certified_by in OPERATORS and OPERATORS[HAESAERT.certified_by].certificate
    assert "haesaert" not in OPERATORS and HAESAERT.problems == ("satisfaction",)
    t = HAESAERT.transform(0.1, 1.0, satisfaction=True)       # δ after the max; rounding not charged
    assert (t.scale, t.offset, t.outward) == (1.0, -0.1, False)


def test_an_operator_refuses_a_problem_it_is_not_defined_for():
    game, reduction, relation, abstraction, spec = counterexample(horizon=2)
    other = "violation" if spec.problem == "satisfaction" else "satisfaction"
    op = SoundOperator("one_kind", theorem="a test", certificate=True, charges_rounding=True, problems=(other,))
    with pytest.raises(ConfigError, match="spec.problem"):
        synthesize(abstraction, spec, relation.epsilon, relation.delta, operator=op, progress=False)


@pytest.mark.parametrize("op", [SOUND, PAPER, HAESAERT], ids=lambda op: op.name)
@pytest.mark.parametrize("satisfaction", [True, False])
def test_the_step_transform_on_arrays_is_the_compiled_saddles(op, satisfaction):
    """StepTransform.apply (used at φ by the Haesaert convention) is _saddle's final map, bit for bit."""
    from repro.core.synthesis import _saddle
    rng = np.random.default_rng(1)
    E = rng.uniform(-0.2, 1.2, size=(2, 50, 1, 1))
    E[0, :3, 0, 0] = [0.0, 1.0, 0.1]
    t = op.transform(0.1, 2e-13, satisfaction)
    V, u, w = np.empty((2, 50)), np.empty((2, 50), np.int64), np.empty((2, 50, 1), np.int64)
    _saddle(E, 0.0, t.scale, t.offset, satisfaction, t.outward, np.zeros((0, 0), np.int64), V, u, w)
    np.testing.assert_array_equal(t.apply(E[..., 0, 0], satisfaction), V)
