# Top-level config of `python -m repro`. Pick an experiment: experiment=quadrotor_psi3.
defaults:
  - model: quadrotor
  - reduction: identity
  - spec: psi3
  - abstraction: quadrotor_psi3
  - relation: paper_quadrotor
  - solver: clarabel
  - synthesis: default
  - validation: default
  - executor: local
  - tracking: mlflow
  - _self_
  - experiment: null
  - override hydra/launcher: joblib   # sweeps (-m) run in parallel

name: custom      # experiments set their own name
task: synthesis   # or game_check (paynt cross-check, δ = 0); comparisons and paper set their own
check:            # task=game_check
  drop_below: 0.0 # drop transition entries below this; their mass counts as failure
  atol: 1.0e-9    # agreement required between the game solver and the engine
cache:
  enabled: true     # relation search and synthesis are cached by content
  dir: null         # null: $REPRO_CACHE_DIR or ./.cache/repro
resources:
  max_memory_gib: null   # a run whose estimated memory exceeds this is refused before it allocates; null: 70 % of available RAM
  max_mc_steps: 1.0e10   # Monte Carlo budget in realisation-steps (validation.n_runs × H); about 40 min per 1e10 on 2 cores
initial:
  x0: [-0.48, 0.45]
  x0_hat: null      # pin the abstract initial state (a point in its cell); null = Π_x((PᵀMP)⁻¹PᵀM x0)

hydra:
  run:
    dir: outputs/${name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  launcher:
    n_jobs: 2          # sweeps (-m) run in parallel with the joblib launcher
