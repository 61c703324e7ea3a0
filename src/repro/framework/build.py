"""Specifications from config: a hand-drawn DFA (:meth:`repro.spec.automata.Spec.from_config`) or an LTLf
formula over output regions (:func:`repro.spec.ltlf.spec_from_formula`), one entry point for both."""

from __future__ import annotations

from typing import Mapping

from repro.base.schemas import SpecSchema, check_keys
from repro.spec.automata import Spec, check_problem, output_dimension
from repro.spec.ltlf import spec_from_formula


def spec_from_config(cfg: Mapping, output_dim: int | None = None) -> Spec:
    """The property of a ``spec`` block: ``formula`` + ``atoms`` (LTLf), else an explicit DFA.

    Parameters
    ----------
    cfg
        The ``spec`` block.
    output_dim
        The number of outputs q of the model (rows of C); every region must have q sides.

    Examples
    --------
    >>> spec = spec_from_config({"name": "reach", "problem": "satisfaction", "horizon": 10,
    ...                          "atoms": {"goal": "[-0.3, 0.3]", "safe": "[-0.8, 0.8]"},
    ...                          "formula": "safe U goal"})
    >>> spec.dfa.n_states, spec.formula
    (3, 'safe U goal')
    """
    check_keys(SpecSchema, cfg, "spec")
    if cfg.get("formula") is None:
        return Spec.from_config(cfg, output_dim=output_dim)
    return spec_from_formula(cfg, output_dimension(cfg, output_dim), check_problem(cfg))
