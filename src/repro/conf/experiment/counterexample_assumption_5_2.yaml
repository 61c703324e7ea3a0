# @package _global_
# Issue 10: the paper's operator (5.9) needs Assumption 5.2, which fails whenever δ > 0. The refined
# controller plays the paper operator's policy; results.json's `guarantee` is the sound operator's
# value for that policy (≈ 0), `guarantee_paper_operator` the paper's (≈ 18.4 %), the Monte Carlo
# the truth (0 of 20 000: P(0.01 ς ≥ 0.2) = Q(20) ≈ 3e-89 per step).
defaults:
  - override /model: counterexample
  - override /reduction: counterexample
  - override /spec: reach_band
  - override /abstraction: counterexample
  - override /relation: counterexample

name: counterexample_assumption_5_2

synthesis:
  operator: paper

validation:
  n_runs: 20000

initial:
  x0: [0.0]
  x0_hat: null
