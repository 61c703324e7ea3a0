# ψ (running example) as a formula, for the DFA as shipped in psi.yaml (its q0 edges on
# [-2, -1.8) and |y| > 2 are a guess, see shared/NOTES.md): starting in [0, 2], stay in
# [-2, 2]; starting elsewhere, stay in [-1.8, 1.8]. A safety property: problem: violation.
defaults:
  - base_spec
  - _self_

name: psi_formula
description: (upper -> G wide) & (!upper -> G narrow) (H = 20)
problem: violation
horizon: 20
atoms:
  upper: "[0, 2]"
  wide: "[-2, 2]"
  narrow: "[-1.8, 1.8]"
formula: "(upper -> G wide) & (!upper -> G narrow)"
