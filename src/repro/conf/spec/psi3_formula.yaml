# ψ3 as a formula (same property as psi3.yaml): never leaving [-0.8, 0.8], reach [-0.45, 0.45]
# and dwell there for 4 steps in a row, or for 2 once inside [-0.1, 0.1] (X is the strong next:
# the steps must exist within the horizon).
defaults:
  - base_spec
  - _self_

name: psi3_formula
description: safe U ((core & X near) | (near & X near & X X near & X X X near)) (H = 40)
problem: satisfaction
horizon: 40
atoms:
  core: "[-0.1, 0.1]"
  near: "[-0.45, 0.45]"
  safe: "[-0.8, 0.8]"
formula: "safe U ((core & X near) | (near & X near & X X near & X X X near))"
