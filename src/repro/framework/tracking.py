"""MLflow tracking of runs: params, metrics, artifacts, sweeps and failures.

The default store is embedded: a sqlite database ``mlflow.db`` in the working
directory with artifacts under ``mlruns/``; ``MLFLOW_TRACKING_URI`` (or
``tracking.uri``) overrides it.  Params are the flattened composed config,
metrics the guarantees, Monte Carlo estimates, ε, δ, error bounds, timings and
memory; artifacts are the files of the run directory.  A Hydra sweep is one
parent run with a child per job; a failed run is marked FAILED with its error.
See it all with ``mlflow ui --backend-store-uri sqlite:///mlflow.db``.

Faults: every run is tagged with its host and PID (``repro.host``, ``repro.pid``,
``repro.pid_start``); SIGTERM and SIGINT end it as KILLED with a message
(:mod:`repro.framework.interrupts`); a RUNNING run whose process is gone (SIGKILL, a
crash) is marked KILLED the next time a run opens the store on that host
(:func:`reap_stale_runs`); an interrupted sweep's driver ends its parent run and the
children still RUNNING as KILLED (:func:`end_interrupted_sweep`).  A store that cannot be
used (read-only, corrupt, locked for longer than ``REPRO_LOCK_TIMEOUT`` seconds, an
``http(s)://`` server that does not answer within ``REPRO_TRACKING_TIMEOUT`` seconds:
:func:`probe_server`) gives a :class:`TrackingWarning` and the run goes on untracked; its
files are in its run directory all the same.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import logging
import os
import re
import socket
import urllib.error
import urllib.parse
import urllib.request
import warnings
from pathlib import Path
from typing import Any, Mapping

from repro.base.environment import seconds
from repro.errors import ReproError
from repro.framework.interrupts import interruption_message
from repro.framework.locks import file_lock, user_lock_dir

DEFAULT_EXPERIMENT = "repro"
MAX_PARAM_CHARS = 500
#: Environment variable naming the PID of the process that drives a sweep (set by the CLI).
DRIVER_PID_ENV = "REPRO_DRIVER_PID"


class TrackingWarning(RuntimeWarning):
    """The MLflow store could not be used; the run goes on untracked."""


class StoreUnreachable(ReproError):
    """No MLflow tracking server answers at an ``http(s)://`` tracking URI."""


def lock_timeout() -> float:
    """Seconds to wait for the store's and a sweep's lock (``REPRO_LOCK_TIMEOUT``, default 60)."""
    return seconds("REPRO_LOCK_TIMEOUT")


def probe_server(uri: str, timeout: float | None = None) -> None:
    """Check once, within ``timeout`` seconds, that an ``http(s)://`` tracking server answers.

    MLflow's client retries a server that is down for minutes before it fails; one GET of
    ``<uri>/health`` tells at once.  Any HTTP answer (also an error status) counts; other
    URIs (sqlite, file, databricks) are not probed.

    Parameters
    ----------
    timeout
        Seconds; None: ``REPRO_TRACKING_TIMEOUT`` (default 5).

    Raises
    ------
    StoreUnreachable
        When nothing answers (refused, unreachable, no answer in time), naming the URI.
    """
    if urllib.parse.urlsplit(uri).scheme.lower() not in ("http", "https"):
        return
    timeout = seconds("REPRO_TRACKING_TIMEOUT") if timeout is None else float(timeout)
    try:
        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout) as resp:
            resp.read(64)
    except urllib.error.HTTPError:
        return                                   # the server answered, with an error status
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        why = f"no answer within {timeout:g} s" if isinstance(reason, (socket.timeout, TimeoutError)) else \
            " ".join(str(reason).split())
        raise StoreUnreachable(f"no MLflow tracking server answers at {uri} ({why})", key="MLFLOW_TRACKING_URI",
                               fix="start the server (mlflow server ...), correct MLFLOW_TRACKING_URI, or run "
                                   "with tracking=none; REPRO_TRACKING_TIMEOUT sets the wait") from None


def use_store(uri: str) -> None:
    """Point MLflow at ``uri`` after :func:`probe_server` (which raises when nothing answers)."""
    import mlflow

    probe_server(uri)
    mlflow.set_tracking_uri(uri)


def tracking_off(reason: str, uri: str | None = None) -> None:
    """Warn that tracking is off for this run, and why."""
    where = f" ({uri})" if uri else ""
    warnings.warn(f"tracking is off for this run: the MLflow store{where} cannot be used: {reason}. "
                  "The run's files are still written to its run directory. Fix: repair or move the "
                  "store (MLFLOW_TRACKING_URI, tracking.uri) or run with tracking=none",
                  TrackingWarning, stacklevel=3)


def _fault(exc: BaseException) -> str:
    """A store fault in one line: a ReproError's message, else the deepest cause of the
    exception (``OperationalError: attempt to write a readonly database``)."""
    seen = {id(exc)}
    while not hasattr(exc, "describe"):
        nxt = exc.__cause__ or (None if exc.__suppress_context__ else exc.__context__)
        if nxt is None or id(nxt) in seen:
            break
        exc = nxt
        seen.add(id(exc))
    text = " ".join(str(getattr(exc, "describe", lambda: str(exc))()).split())
    text = re.split(r" \[SQL: | \(Background on this error", text)[0]
    return f"{type(exc).__name__}: {text[:400]}"


def quiet_mlflow() -> None:
    """MLflow's and alembic's logs to warnings only; the store's own error log (a traceback per
    failed query) off: a store fault is reported once, by :func:`tracking_off`."""
    logging.getLogger("mlflow").setLevel(logging.WARNING)
    logging.getLogger("alembic").setLevel(logging.WARNING)
    logging.getLogger("mlflow.store.db.utils").setLevel(logging.CRITICAL)


def process_start(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks since boot (Linux), to tell a reused PID."""
    try:
        text = Path(f"/proc/{int(pid)}/stat").read_text()
    except (OSError, ValueError):
        return None
    fields = text.rsplit(")", 1)[-1].split()
    return fields[19] if len(fields) > 19 else None


def process_alive(pid: int, start: str | None = None) -> bool:
    """Whether process ``pid`` (started at ``start``, if known) still runs on this host."""
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass                      # another user's process: alive
    except (OverflowError, ValueError):
        return False
    now = process_start(pid)
    return not (start and now and now != start)


def process_tags(pid: int | None = None) -> dict[str, str]:
    """``repro.host``, ``repro.pid`` and ``repro.pid_start`` of a process (default: this one)."""
    pid = os.getpid() if pid is None else int(pid)
    return {"repro.host": socket.gethostname(), "repro.pid": str(pid),
            "repro.pid_start": process_start(pid) or ""}


def reap_stale_runs(client, host: str | None = None) -> list[str]:
    """Mark KILLED every RUNNING run of ``host`` (default: this one) whose process is gone.

    Returns
    -------
    list of str
        The run ids marked KILLED.
    """
    host = socket.gethostname() if host is None else host
    ids = [e.experiment_id for e in client.search_experiments()]
    if not ids:
        return []
    runs = client.search_runs(ids, filter_string=f"attributes.status = 'RUNNING' and tags.`repro.host` = '{host}'")
    reaped = []
    for run in runs:
        tags = run.data.tags
        pid = tags.get("repro.pid", "")
        if not pid.isdigit() or process_alive(int(pid), tags.get("repro.pid_start") or None):
            continue
        now = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
        client.set_tag(run.info.run_id, "error",
                       f"marked KILLED at {now}: its process {pid} on {host} ended without closing the run "
                       "(SIGKILL, out of memory, a crash or a power cut)")
        client.set_terminated(run.info.run_id, status="KILLED")
        reaped.append(run.info.run_id)
    return reaped


def store_lock(uri: str) -> Path:
    """The lock file that serialises the first contact with a store (in the per-user lock dir)."""
    return user_lock_dir() / f"mlflow-{hashlib.sha256(uri.encode()).hexdigest()[:16]}.lock"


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


#: What MLflow accepts in a parameter or metric name (mlflow.utils.validation): alphanumerics, ``_ - . / :``
#: and spaces, at most 250 characters.
_MLFLOW_NAME = re.compile(r"[^A-Za-z0-9_\-. /:]")


def mlflow_names(values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` under names MLflow accepts: a letter ``lane(|y|>0.1)`` in a key becomes ``lane__y__0.1_``
    with 8 hex digits of the original key's SHA-256 (distinct keys stay distinct); valid keys are kept.

    MLflow refuses the whole batch for one bad name, and a run went untracked for a letter name."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = str(key)
        if _MLFLOW_NAME.search(name) or len(name) > 250:
            digest = hashlib.sha256(name.encode()).hexdigest()[:8]
            name = f"{_MLFLOW_NAME.sub('_', name)[:240]}~{digest}".replace("~", "_")
        out[name] = value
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
    experiment; a lock file per store (:func:`store_lock`, waited for at most
    ``REPRO_LOCK_TIMEOUT`` seconds) serialises that first contact.  Runs left RUNNING by a
    process of this host that is gone are marked KILLED (:func:`reap_stale_runs`).

    Raises
    ------
    LockTimeout
        When another process holds the lock for longer (the message names it).
    StoreUnreachable
        When the URI is a tracking server that does not answer (:func:`probe_server`).
    """
    import mlflow

    probe_server(uri)
    with file_lock(store_lock(uri), timeout=lock_timeout(), purpose=f"opening the MLflow store {uri}"):
        mlflow.set_tracking_uri(uri)
        if mlflow.get_experiment_by_name(experiment) is None:
            mlflow.create_experiment(experiment, artifact_location=(Path.cwd() / "mlruns").resolve().as_uri())
        mlflow.set_experiment(experiment)
        reap_stale_runs(mlflow.tracking.MlflowClient())


class Tracker:
    """One tracked run (a context manager); does nothing when disabled.

    By default (``tracking.background``) MLflow is driven from a helper process
    (:mod:`repro.framework.tracking_process`; not for a sweep's job, ``sweep_dir``, whose
    sweep keeps the cores busy): entering starts it and returns at once, so that
    importing MLflow and opening the store (seconds) overlap the run instead of preceding it;
    leaving waits until the helper has logged and ended the run, so that a ``with`` block that
    has returned left the same store, warnings and :attr:`enabled` as the in-process tracker.

    Parameters
    ----------
    cfg
        The composed config as a plain dict (``tracking`` group: ``enabled``,
        ``experiment``, ``uri``, ``background``).
    run_dir
        The Hydra run directory whose files become artifacts.
    sweep_dir
        For a sweep job, the sweep directory: the parent run is created once
        per sweep (under a file lock) and this run becomes its child.
    nested
        Start as a child of the active run (the experiments of ``experiment=paper``).
    parent_run_id
        Start as a child of this run (the helper's way of nesting in a caller's active run).
    owner_pid
        The process the run belongs to (its ``repro.pid`` tag); default: this one.
    """

    def __init__(self, cfg: Mapping, run_dir: Path, sweep_dir: Path | None = None,
                 nested: bool = False, parent_run_id: str | None = None, owner_pid: int | None = None):
        from repro.base.schemas import TrackingSchema

        tcfg = dict(cfg.get("tracking") or {})
        self.nested = nested
        self.enabled = bool(tcfg.get("enabled"))
        # a sweep's jobs keep every core busy: a helper there only competes with them (a sweep of
        # 6 jobs on 2 cores took 14-17 s with helpers, 12 s in-process), so they track in-process
        self.background = bool(tcfg.get("background", TrackingSchema.background)) and sweep_dir is None
        self.cfg, self.run_dir, self.sweep_dir = cfg, Path(run_dir), sweep_dir
        self.tcfg = tcfg
        self.owner_pid = os.getpid() if owner_pid is None else int(owner_pid)
        self._parent = parent_run_id
        self._run_id: str | None = None
        self._parent_run_id: str | None = None
        self.uri: str | None = None
        self._remote = None              # the helper's handle of this run (background mode)

    @property
    def run_id(self) -> str | None:
        """The MLflow run id (None: not tracked); in background mode, waits for the helper's start."""
        if self._remote is not None:
            self._remote.started()
        return self._run_id

    @property
    def parent_run_id(self) -> str | None:
        """The sweep's parent run id (a sweep job), else None; waits like :attr:`run_id`."""
        if self._remote is not None:
            self._remote.started()
        return self._parent_run_id

    def __enter__(self) -> "Tracker":
        if not self.enabled:
            return self
        if self.background:
            from repro.framework.tracking_process import open_remote

            self.uri = tracking_uri(self.tcfg)
            try:
                self._remote = open_remote(self)
            except OSError as exc:            # no helper process could start: the run goes on untracked
                self.turn_off(f"the tracking helper process could not start: {exc}")
            return self
        try:
            self._start()
        except Exception as exc:  # noqa: BLE001 - a broken store must not stop the run
            self._abandon(exc)
        except BaseException as exc:          # SIGTERM, SIGINT while starting
            self._end(exc)
            raise
        return self

    def _start(self) -> None:
        import mlflow

        quiet_mlflow()
        name = str(self.tcfg.get("experiment") or DEFAULT_EXPERIMENT)
        self.uri = tracking_uri(self.tcfg)
        _open_store(self.uri, name)
        parent = self._parent_run_id_of_sweep(mlflow) if self.sweep_dir is not None else self._parent
        self._parent_run_id = parent if self.sweep_dir is not None else None
        run = mlflow.start_run(run_name=str(self.cfg.get("name") or "run"), parent_run_id=parent,
                               nested=self.nested,
                               tags={"repro.experiment": str(self.cfg.get("name")),
                                     "repro.run_dir": str(self.run_dir), **process_tags(self.owner_pid)})
        self._run_id = run.info.run_id
        params = flatten({k: v for k, v in self.cfg.items() if k != "hydra"})
        mlflow.log_params(mlflow_names({k: str(v)[:MAX_PARAM_CHARS] for k, v in params.items()}))

    def _abandon(self, exc: BaseException) -> None:
        """Turn tracking off after a store fault: warn, and close the run if it was started."""
        if self._run_id is not None:
            with contextlib.suppress(Exception):
                import mlflow
                mlflow.end_run(status="FAILED")
        self.turn_off(_fault(exc))

    def _parent_run_id_of_sweep(self, mlflow) -> str:
        marker = self.sweep_dir / ".mlflow_parent"
        with file_lock(self.sweep_dir / ".mlflow_lock", timeout=lock_timeout(),
                       purpose=f"creating the parent run of the sweep {self.sweep_dir}"):
            if marker.exists():
                return marker.read_text().strip()
            client = mlflow.tracking.MlflowClient()
            exp = mlflow.get_experiment_by_name(str(self.tcfg.get("experiment") or DEFAULT_EXPERIMENT))
            driver = os.environ.get(DRIVER_PID_ENV, "")
            parent = client.create_run(exp.experiment_id, run_name=f"sweep {self.sweep_dir.name}",
                                       tags={"repro.sweep_dir": str(self.sweep_dir),
                                             **process_tags(int(driver) if driver.isdigit() else None)})
            marker.write_text(parent.info.run_id)
            return parent.info.run_id

    def log_results(self, results: Mapping) -> None:
        """Log the metrics of a results record and every file of the run directory."""
        if not self.enabled:
            return
        if self._remote is not None:
            self._remote.log_results(results)
            return
        import mlflow

        try:
            mlflow.log_metrics(mlflow_names(metrics_of(results)))
            env = results.get("environment") or {}
            if env:
                mlflow.set_tags({f"repro.env.{k}": str(v)[:MAX_PARAM_CHARS] for k, v in env.items()})
            from repro.framework.io import MANIFEST, manifest_ok
            if (self.run_dir / MANIFEST).exists() and not manifest_ok(self.run_dir):
                mlflow.set_tag("repro.outputs", "incomplete: manifest.json does not match the files")
                return
            for path in sorted(self.run_dir.rglob("*")):
                if path.is_file() and not path.name.endswith(".tmp") and path.name != ".mlflow_lock":
                    rel = path.relative_to(self.run_dir).parent
                    mlflow.log_artifact(str(path), artifact_path=None if str(rel) == "." else str(rel))
        except Exception as exc:  # noqa: BLE001 - a broken store must not lose the run's results
            self._abandon(exc)

    def _end(self, exc: BaseException | None) -> None:
        """End the run: FINISHED, KILLED (a signal) or FAILED (an error), with its message."""
        status, message = ending(exc)
        if self._remote is not None:
            self._remote.end(status, message)
            return
        self.finish(status, message)

    def finish(self, status: str, message: str | None) -> None:
        """End the started run (in this process) with ``status`` and its ``error`` tag ``message``."""
        if self._run_id is None:
            return
        import mlflow

        try:
            if message:
                mlflow.set_tag("error", message[:5000])
            mlflow.end_run(status=status)
        except Exception as err:  # noqa: BLE001 - a broken store must not hide the run's own outcome
            self.turn_off(_fault(err))

    def warn(self, text: str) -> None:
        """Give a tracking warning (of the helper's run) here."""
        warnings.warn(text, TrackingWarning, stacklevel=3)

    def turn_off(self, reason: str) -> None:
        """Tracking is off for this run (a store or helper fault), with a warning saying why."""
        self.enabled = False
        tracking_off(reason, self.uri)

    @staticmethod
    def reply_limit() -> float:
        """Seconds a helper's reply may take: ``REPRO_LOCK_TIMEOUT`` (its default when the value
        is refused: the helper reports the refusal as the run's fault) + ``REPLY_GRACE_S``."""
        from repro.base.environment import VARIABLES
        from repro.framework.tracking_process import REPLY_GRACE_S

        try:
            return lock_timeout() + REPLY_GRACE_S
        except ReproError:
            return float(VARIABLES["REPRO_LOCK_TIMEOUT"].default) + REPLY_GRACE_S

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self.enabled or self._remote is not None:     # a helper's run is always closed there
            self._end(exc)
        return False


def ending(exc: BaseException | None) -> tuple[str, str | None]:
    """How a run ended: (``FINISHED``, None), (``KILLED``, the signal) or (``FAILED``, the error)."""
    if exc is None:
        return "FINISHED", None
    stopped = interruption_message(exc)
    if stopped is not None:
        return "KILLED", stopped
    return "FAILED", str(getattr(exc, "describe", lambda: str(exc))())


def finish_sweep_parent(sweep_dir: Path, cfg: Mapping) -> None:
    """Close a sweep's parent run (FINISHED unless a child failed or was killed)."""
    marker = Path(sweep_dir) / ".mlflow_parent"
    if not marker.exists():
        return
    import mlflow

    try:
        use_store(tracking_uri(dict(cfg.get("tracking") or {})))
        client = mlflow.tracking.MlflowClient()
        parent = marker.read_text().strip()
        run = client.get_run(parent)
        children = client.search_runs([run.info.experiment_id],
                                      filter_string=f"tags.mlflow.parentRunId = '{parent}'")
        bad = [c.info.status for c in children if c.info.status in ("FAILED", "KILLED")]
        client.set_terminated(parent, status=bad[0] if bad else "FINISHED")
    except Exception as exc:  # noqa: BLE001 - a broken store must not fail the sweep job
        tracking_off(_fault(exc))


def end_interrupted_sweep(uri: str, parent: str, message: str) -> list[str]:
    """End an interrupted sweep: its children still RUNNING and its parent run as KILLED.

    Called by the sweep's driver when a signal stops it: the launcher's workers are torn
    down without closing their runs, so the driver closes them (tag ``error``: ``message``).

    Returns
    -------
    list of str
        The run ids marked KILLED (children first, then the parent if it was RUNNING).
    """
    import mlflow

    use_store(uri)
    client = mlflow.tracking.MlflowClient()
    run = client.get_run(parent)
    children = client.search_runs([run.info.experiment_id],
                                  filter_string=f"tags.mlflow.parentRunId = '{parent}' and attributes.status = 'RUNNING'")
    ended = []
    for r in [*children, run]:
        if r.info.status != "RUNNING":
            continue
        client.set_tag(r.info.run_id, "error", message[:5000])
        client.set_terminated(r.info.run_id, status="KILLED")
        ended.append(r.info.run_id)
    return ended


def record_failure(argv: list[str], message: str, cfg: Mapping | None = None) -> None:
    """Track a run that was refused before it started: status FAILED, tag ``error``."""
    import mlflow

    quiet_mlflow()
    _open_store(tracking_uri(cfg), DEFAULT_EXPERIMENT)
    with mlflow.start_run(run_name="refused: " + " ".join(argv)[:200]) as run:
        mlflow.log_param("overrides", " ".join(argv)[:MAX_PARAM_CHARS])
        mlflow.set_tag("error", message[:5000])
    mlflow.tracking.MlflowClient().set_terminated(run.info.run_id, status="FAILED")
