# @package _global_
# The running example ψ (Sections 2, 4.3, 6.1): reduction to 1-D, abstraction, relation, synthesis.
defaults:
  - override /model: running_example
  - override /reduction: running_example
  - override /spec: psi
  - override /abstraction: running_example
  - override /relation: paper_running_example

name: running_example_psi

initial:
  x0: [3.8, 4.1, 2.9]
  x0_hat: null
