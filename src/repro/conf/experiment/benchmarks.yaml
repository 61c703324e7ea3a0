# @package _global_
# The ARCH-COMP stochastic-category benchmarks (issue 23): one experiment per benchmark and variant
# (conf/experiment/benchmarks/*.yaml), each tracked as a child run, then reports/benchmarks.md and .csv
# beside the published results of experiments/published_results.yaml (repro.tasks.runner).
name: benchmarks
task: benchmarks
experiments:
  - {name: bas4d_arch19, experiment: benchmarks/bas4d_arch19}
  - {name: bas4d_impact, experiment: benchmarks/bas4d_impact}
  - {name: bas7d_sreachtools, experiment: benchmarks/bas7d_sreachtools}
  - {name: integrator_chain_2, experiment: benchmarks/integrator_chain_2}
  - {name: integrator_chain_3, experiment: benchmarks/integrator_chain_3}
  - {name: integrator_chain_5, experiment: benchmarks/integrator_chain_5}
  - {name: package_delivery_archcomp, experiment: benchmarks/package_delivery_archcomp}
  - {name: package_delivery_syscore, experiment: benchmarks/package_delivery_syscore}
  - {name: patrol_robot_disturbance, experiment: benchmarks/patrol_robot_disturbance}
  - {name: anaesthesia_fully_automated, experiment: benchmarks/anaesthesia_fully_automated}
overrides: []          # applied to every experiment, e.g. [validation.n_runs=1000]
report:
  enabled: true
  name: benchmarks
  dir: reports
  published: null      # null: experiments/published_results.yaml of the source tree
  notes: null          # null: experiments/benchmark_notes.yaml (measured shortfalls of our rows)
