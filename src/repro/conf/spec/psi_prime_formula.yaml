# ψ′ as a formula (same property as psi_prime.yaml): reach [-0.3, 0.3] without leaving [-2, 2].
defaults:
  - base_spec
  - _self_

name: psi_prime_formula
description: safe U goal, safe = [-2, 2], goal = [-0.3, 0.3] (H = 90)
problem: satisfaction
horizon: 90
atoms:
  goal: "[-0.3, 0.3]"
  safe: "[-2, 2]"
formula: "safe U goal"
