# ψ3 (Section 6.2, DFA of Figure 4 reconstructed in shared/NOTES.md): within 2 s reach
# [-0.45, 0.45] and stay 3 steps (1 step after reaching [-0.1, 0.1]); never leave [-0.8, 0.8].
defaults:
  - base_spec
  - _self_

name: psi3
description: reach [-0.45,0.45] and dwell (shorter after [-0.1,0.1]) within 2 s, never leaving [-0.8,0.8] (H = 40)
problem: satisfaction
horizon: 40
states: [q0, q1, q2, q3, q4, q5]
initial: q0
accepting: [q4]
labels:
  p1: "[-0.1, 0.1]"
  p2: ["[-0.45, -0.1)", "(0.1, 0.45]"]
  p3: ["[-0.8, -0.45)", "(0.45, 0.8]"]
  p4: else
sink_letter: p4
transitions:
  q0: {p1: q3, p2: q1, p3: q0, p4: q5}
  q1: {p1: q3, p2: q2, p3: q0, p4: q5}
  q2: {p1: q3, p2: q3, p3: q0, p4: q5}
  q3: {p1: q4, p2: q4, p3: q0, p4: q5}
  q4: q4
  q5: q5
