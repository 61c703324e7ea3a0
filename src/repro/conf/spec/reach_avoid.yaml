# The worked example of the README: within 3 s, reach [-0.4, 0.4] and stay there for the next
# step too, without leaving [-0.8, 0.8] before; written as a formula over two atoms.
#   python -m repro experiment=quadrotor_psi3 spec=reach_avoid
defaults:
  - base_spec
  - _self_

name: reach_avoid
description: safe U (goal & X goal), safe = [-0.8, 0.8], goal = [-0.4, 0.4] (H = 60)
problem: satisfaction          # or violation: then F holds the bad prefixes, the DFA of the negated formula
horizon: 60
atoms:                         # atomic propositions: regions of the output space (boxes for q > 1)
  goal: "[-0.4, 0.4]"
  safe: "[-0.8, 0.8]"
formula: "safe U (goal & X goal)"
