# @package _global_
# Section 6.4 / Figure 9: our robust-satisfaction lower bound against the operator of
# Haesaert & Soudjani (2021, eq. (42)) on the comparison system (reduced to 1-D), ψ′, H = 90.
# relation=sdp runs Algorithm 1 instead of the published relation (δ = 0.1 below).
defaults:
  - override /model: comparison
  - override /reduction: comparison
  - override /spec: psi_prime
  - override /abstraction: comparison
  - override /relation: paper_comparison

name: compare_haesaert
task: compare_haesaert

abstraction:
  u_prime: {lo: [-3.0], hi: [3.0]}
relation:
  delta: 0.1               # the paper's δ (also used by relation=sdp)
  eps_range: [0.05, 1.0]   # Algorithm 1's search range (relation=sdp); ignored by the published relation

validation:
  enabled: false           # no Monte Carlo in this comparison

comparison:
  x0_prefix: [5.0, 5.0]    # x0 = [5; 5; x̃]
  x_tilde: {lo: -5.0, hi: 5.0, n: 101}

initial:
  x0: [5.0, 5.0, 0.0]      # not used (the comparison sweeps x̃); kept for the config contract
