# ψ′ (Section 6.4, Figure 8): starting in [-2, 2], reach [-0.3, 0.3] avoiding |y| > 2 within 90 steps.
defaults:
  - base_spec
  - _self_

name: psi_prime
description: reach [-0.3, 0.3] while avoiding |y| > 2 within 90 steps
problem: satisfaction
horizon: 90
states: [q0, q1, q2]
initial: q0
accepting: [q1]
labels:
  p1: ["[-2, -0.3)", "(0.3, 2]"]
  p2: "[-0.3, 0.3]"
  p3: else
sink_letter: p3
transitions:
  q0: {p1: q0, p2: q1, p3: q2}
  q1: q1
  q2: q2
