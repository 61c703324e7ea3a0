"""The Bellman operators as objects (``repro.core.operators``): the registry, the pairing of an operator
with its certificate, and a new operator added as one instance."""

from __future__ import annotations

import numpy as np
import pytest

from repro.core.operators import OPERATORS, PAPER, SOUND, BellmanOperator, SoundOperator, operator_named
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
