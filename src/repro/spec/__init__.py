"""Specifications: DFAs (:mod:`~repro.spec.automata`), LTLf formulas translated to DFAs
(:mod:`~repro.spec.ltlf`) and operations on DFAs (:mod:`~repro.spec.dfa_ops`)."""
