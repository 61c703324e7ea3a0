# @package _global_
# The running example ψ (Sections 2, 4.3, 6.1): reduction to 1-D, abstraction, relation, synthesis.
defaults:
  - override /model: running_example
  - override /reduction: running_example
  - override /spec: psi
  - override /abstraction: running_example
  - override /relation: paper_running_example

name: running_example_psi

abstraction:
  u_prime: {lo: [-1.5], hi: [1.5]}
relation:
  delta: 0.001                         # the paper's δ (also for relation=sdp)
  eps_range: [0.05, 1.0]               # Algorithm 1's range (relation=sdp), as Section 4.3 states it

initial:
  x0: [3.8, 4.1, 2.9]
  x0_hat: null

# Section 6.1: the abstraction without reduction, for the memory comparison (10⁶ states,
# 1.25·10⁵ inputs, 10 adversary inputs).
unreduced:
  region: {lo: [-12.0, -12.0, -12.0], hi: [12.0, 12.0, 12.0]}
  eta: [0.24, 0.24, 0.24]
  u: {lo: [-1.5, -1.5, -1.5], hi: [1.5, 1.5, 1.5], eta: [0.06, 0.06, 0.06]}
  w: {lo: [-0.5], hi: [0.5], eta: [0.1]}
