# ψ1 (Section 6.2): y stays in [-0.7, 0.7] for one minute. F = {q1} holds the bad prefixes.
defaults:
  - base_spec
  - _self_

name: psi1
description: y stays in [-0.7, 0.7] for 1 minute (H = 1200)
problem: violation
horizon: 1200
states: [q0, q1]
initial: q0
accepting: [q1]
labels:
  p1: "[-0.7, 0.7]"
  p2: else
sink_letter: p2
transitions:
  q0: {p1: q0, p2: q1}
  q1: q1
