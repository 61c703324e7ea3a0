"""The Bellman operators of :func:`repro.core.synthesis.synthesize` as objects.

Every operator of the package — ours and the Haesaert–Soudjani baseline — runs the one backward
induction of :func:`~repro.core.synthesis.synthesize`.  Per step, on the DFA states the operator
updates (:meth:`BellmanOperator.updated_states`):

1. the values before the step, W_n and the value w_n(φ) of the absorbing state φ
   (:meth:`BellmanOperator.values_before_step`);
2. E = Σ_x̂' W_n(x̂', q̲ or q̄) T̂(x̂' | x̂, û, ŵ) + w_n(φ) T̂(φ | x̂, û, ŵ) (+ the kernel's dropped mass
   in violation), q̲/q̄ the argmin/argmax of W_n(x̂', ·) over Q'_ε(x̂', q);
3. the Stackelberg saddle over (û, ŵ) (or Player II's reply to a given policy), then

       V_{n+1} = clip(scale · E* + offset, 0, 1)

   (:class:`StepTransform`), rounded outward (towards the safe side) when the operator charges
   floating-point error;
4. the values after the step on every DFA state and at φ (:meth:`BellmanOperator.values_after_step`).

What differs between operators is only that: the transform, the *value convention* (V_0, which
states are updated, W_n and φ's value, the states kept fixed), the rule for dead DFA states (from
which F cannot be reached), whether the rounding of Σ V T̂ and of the outputs ĥ(x̂) is charged, the
problems it is defined for and the theorem the value rests on.  An operator is one
:class:`BellmanOperator`; a new one is one instance (a subclass overriding what differs) and a
test, in one file.

The synthesis convention (``sound``, ``paper``; the defaults of :class:`BellmanOperator`)
    V_0 = 1_F; F is fixed at 1 and dead states at :meth:`~BellmanOperator.dead_value`; only the
    live states are updated; W_n = V_n; φ is failure whatever its letter (w(φ) = 0 in
    satisfaction, 1 in violation).
The Haesaert–Soudjani convention (``haesaert``, :data:`repro.baselines.haesaert.HAESAERT`, eqs. (41)–(43))
    V_0 = 0; every DFA state is updated by the formula (F and dead states too: there is no dead
    rule); W_n = max{1_F, V_n}; φ is a state carrying the letter ``spec.sink_letter``:
    w(φ, q) = W_n(φ, τ(q, L(φ))) and V_{n+1}(φ, q) = L(w(φ, q) − δ).  Its value at the start is
    S of eq. (43), the minimum of W_H over Q'_ε (computed by :func:`~repro.baselines.haesaert.haesaert_operator`).

The two conventions give different numbers on the same states (V_H on F is 1 against 1 − δ,
φ → F counts 0 against 1), which is the point of the comparison of Section 6.4; they share the
kernel, the saddle and the transform, so the comparison differs only in the operator.

Which value is a certificate is part of the operator: ``certificate=True`` means its value bounds
the concrete game's probability under every hypothesis the run checks (``sound``); an operator
without that (``paper``, ``haesaert``) names the operator that certifies its policy
(``certified_by``), and :func:`repro.framework.stages.synthesis_stage` evaluates the policy with it.
:data:`OPERATORS` lists the operators ``synthesis.operator`` offers; the baseline is not among them:
a run reports its non-certificate's value as the paper operator's (``guarantee_paper_operator``)
and reads values at q̄0 = τ(q0, L(h(x0))), where the baseline's start value is S (eq. (43)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from repro.errors import ConfigError

PROBLEMS = ("satisfaction", "violation")


@dataclass(frozen=True)
class StepTransform:
    """V_{n+1} = clip(scale · E* + offset, 0, 1), rounded outward when ``outward``."""

    scale: float
    offset: float
    outward: bool

    def apply(self, values: np.ndarray, satisfaction: bool) -> np.ndarray:
        """The transform on an array, operation by operation as the compiled saddle does it.

        Parameters
        ----------
        values
            E* (any shape).
        satisfaction
            The safe side of the outward rounding: down for satisfaction, up for violation.

        Returns
        -------
        numpy.ndarray
        """
        out = self.scale * np.asarray(values, dtype=float) + self.offset
        if self.outward:
            out = np.nextafter(out, -np.inf if satisfaction else np.inf)
        return np.clip(out, 0.0, 1.0)


@dataclass(frozen=True)
class ProductFacts:
    """What the backward induction knows of the DFA of D̂ ⊗ A, for the value convention.

    Attributes
    ----------
    accepting
        1_F, shape ``(|Q|,)`` bool.
    live
        q ∉ F from which F can be reached, shape ``(|Q|,)`` bool.
    sink_next
        τ(q, L(φ)), φ's letter applied to every state, shape ``(|Q|,)``.
    satisfaction
        Robust satisfaction (True) or worst-case violation.
    n_cells
        The number of grid cells.
    """

    accepting: np.ndarray
    live: np.ndarray
    sink_next: np.ndarray
    satisfaction: bool
    n_cells: int

    @property
    def dead(self) -> np.ndarray:
        """The states outside F from which F cannot be reached, shape ``(|Q|,)`` bool."""
        return ~self.live & ~self.accepting

    @property
    def failure(self) -> float:
        """The value of a failed run: 0 in satisfaction, 1 in violation."""
        return 0.0 if self.satisfaction else 1.0


@dataclass(frozen=True)
class BellmanOperator:
    """One Bellman operator of the synthesis; the defaults are the synthesis convention.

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
    problems
        The problem kinds it is defined for (``"satisfaction"``, ``"violation"``).
    """

    name: str
    theorem: str
    certificate: bool
    certified_by: str | None = None
    compared_with: str | None = None
    charges_rounding: bool = False
    problems: tuple[str, ...] = PROBLEMS

    def transform(self, delta: float, rounding: float, satisfaction: bool) -> StepTransform:
        """The affine map of one step, for δ and the per-step rounding bound."""
        raise NotImplementedError

    def dead_value(self, value: float, delta: float, satisfaction: bool) -> float:
        """The value of dead DFA states after one more step (0 before the first)."""
        return 0.0

    # ------------------------------------------------------------------ the value convention
    def updated_states(self, product: ProductFacts) -> np.ndarray:
        """The DFA states each step computes (indices): the live ones."""
        return np.flatnonzero(product.live)

    def initial_values(self, product: ProductFacts) -> tuple[np.ndarray, np.ndarray]:
        """V_0 on the cells, shape ``(|Q|, n_cells)``, and at φ, ``(|Q|,)``: 1_F; φ is failure on live states."""
        acc, live = product.accepting, product.live
        V = np.repeat(acc[:, None].astype(float), product.n_cells, axis=1)
        return V, np.where(acc, 1.0, np.where(live, product.failure, 0.0))

    def values_before_step(self, V: np.ndarray, V_phi: np.ndarray, product: ProductFacts,
                           rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """W_n on the cells (its extreme over Q'_ε is taken next), shape ``(|Q|, n_cells)``, and φ's value
        for each updated state, ``(len(rows),)``: V_n itself, and failure at φ."""
        return V, np.full(rows.size, product.failure)

    def values_after_step(self, V_rows: np.ndarray, V: np.ndarray, V_phi: np.ndarray, w_phi: np.ndarray | None,
                          product: ProductFacts, rows: np.ndarray, dead_value: float,
                          step: StepTransform) -> tuple[np.ndarray, np.ndarray]:
        """V_{n+1} on the cells and at φ from the step's values ``V_rows`` on ``rows``: F at 1, dead states
        (cells and φ) at ``dead_value``, φ of the other states unchanged.

        ``w_phi`` is what :meth:`values_before_step` gave for φ (None when no state is updated)."""
        V_new = np.empty_like(V)
        V_new[product.accepting] = 1.0
        V_new[product.dead] = dead_value
        if rows.size:
            V_new[rows] = V_rows
        V_phi = V_phi.copy()
        V_phi[product.dead] = dead_value
        return V_new, V_phi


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

#: The operators ``synthesis.operator`` offers, by name.
OPERATORS: dict[str, BellmanOperator] = {op.name: op for op in (SOUND, PAPER)}


def operator_named(operator: str | BellmanOperator) -> BellmanOperator:
    """The operator of that name (or the object itself), else a :class:`~repro.errors.ConfigError`."""
    if isinstance(operator, BellmanOperator):
        return operator
    if operator not in OPERATORS:
        raise ConfigError(f"unknown Bellman operator {operator!r}", key="synthesis.operator",
                          fix=f"use one of {list(OPERATORS)}")
    return OPERATORS[operator]
