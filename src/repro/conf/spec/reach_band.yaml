# Reach [0.2, 5] within 30 steps (the counterexample to Assumption 5.2).
defaults:
  - base_spec
  - _self_

name: reach_band
description: reach [0.2, 5] within 30 steps
problem: satisfaction
horizon: 30
states: [q0, q1]
initial: q0
accepting: [q1]
labels:
  goal: "[0.2, 5]"
  other: else
sink_letter: other
transitions:
  q0: {goal: q1, other: q0}
  q1: q1
