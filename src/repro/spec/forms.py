"""The forms a ``spec`` block can take, each with its translator into a :class:`~repro.spec.automata.Spec`.

:data:`SPEC_FORMS` is the one list: the first form whose ``applies`` holds for the block translates
it.  Today: an LTLf ``formula`` over ``atoms`` (:func:`repro.spec.ltlf.spec_from_formula`), else a
DFA written out (``states``, ``labels``, ``transitions``: :meth:`repro.spec.automata.Spec.from_config`).
A new form of property is a translator and an entry here (its keys in
:class:`repro.base.schemas.SpecSchema`); :func:`repro.framework.build.spec_from_config` checks the
block's keys and calls :func:`translate`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

from repro.errors import SpecError
from repro.spec.automata import Spec, check_problem, output_dimension
from repro.spec.ltlf import spec_from_formula


@dataclass(frozen=True)
class SpecForm:
    """One form of a ``spec`` block: when it applies, and its translator ``(block, q) -> Spec``."""

    name: str
    applies: Callable[[Mapping], bool]
    translate: Callable[[Mapping, int | None], Spec]


def _ltlf(block: Mapping, output_dim: int | None) -> Spec:
    return spec_from_formula(block, output_dimension(block, output_dim), check_problem(block))


def _dfa(block: Mapping, output_dim: int | None) -> Spec:
    return Spec.from_config(block, output_dim=output_dim)


#: The forms, in the order they are tried.
SPEC_FORMS: tuple[SpecForm, ...] = (
    SpecForm("ltlf", lambda block: block.get("formula") is not None, _ltlf),
    SpecForm("dfa", lambda block: True, _dfa),
)


def translate(block: Mapping, output_dim: int | None = None) -> Spec:
    """The :class:`~repro.spec.automata.Spec` of a ``spec`` block (keys already checked), by its form.

    Raises
    ------
    SpecError
        No form applies, or the form's translator refuses the block (naming the key).
    """
    for form in SPEC_FORMS:
        if form.applies(block):
            return form.translate(block, output_dim)
    raise SpecError("the spec block has no form this tool translates", key="spec",
                    fix=f"give one of the forms {[f.name for f in SPEC_FORMS]}")
