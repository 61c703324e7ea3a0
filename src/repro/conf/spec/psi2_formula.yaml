# ψ2 as a formula (same property as psi2.yaml): staying in [-1, 1], reach [-0.5, 0.5] within 5 s.
defaults:
  - base_spec
  - _self_

name: psi2_formula
description: safe U goal, safe = [-1, 1], goal = [-0.5, 0.5] (H = 100)
problem: satisfaction
horizon: 100
atoms:
  goal: "[-0.5, 0.5]"
  safe: "[-1, 1]"
formula: "safe U goal"
