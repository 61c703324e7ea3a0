# ψ1 as a formula (same property as psi1.yaml): y stays in [-0.7, 0.7] for one minute.
# A safety property, so problem: violation: the DFA accepts the bad prefixes, those of ¬formula.
defaults:
  - base_spec
  - _self_

name: psi1_formula
description: G safe, safe = [-0.7, 0.7] (H = 1200)
problem: violation
horizon: 1200
atoms:
  safe: "[-0.7, 0.7]"
formula: "G safe"
