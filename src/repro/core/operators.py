"""The Bellman operators of :func:`repro.core.synthesis.synthesize` as objects.

Every operator of the synthesis has the same backward induction (:mod:`repro.core.synthesis`): per
step, E = Σ_x̂' V_n(x̂', q̲ or q̄) T̂(x̂' | x̂, û, ŵ) (+ the kernel's dropped mass in violation), the
Stackelberg saddle over (û, ŵ) (or Player II's reply to a given policy), then

    V_{n+1} = clip(scale · E* + offset, 0, 1)

rounded outward (towards the safe side) when the operator charges floating-point error.  What
differs between operators is only that transform, the value kept on dead DFA states (from which
F cannot be reached), whether the rounding of Σ V T̂ and of the outputs ĥ(x̂) is charged, and the
theorem the value rests on.  An operator is one :class:`BellmanOperator`; :data:`OPERATORS` lists
them by the name ``synthesis.operator`` gives.  A new operator is one instance here and a test.

Which value is a certificate is part of the operator: ``certificate=True`` means its value bounds
the concrete game's probability under every hypothesis the run checks (``sound``); an operator
without that (``paper``) names the operator that certifies its policy (``certified_by``), and
:func:`repro.framework.stages.synthesis_stage` evaluates the policy with it.

The Haesaert–Soudjani operator of the baseline (:mod:`repro.baselines.haesaert`, eqs. (41)–(43))
is not an instance: it iterates W = max{1_F, V} from V_0 = 0 and treats φ as a DFA-labelled state,
a different value convention, so it keeps its own loop (on the same transition operator
:meth:`repro.core.abstraction.Abstraction.expect`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from repro.errors import ConfigError


@dataclass(frozen=True)
class StepTransform:
    """V_{n+1} = clip(scale · E* + offset, 0, 1), rounded outward when ``outward``."""

    scale: float
    offset: float
    outward: bool


@dataclass(frozen=True)
class BellmanOperator:
    """One Bellman operator of the synthesis.

    Attributes
    ----------
    name
        The value of ``synthesis.operator``.
    theorem
        What the operator's value rests on (reported in results.json).
    certificate
        True when its value is a lower bound (satisfaction) / upper bound (violation) on the concrete
        game under the refined controller, given the run's checked hypotheses.
    certified_by
        For an operator that is no certificate: the operator that evaluates its policy.
    compared_with
        For a certificate: an operator whose value is reported beside it when δ > 0 (the paper's).
    charges_rounding
        Charge the floating-point error of Σ V T̂ (:attr:`Abstraction.rounding_bound`) and of the
        outputs ĥ(x̂) (widening Q'_ε), and round every step towards the safe side.
    """

    name: str
    theorem: str
    certificate: bool
    certified_by: str | None = None
    compared_with: str | None = None
    charges_rounding: bool = False

    def transform(self, delta: float, rounding: float, satisfaction: bool) -> StepTransform:
        """The affine map of one step, for δ and the per-step rounding bound."""
        raise NotImplementedError

    def dead_value(self, value: float, delta: float, satisfaction: bool) -> float:
        """The value of dead DFA states after one more step (0 before the first)."""
        return 0.0


@dataclass(frozen=True)
class SoundOperator(BellmanOperator):
    """max(0, Σ V T̂ − δ − r) (satisfaction) / min(1, Σ V T̂ + δ + r) (violation), r the rounding bound.

    The proof in :mod:`repro.core.synthesis` uses Theorem 4.5's unconditional δ only; dead
    states have value 0 exactly."""

    def transform(self, delta: float, rounding: float, satisfaction: bool) -> StepTransform:
        charge = float(np.nextafter(float(delta) + rounding, np.inf))   # δ + r, rounded up
        return StepTransform(1.0, -charge if satisfaction else charge, True)


@dataclass(frozen=True)
class PaperOperator(BellmanOperator):
    """(1 − δ) Σ V T̂ (satisfaction) / (1 − δ) Σ V T̂ + δ (violation): eqs. (5.9)–(5.11), (5.17)–(5.19).

    Valid under Assumption 5.2, which fails whenever δ > 0 (``tests/test_soundness.py``); its
    violation recursion gives dead states 1 − (1 − δ)^n, kept for reproduction."""

    def transform(self, delta: float, rounding: float, satisfaction: bool) -> StepTransform:
        return StepTransform(1.0 - float(delta), 0.0 if satisfaction else float(delta), False)

    def dead_value(self, value: float, delta: float, satisfaction: bool) -> float:
        return value if satisfaction else (1 - delta) * value + delta


SOUND = SoundOperator("sound", theorem="Theorem 4.5 (unconditional δ) and the rounding bound of Σ V T̂",
                      certificate=True, compared_with="paper", charges_rounding=True)
PAPER = PaperOperator("paper", theorem="Theorems 5.3/5.4 under Assumption 5.2 (fails for δ > 0)",
                      certificate=False, certified_by="sound")

#: The operators by name (``synthesis.operator``).
OPERATORS: dict[str, BellmanOperator] = {op.name: op for op in (SOUND, PAPER)}


def operator_named(operator: str | BellmanOperator) -> BellmanOperator:
    """The operator of that name (or the object itself), else a :class:`~repro.errors.ConfigError`."""
    if isinstance(operator, BellmanOperator):
        return operator
    if operator not in OPERATORS:
        raise ConfigError(f"unknown Bellman operator {operator!r}", key="synthesis.operator",
                          fix=f"use one of {list(OPERATORS)}")
    return OPERATORS[operator]
