"""Every task a run can perform, in one table, and the suites that run experiments as child runs.

:data:`TASKS` maps ``task`` (``task: <name>`` in an experiment's config, or ``task=<name>`` on the
command line) to ``run(cfg, out_dir) -> dict``; :func:`run` is what the Hydra application of
:mod:`repro.__main__`, :func:`repro.run` and the suites call.  Two tasks are suites
(:func:`run_suite`): ``paper`` (every experiment of the paper, then the paper's report) and
``benchmarks`` (the ARCH-COMP experiments, ``conf/experiment/benchmarks/<name>.yaml``, then their
comparison report).  Each item of a suite's ``experiments`` is composed, tracked as a nested MLflow
run and run in this process.  In ``benchmarks`` an experiment that is refused (a
:class:`~repro.errors.ReproError`, e.g. Algorithm 1 finding no relation) is recorded with its
message and the suite goes on: the report shows the row as "no certificate" with the reason.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Mapping

from repro.errors import ConfigError, ReproError
from repro.framework.build import RunConfig, compose_run, run_config
from repro.tasks.experiment import check_task, comparison_task, run_synthesis

Task = Callable[[RunConfig, "Path | None"], dict[str, Any]]


def run(cfg: Any, out_dir: Path | str | None = None) -> dict[str, Any]:
    """Run a composed config: its ``task`` of :data:`TASKS` (``synthesis`` when none is named).

    Parameters
    ----------
    cfg
        The composed config (a DictConfig or plain mapping with the groups ``model``,
        ``reduction``, ``spec``, ``abstraction``, ``relation``, ``synthesis`` and the keys
        ``name`` and ``initial``; a suite's ``experiments``), validated here, or the
        :class:`~repro.framework.build.RunConfig` of one already validated (not validated again).
    out_dir
        Where ``results.json`` and ``values.npz`` go; None writes nothing.

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    run_cfg = run_config(cfg)
    if run_cfg.task not in TASKS:
        raise ConfigError(f"unknown task {run_cfg.task!r}", key="task", fix=f"use one of {list(TASKS)}")
    return TASKS[run_cfg.task](run_cfg, None if out_dir is None else Path(out_dir))


def suite_entry(entry: Any) -> tuple[str, str, list[str]]:
    """An item of a suite's ``experiments``: an experiment name, or ``{name, experiment, overrides}``."""
    if isinstance(entry, str):
        return entry.rsplit("/", 1)[-1], entry, []
    if isinstance(entry, Mapping) and entry.get("experiment"):
        return (str(entry.get("name") or entry["experiment"]), str(entry["experiment"]),
                [str(o) for o in entry.get("overrides") or []])
    raise ConfigError(f"cannot read the experiment entry {entry!r}", key="experiments",
                      fix="give an experiment name or {name: ..., experiment: ..., overrides: [...]}")


def run_suite(run_cfg: RunConfig, out_dir: Path | None, *, keep_going: bool) -> dict[str, dict[str, Any]]:
    """Each item of ``experiments`` as a nested tracked child run; the records by name.

    With ``keep_going`` a child refused with a :class:`~repro.errors.ReproError` is recorded
    (``error``) and the suite goes on; otherwise the refusal ends the suite.
    """
    from repro.framework.tracking import Tracker

    records: dict[str, dict[str, Any]] = {}
    base = Path(out_dir) if out_dir is not None else None
    cfg = run_cfg.plain
    for entry in cfg.get("experiments") or []:
        name, experiment, extra = suite_entry(entry)
        sub = compose_run(experiment, list(cfg.get("overrides") or []) + extra).named(name)
        sub = sub.with_groups(tracking=dict(cfg.get("tracking") or {}))
        sub_dir = None if base is None else base / str(name)
        t0 = time.perf_counter()
        res: dict[str, Any] | None = None
        error = run_id = None
        try:
            with Tracker(sub.plain, sub_dir or Path.cwd(), nested=True) as tracker:
                res = run(sub, sub_dir)
                if sub_dir is not None:
                    tracker.log_results(res)
                run_id = tracker.run_id                  # the report links to the MLflow run
        except ReproError as exc:
            if not keep_going:
                raise
            error = str(exc)
        records[str(name)] = {"results": res, "error": error, "experiment": experiment, "run_id": run_id,
                              "wall_s": time.perf_counter() - t0,
                              "run_dir": None if sub_dir is None else str(sub_dir)}
        if keep_going:
            print(f"[{cfg.get('name') or 'suite'}] {name}: " + (f"REFUSED: {error}" if error else
                  f"guarantee {res.get('guarantee')}, {records[str(name)]['wall_s']:.1f} s"), flush=True)
    return records


def run_paper(run_cfg: RunConfig, out_dir: Path | None) -> dict[str, Any]:
    """``task=paper``: every experiment of the paper, each tracked as a child run, then the report."""
    records = run_suite(run_cfg, out_dir, keep_going=False)
    report_cfg = dict(run_cfg.plain.get("report") or {})
    summary = [f"ran {len(records)} experiments: {', '.join(records)}"]
    if report_cfg.get("enabled", True):
        from repro.report.paper import build_report
        paths = build_report(records, Path(report_cfg.get("dir") or "reports"),
                             str(report_cfg.get("name") or "paper_reproduction"))
        summary.append(f"report: {paths['md']} and {paths['html']}")
    return {"experiment": "paper", "experiments": list(records), "summary": summary,
            "metrics": {}}


def run_benchmarks(run_cfg: RunConfig, out_dir: Path | None) -> dict[str, Any]:
    """``task=benchmarks``: every ARCH-COMP benchmark experiment (child runs), then the comparison report."""
    report_cfg = dict(run_cfg.plain.get("report") or {})
    if report_cfg.get("enabled") is not False:        # its inputs checked before ten child runs, not after
        from repro.report.benchmarks import load_notes, load_published
        load_published(report_cfg.get("published"))
        load_notes(report_cfg.get("notes"))
    t_suite = time.perf_counter()
    records = run_suite(run_cfg, out_dir, keep_going=True)
    total = time.perf_counter() - t_suite
    summary = [f"ran {len(records)} benchmark experiments in {total:.1f} s: {', '.join(records)}"]
    if report_cfg.get("enabled") is not False:        # the report is written unless disabled
        from repro.report.benchmarks import build_benchmarks_report
        paths = build_benchmarks_report(records, Path(report_cfg.get("dir") or "reports"),
                                        str(report_cfg.get("name") or "benchmarks"),
                                        published=report_cfg.get("published"), total_s=total,
                                        notes=report_cfg.get("notes"))
        summary.append(f"report: {paths['md']} and {paths['csv']}")
    return {"experiment": "benchmarks", "experiments": list(records), "summary": summary, "metrics": {},
            "total_s": total}


#: Every task, by the name a config gives it: the one table.
TASKS: dict[str, Task] = {
    "synthesis": run_synthesis,
    "compare_grid_bound": comparison_task("compare_grid_bound"),
    "compare_haesaert": comparison_task("compare_haesaert"),
    "game_check": check_task("game_check"),
    "storm_check": check_task("storm_check"),
    "paper": run_paper,
    "benchmarks": run_benchmarks,
}
