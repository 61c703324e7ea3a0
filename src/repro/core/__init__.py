"""The method of the paper on a game: models and their reduction (Section 4), the finite
abstraction, the Bellman operators and synthesis (Section 5), the adversaries, the refined
controller C̃_ρ and its Monte Carlo validation, the executors that spread that work and the
memory estimate that guards it.  Knows nothing of Hydra, OmegaConf, MLflow or a run's files."""
