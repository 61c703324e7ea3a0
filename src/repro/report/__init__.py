"""Reports: the paper against the reproduction (:mod:`~repro.report.paper`, Markdown and
HTML through :mod:`~repro.report.html`) and the ARCH-COMP benchmarks
(:mod:`~repro.report.benchmarks`).  ``python -m repro.report`` rebuilds the paper's report
from the tracked runs."""

from repro.report.paper import build_report, evaluate, load_claims, main, records_from_mlflow

__all__ = ["build_report", "evaluate", "load_claims", "main", "records_from_mlflow"]
