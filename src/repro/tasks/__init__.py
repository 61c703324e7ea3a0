"""The tasks a run performs: one experiment and its table of tasks
(:mod:`~repro.tasks.experiment`), the comparisons with the baselines, the cross-check tasks,
unbounded horizons, the ARCH-COMP benchmark suite and the command line's ``task=paper``
(:mod:`~repro.tasks.runner`)."""
