# @package _global_
# ARCH-COMP19 CS1BAS (4-D building automation, issue 15): keep both zones in [19.5, 20.5]² for 6 steps
# from x0 = (20, 20, 33, 33). P = I and δ = 0 (R = R̂_r: γ2 = 0); the relation comes from Algorithm 1.
defaults:
  - override /model: cs1bas
  - override /reduction: identity
  - override /spec: stay_box_6
  - override /abstraction: cs1bas
  - override /relation: sdp

name: arch_cs1bas

relation:
  delta: 0.0
  eps_range: [0.01, 1.0]

validation:
  n_runs: 100000

initial:
  x0: [20.0, 20.0, 33.0, 33.0]
  x0_hat: null
