"""MLflow tracking of runs: params, metrics, artifacts, sweeps and failures.

The default store is embedded: a sqlite database ``mlflow.db`` in the working
directory with artifacts under ``mlruns/``; ``MLFLOW_TRACKING_URI`` (or
``tracking.uri``) overrides it.  Params are the flattened composed config,
metrics the guarantees, Monte Carlo estimates, ε, δ, error bounds, timings and
memory; artifacts are the files of the run directory.  A Hydra sweep is one
parent run with a child per job; a failed run is marked FAILED with its error.
See it all with ``mlflow ui --backend-store-uri sqlite:///mlflow.db``.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any, Mapping

from .cache import file_lock

DEFAULT_EXPERIMENT = "repro"
MAX_PARAM_CHARS = 500


def tracking_uri(cfg: Mapping | None = None, root: Path | None = None) -> str:
    """The tracking URI: ``MLFLOW_TRACKING_URI``, then ``tracking.uri``, then ./mlflow.db."""
    env = os.environ.get("MLFLOW_TRACKING_URI")
    if env:
        return env
    if cfg and cfg.get("uri"):
        return str(cfg["uri"])
    root = Path.cwd() if root is None else Path(root)
    return f"sqlite:///{(root / 'mlflow.db').resolve()}"


def flatten(d: Mapping, prefix: str = "") -> dict[str, Any]:
    """Nested mappings as dotted keys; lists as JSON text."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        elif isinstance(v, (list, tuple)):
            out[key] = json.dumps(v)
        else:
            out[key] = v
    return out


def metrics_of(results: Mapping) -> dict[str, float]:
    """The numbers of a results record that are worth plotting across runs."""
    keep = {}
    for key in ("value", "guarantee", "guarantee_best", "guarantee_projection", "guarantee_paper_operator",
                "epsilon", "delta"):
        if isinstance(results.get(key), (int, float)) and results.get(key) is not None:
            keep[key] = float(results[key])
    if "guarantee" in keep:
        keep["P_f"] = keep["guarantee"]
    for group in ("timings_s", "memory_gib", "sizes"):
        for k, v in (results.get(group) or {}).items():
            if isinstance(v, (int, float)):
                keep[f"{group}.{k}"] = float(v)
    emp = results.get("empirical") or {}
    for k in ("p", "ci_low", "ci_high", "input_faults", "step_latency_ms"):
        if isinstance(emp.get(k), (int, float)):
            keep[f"empirical.{k}"] = float(emp[k])
    if "p" in emp:
        keep["P_e"] = float(emp["p"])
    for k, v in (results.get("metrics") or {}).items():
        if isinstance(v, (int, float)):
            keep[k] = float(v)
    return keep


def _open_store(uri: str, experiment: str) -> None:
    """Point MLflow at ``uri`` and make ``experiment`` current, creating both at most once.

    Parallel sweep jobs would otherwise race to create the sqlite schema and the
    experiment; a lock file per store serialises that first contact.
    """
    import hashlib
    import tempfile

    import mlflow

    lock = Path(tempfile.gettempdir()) / f"repro-mlflow-{hashlib.sha1(uri.encode()).hexdigest()[:16]}.lock"
    with file_lock(lock):
        mlflow.set_tracking_uri(uri)
        if mlflow.get_experiment_by_name(experiment) is None:
            mlflow.create_experiment(experiment, artifact_location=(Path.cwd() / "mlruns").resolve().as_uri())
        mlflow.set_experiment(experiment)


class Tracker:
    """One tracked run (a context manager); does nothing when disabled.

    Parameters
    ----------
    cfg
        The composed config as a plain dict (``tracking`` group: ``enabled``,
        ``experiment``, ``uri``).
    run_dir
        The Hydra run directory whose files become artifacts.
    sweep_dir
        For a sweep job, the sweep directory: the parent run is created once
        per sweep (under a file lock) and this run becomes its child.
    nested
        Start as a child of the active run (the experiments of ``experiment=paper``).
    """

    def __init__(self, cfg: Mapping, run_dir: Path, sweep_dir: Path | None = None,
                 nested: bool = False):
        tcfg = dict(cfg.get("tracking") or {})
        self.nested = nested
        self.enabled = bool(tcfg.get("enabled", False))
        self.cfg, self.run_dir, self.sweep_dir = cfg, Path(run_dir), sweep_dir
        self.tcfg = tcfg
        self.run_id: str | None = None

    def __enter__(self) -> "Tracker":
        if not self.enabled:
            return self
        import mlflow

        logging.getLogger("mlflow").setLevel(logging.WARNING)
        logging.getLogger("alembic").setLevel(logging.WARNING)
        name = str(self.tcfg.get("experiment") or DEFAULT_EXPERIMENT)
        _open_store(tracking_uri(self.tcfg), name)
        parent = self._parent_run_id(mlflow) if self.sweep_dir is not None else None
        run = mlflow.start_run(run_name=str(self.cfg.get("name") or "run"), parent_run_id=parent,
                               nested=self.nested,
                               tags={"repro.experiment": str(self.cfg.get("name")),
                                     "repro.run_dir": str(self.run_dir)})
        self.run_id = run.info.run_id
        params = flatten({k: v for k, v in self.cfg.items() if k != "hydra"})
        mlflow.log_params({k[:250]: str(v)[:MAX_PARAM_CHARS] for k, v in params.items()})
        return self

    def _parent_run_id(self, mlflow) -> str:
        marker = self.sweep_dir / ".mlflow_parent"
        with file_lock(self.sweep_dir / ".mlflow_lock"):
            if marker.exists():
                return marker.read_text().strip()
            client = mlflow.tracking.MlflowClient()
            exp = mlflow.get_experiment_by_name(str(self.tcfg.get("experiment") or DEFAULT_EXPERIMENT))
            parent = client.create_run(exp.experiment_id, run_name=f"sweep {self.sweep_dir.name}",
                                       tags={"repro.sweep_dir": str(self.sweep_dir)})
            marker.write_text(parent.info.run_id)
            return parent.info.run_id

    def log_results(self, results: Mapping) -> None:
        """Log the metrics of a results record and every file of the run directory."""
        if not self.enabled:
            return
        import mlflow

        mlflow.log_metrics(metrics_of(results))
        from .io import MANIFEST, manifest_ok
        if (self.run_dir / MANIFEST).exists() and not manifest_ok(self.run_dir):
            mlflow.set_tag("repro.outputs", "incomplete: manifest.json does not match the files")
            return
        for path in sorted(self.run_dir.rglob("*")):
            if path.is_file() and not path.name.endswith(".tmp") and path.name != ".mlflow_lock":
                rel = path.relative_to(self.run_dir).parent
                mlflow.log_artifact(str(path), artifact_path=None if str(rel) == "." else str(rel))

    def __exit__(self, exc_type, exc, tb) -> bool:
        if not self.enabled:
            return False
        import mlflow

        if exc is not None:
            mlflow.set_tag("error", str(getattr(exc, "describe", lambda: str(exc))())[:5000])
            mlflow.end_run(status="FAILED")
        else:
            mlflow.end_run(status="FINISHED")
        return False


def finish_sweep_parent(sweep_dir: Path, cfg: Mapping) -> None:
    """Close a sweep's parent run (FINISHED unless a child failed)."""
    marker = Path(sweep_dir) / ".mlflow_parent"
    if not marker.exists():
        return
    import mlflow

    mlflow.set_tracking_uri(tracking_uri(dict(cfg.get("tracking") or {})))
    client = mlflow.tracking.MlflowClient()
    parent = marker.read_text().strip()
    run = client.get_run(parent)
    children = client.search_runs([run.info.experiment_id],
                                  filter_string=f"tags.mlflow.parentRunId = '{parent}'")
    status = "FAILED" if any(c.info.status == "FAILED" for c in children) else "FINISHED"
    client.set_terminated(parent, status=status)


def record_failure(argv: list[str], message: str, cfg: Mapping | None = None) -> None:
    """Track a run that was refused before it started: status FAILED, tag ``error``."""
    import mlflow

    logging.getLogger("mlflow").setLevel(logging.WARNING)
    _open_store(tracking_uri(cfg), DEFAULT_EXPERIMENT)
    with mlflow.start_run(run_name="refused: " + " ".join(argv)[:200]) as run:
        mlflow.log_param("overrides", " ".join(argv)[:MAX_PARAM_CHARS])
        mlflow.set_tag("error", message[:5000])
    mlflow.tracking.MlflowClient().set_terminated(run.info.run_id, status="FAILED")
