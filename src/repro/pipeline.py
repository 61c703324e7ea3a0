"""Deprecated: the module was split into :mod:`repro.setup` (the stages), :mod:`repro.experiment`
(one run and its tasks) and :mod:`repro.runner` (the command line's ``task=paper``).

It re-exports their names for one release; import them from their new homes.
"""

from __future__ import annotations

import warnings

from .config import compose_experiment  # noqa: F401
from .experiment import (TASKS, results_record, run_synthesis, run_task, summary_lines,  # noqa: F401
                         write_outputs)
from .runner import paper_entry, run_paper  # noqa: F401
from .runner import run as run_experiment  # noqa: F401
from .setup import *  # noqa: F401,F403
from .setup import _plain  # noqa: F401

warnings.warn("repro.pipeline is deprecated: use repro.setup, repro.experiment and repro.runner",
              DeprecationWarning, stacklevel=2)
