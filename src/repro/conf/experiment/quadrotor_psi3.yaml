# @package _global_
# Quadrotor, property ψ3 (Section 6.2, Tables 2 and 4) with the paper's published relation.
defaults:
  - override /model: quadrotor
  - override /reduction: identity
  - override /spec: psi3
  - override /abstraction: quadrotor_psi3
  - override /relation: paper_quadrotor

name: quadrotor_psi3

abstraction:
  u_prime: {lo: [-0.12], hi: [0.12]}   # Û′ of the paper's relation: 13 of the 25 inputs
relation:
  delta: 0.0
  eps_range: [0.05, 0.4]               # Algorithm 1's range (relation=sdp), as Section 6.2 states it

initial:
  x0: [-0.48, 0.45]
  # x0 lies on cell boundaries; the paper's values come from this cell (shared/NOTES.md).
  # results.json also reports the Π_x cell and the best cell related to x0.
  x0_hat: [-0.47, 0.44]
