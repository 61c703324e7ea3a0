# @package _global_
# The whole paper: every experiment, each tracked as a child run, then the report
# reports/paper_reproduction.md (and .html) comparing the paper with the reproduction.
name: paper
task: paper
experiments: [quadrotor_psi1, quadrotor_psi2, quadrotor_psi3, running_example_psi,
              compare_grid_bound, compare_haesaert, counterexample_assumption_5_2]
overrides: []          # applied to every experiment, e.g. [validation.n_runs=1000]
report:
  enabled: true
  name: paper_reproduction
  dir: reports
