"""What turns configs into runs: the config schema and its guard, the build of objects from a
composed config (:mod:`~repro.framework.build`), the stages of a run
(:mod:`~repro.framework.stages`), the cache, the run's files, MLflow tracking, locks,
interrupts, provenance and the canonical test cases."""
