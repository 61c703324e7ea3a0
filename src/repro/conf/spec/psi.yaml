# ψ (running example, Figure 1, reconstructed in shared/NOTES.md): within 20 steps, starting in
# [0, 2] stay in [-2, 2]; starting in [-1.8, 0) stay in [-1.8, 1.8]. F = {q3} holds the bad prefixes.
# q0's p4/p5 edges are a guess (the figure is missing); from the paper's x0 the run starts in q1.
defaults:
  - base_spec
  - _self_

name: psi
description: within 20 steps, from [0,2] stay in [-2,2]; from [-1.8,0) stay in [-1.8,1.8]
problem: violation
horizon: 20
states: [q0, q1, q2, q3]
initial: q0
accepting: [q3]
labels:
  p1: "[0, 1.8]"
  p2: "[-1.8, 0)"
  p3: "(1.8, 2]"
  p4: "[-2, -1.8)"
  p5: else
sink_letter: p5
transitions:
  q0: {p1: q1, p3: q1, p2: q2, p4: q3, p5: q3}
  q1: {p1: q1, p2: q1, p3: q1, p4: q1, p5: q3}
  q2: {p1: q2, p2: q2, p3: q3, p4: q3, p5: q3}
  q3: q3
