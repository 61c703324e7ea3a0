# @package _global_
# Section 6.3 / Table 5: the grid-based error bound e of the compared works (Kamgarpour et al.
# 2011, Ding et al. 2013 via Soudjani et al. 2015) for ψ1, ψ2, ψ3 of the quadrotor, and for ψ1, ψ2
# their grid-based controller (plain DP, ε = δ = 0, same abstraction) next to ours, with Monte Carlo.
# The quadrotor settings come from the experiments quadrotor_psi1..3 (their groups and x0 / x̂0).
# Quick run: validation.n_runs=1000 comparison.horizon=20
defaults:
  - override /model: quadrotor
  - override /spec: psi1
  - override /abstraction: quadrotor_psi1
  - override /relation: paper_quadrotor

name: compare_grid_bound
task: compare_grid_bound

comparison:
  properties:              # property -> experiment config it is taken from
    psi1: quadrotor_psi1
    psi2: quadrotor_psi2
    psi3: quadrotor_psi3
  controllers: [psi1, psi2]   # the compared works cannot synthesise ψ3
  eta: [0.02, 0.02]        # grid size at which e is evaluated (Table 2)
  target: 1.0              # e of the required grid
  horizon: null            # null: each property's H; an integer shortens every run (e uses it too)
  monte_carlo: true        # also needs validation.enabled

validation:
  n_runs: 100000
