# ψ2 (Section 6.2): starting in [-1, 1], y reaches [-0.5, 0.5] within 5 s. q2 is the trap.
defaults:
  - base_spec
  - _self_

name: psi2
description: starting from [-1, 1], y reaches [-0.5, 0.5] within 5 s (H = 100)
problem: satisfaction
horizon: 100
states: [q0, q1, q2]
initial: q0
accepting: [q1]
labels:
  p1: ["[-1, -0.5)", "(0.5, 1]"]
  p2: "[-0.5, 0.5]"
  p3: else
sink_letter: p3
transitions:
  q0: {p1: q0, p2: q1, p3: q2}
  q1: q1
  q2: q2
