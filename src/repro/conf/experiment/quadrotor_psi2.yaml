# @package _global_
# Quadrotor, property ψ2 (Section 6.2, Tables 2 and 4) with the paper's published relation.
defaults:
  - override /model: quadrotor
  - override /reduction: identity
  - override /spec: psi2
  - override /abstraction: quadrotor_psi2
  - override /relation: paper_quadrotor

name: quadrotor_psi2

abstraction:
  u_prime: {lo: [-0.12], hi: [0.12]}   # Û′ of the paper's relation: 13 of the 25 inputs
relation:
  delta: 0.0
  eps_range: [0.05, 0.4]               # Algorithm 1's range (relation=sdp), as Section 6.2 states it

initial:
  x0: [0.6, 0.1]
  # x0 lies on cell boundaries; the paper's values come from this cell (shared/NOTES.md).
  # results.json also reports the Π_x cell and the best cell related to x0.
  x0_hat: [0.59, 0.10]
