# @package _global_
# Written in YAML only, outside the package: run with
#   python -m repro --config-dir examples/user_config experiment=lane_keeping
defaults:
  - override /model: double_integrator
  - override /reduction: identity
  - override /spec: stay_in_lane
  - override /abstraction: double_integrator
  - override /relation: sdp          # let Algorithm 1 find the relation

name: lane_keeping
abstraction:
  u_prime: {lo: [-0.2], hi: [0.2]}   # Û′: leave the interface K(x − x̂) room inside U = [-1, 1]
relation:
  delta: 0.0
  eps_range: [0.02, 2.0]
initial:
  x0: [0.1, 0.0]
  x0_hat: null
validation:
  n_runs: 20000
