# Top-level config of `python -m repro`. Pick an experiment: experiment=quadrotor_psi3.
defaults:
  - base_config        # the schema of the top level (repro.base.schemas.RunSchema): the groups' own bases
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

# Top-level keys and their defaults are in repro.base.schemas.RunSchema: name, task (synthesis,
# game_check, storm_check; comparisons and paper set their own), check (drop_below, atol), cache
# (enabled, dir: $REPRO_CACHE_DIR or ./.cache/repro), resources (max_memory_gib: 70 % of the
# available RAM, max_mc_steps: 1e10).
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
