"""Command line: ``python -m repro experiment=<name> [key=value ...]``.

A Hydra application (``version_base="1.3"``) composing the config groups under
``repro/conf``.  Before Hydra starts, :func:`main`

1. refuses config files and overrides that would make Hydra run code, YAML that
   does not parse and config folders that do not exist (:mod:`repro.framework.configguard`;
   ``REPRO_ALLOW_CONFIG_CODE=1`` lets code through);
2. composes the overrides once and checks them against the schemas
   (:mod:`repro.base.schemas`), the executor (:func:`repro.core.validation.check_executor`)
   and the run directory (:func:`check_output_dir`), so that an unknown key, a
   wrong type, a missing config or an unusable folder is refused before any work.

Every :class:`~repro.errors.ReproError` ends the run with a one-paragraph
message and exit status 2, without a traceback; the MLflow run is then marked
FAILED.  In a sweep (``-m``) a refused job is recorded as FAILED and the other
jobs go on; the command then exits 2 naming the failed jobs.  SIGTERM and SIGINT
mark the run KILLED and exit with 128 + the signal number.
"""

from __future__ import annotations

import copy
import json
import os
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from repro.errors import ConfigError, ReproError
from repro.framework.config import composition_error as hydra_error

#: Environment variable naming the file where sweep jobs report how they ended (set by :func:`main`).
SWEEP_REPORT_ENV = "REPRO_SWEEP_REPORT"


def _fail(err: ReproError) -> None:
    from repro.framework.tracking_process import discard

    discard()                                      # a helper started for the run has nothing to track
    print(f"repro: error: {err.describe()}", file=sys.stderr)
    sys.exit(2)


def _untracked(argv: list[str]) -> bool:
    """The command line turns tracking off."""
    return any(a in ("tracking=none", "tracking.enabled=false", "tracking.enabled=False") for a in argv)


def _prestart_tracking(argv: list[str]) -> None:
    """Start the tracking helper of a single tracked run now, so that it imports MLflow while the
    config is composed and checked (:mod:`repro.framework.tracking_process`)."""
    from repro.framework.configguard import hydra_args

    args = hydra_args(argv)
    if args is None or args.multirun or _skip_precheck(args) or _untracked(argv) \
            or any(a.startswith("tracking.background=") and a.split("=", 1)[1].lower() == "false" for a in argv):
        return
    from repro.framework.tracking_process import prestart

    prestart()


def _keep_helper_if_tracked(plain: dict) -> None:
    """Stop the prestarted helper when the composed config does not track in the background."""
    from repro.base.schemas import TrackingSchema
    from repro.framework.tracking_process import discard

    tracking = plain.get("tracking") or {}
    if not tracking.get("enabled") or not tracking.get("background", TrackingSchema.background):
        discard()


def _record_failure(argv: list[str], err: ReproError) -> None:
    """Track a run refused before it started as FAILED, with its message (unless tracking is off)."""
    if _untracked(argv):
        return
    try:
        import warnings

        from repro.framework.tracking import record_failure
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            record_failure(argv, err.describe())
    except Exception:  # noqa: BLE001 - tracking must never hide the user's error
        pass


def check_env() -> None:
    """Refuse a ``REPRO_*`` environment variable that cannot be used (exit 2), before anything else."""
    from repro.base.environment import check_environment

    try:
        check_environment()
    except ReproError as err:
        _fail(err)


def guard_configs(argv: list[str]) -> None:
    """Refuse config code, missing config folders and malformed YAML (exit 2), before Hydra starts."""
    from repro.framework.configguard import check_argv, describe_allowed

    try:
        allowed = check_argv(argv)
    except ReproError as err:
        _record_failure(argv, err)
        _fail(err)
    if allowed:
        print(f"repro: warning: {describe_allowed(allowed)}", file=sys.stderr)


def check_output_dir(path: str | Path, key: str) -> None:
    """Check that the run (or sweep) directory can be created and written, before Hydra does.

    The nearest existing folder on the way must be a folder in which a
    directory can be created (tried with a temporary one, removed at once), and every
    name on the way must fit the file system (``NAME_MAX``, ``PATH_MAX``).

    Raises
    ------
    ConfigError
        Naming ``key`` (``hydra.run.dir`` or ``hydra.sweep.dir``) and the folder at fault.
    """
    target = Path(path).expanduser().absolute()
    fix = f"choose {key}=<a folder you can write>"

    def exists(p: Path) -> bool:
        try:
            return p.exists()
        except OSError:                 # a name too long, a loop of links: not a folder one can use
            return False

    probe = target
    while not exists(probe) and probe.parent != probe:
        probe = probe.parent
    name_max, path_max = _limits(probe)
    too_long = [part for part in target.parts[len(probe.parts):] if len(os.fsencode(part)) > name_max]
    if too_long:
        raise ConfigError(f"cannot create the run directory {_short(target)}: the name {too_long[0][:40]!r}… has "
                          f"{len(os.fsencode(too_long[0]))} bytes, more than the file system allows ({name_max})",
                          key=key, fix=f"choose {key} with names of at most {name_max} bytes")
    if len(os.fsencode(str(target))) >= path_max:
        raise ConfigError(f"cannot create the run directory {_short(target)}: the path has "
                          f"{len(os.fsencode(str(target)))} bytes, the file system allows {path_max - 1}",
                          key=key, fix=f"choose a shorter {key}")
    if not probe.is_dir():
        raise ConfigError(f"cannot create the run directory {target}: {probe} is a file, not a folder",
                          key=key, fix=fix)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".repro-probe-", dir=probe))
    except OSError as exc:
        raise ConfigError(f"cannot create the run directory {target}: cannot write in {probe} "
                          f"({exc.strerror or exc})", key=key, fix=fix) from None


def _short(path: Path) -> str:
    text = str(path)
    return text if len(text) <= 100 else f"{text[:60]}…{text[-30:]}"


def _limits(folder: Path) -> tuple[int, int]:
    """``NAME_MAX`` and ``PATH_MAX`` of the file system of ``folder`` (255 and 4096 if unknown)."""
    out = []
    for name, default in (("PC_NAME_MAX", 255), ("PC_PATH_MAX", 4096)):
        try:
            out.append(int(os.pathconf(folder, name)))
        except (OSError, ValueError):
            out.append(default)
    return out[0], out[1]


def _compose(overrides: list[str], search: list[str]):
    from hydra import compose, initialize_config_module

    from repro.framework.config import register

    register()                                     # the schemas the groups are composed on
    if search:
        overrides = overrides + [f"hydra.searchpath=[{','.join(search)}]"]
    with initialize_config_module("repro.conf", version_base="1.3"):
        return compose("config", overrides=overrides, return_hydra_config=True)


def _skip_precheck(args) -> bool:
    """Flags after which Hydra shows something instead of running (or reruns): no pre-check."""
    return bool(args.help or args.hydra_help or args.cfg or args.info or args.shell_completion
                or args.experimental_rerun or args.config_path or args.config_name or args.package)


#: The pre-check's validated config of a single run, with the plain config it was validated from
#: (:func:`precheck`); the run uses it when Hydra composes the same config (:func:`validated_run`).
_PRECHECKED: tuple[dict, Any] | None = None
#: The command line's overrides and the ``hydra.mode`` the pre-check composed from them
#: (:func:`reuse_precheck_mode`).
_PRECHECKED_MODE: tuple[list[str], Any] | None = None


def precheck(argv: list[str]) -> None:
    """Compose the config of a single run and validate it once; exit 2 on a user error.

    The validated :class:`~repro.framework.build.RunConfig` is kept for the run itself
    (:func:`validated_run`), so that a single run is validated once.  A sweep (``-m``) only has
    its sweep directory checked here; its jobs are validated one by one (a refused job does
    not stop the others).
    """
    global _PRECHECKED, _PRECHECKED_MODE
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from repro.core.validation import check_executor
    from repro.framework.build import run_config
    from repro.framework.config import plain_without_hydra
    from repro.framework.configguard import hydra_args

    args = hydra_args(argv)
    if args is None or _skip_precheck(args):
        return
    overrides = list(args.overrides or [])
    search = [Path(args.config_dir).expanduser().resolve().as_uri()] if args.config_dir else []
    try:
        if args.multirun:
            _check_sweep_dir(overrides, search)
            return
        cfg = _compose(overrides, search)
        _PRECHECKED_MODE = (list(overrides), _mode_of(cfg))
        plain = plain_without_hydra(cfg)
        run = run_config(copy.deepcopy(plain))
        check_executor(run.executor)
        _PRECHECKED = (plain, run)
        _keep_helper_if_tracked(plain)
        run_dir = _resolved_or_none(cfg, "hydra.run.dir")
        if run_dir is not None:
            check_output_dir(run_dir, "hydra.run.dir")
    except ReproError as err:
        _record_failure(argv, err)
        _fail(err)
    except (HydraException, OmegaConfBaseException) as exc:
        err = hydra_error(exc)
        _record_failure(argv, err)
        _fail(err)
    finally:
        GlobalHydra.instance().clear()


def _mode_of(cfg):
    """``cfg.hydra.mode``, or None where it cannot be read (as ``Hydra.get_mode`` answers)."""
    try:
        return OmegaConf.select(cfg, "hydra.mode")
    except Exception:  # noqa: BLE001 - Hydra's get_mode answers None on any fault
        return None


def reuse_precheck_mode() -> None:
    """Let Hydra take ``hydra.mode`` from the pre-check's composition instead of composing again.

    Before a run, Hydra composes the whole config once only to read ``hydra.mode``
    (``Hydra.get_mode``); the pre-check has composed the same config from the same overrides,
    with the same primary config (0.3 s per composition).  For other overrides or another config
    name, Hydra's own ``get_mode`` runs.  A Hydra without ``get_mode`` is left as it is.
    """
    from hydra._internal.hydra import Hydra

    original = getattr(Hydra, "get_mode", None)
    if _PRECHECKED_MODE is None or original is None or getattr(original, "reuses_precheck", False):
        return

    def get_mode(self, config_name, overrides):
        known = _PRECHECKED_MODE
        if known is not None and config_name == "config" and list(overrides) == known[0]:
            return known[1]
        return original(self, config_name, overrides)

    get_mode.reuses_precheck = True
    Hydra.get_mode = get_mode


def _resolved_or_none(cfg, key: str) -> str | None:
    """``cfg[key]`` resolved; when it needs what only a running Hydra has (``${hydra:...}``),
    the folder before its first interpolation.  None if it is not set."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        value = OmegaConf.select(cfg, key, throw_on_missing=True)
    except (OmegaConfBaseException, ValueError):
        parent, _, leaf = key.rpartition(".")
        raw = str(OmegaConf.to_container(OmegaConf.select(cfg, parent), resolve=False).get(leaf, ""))
        head = raw.split("${", 1)[0]
        return head if head.endswith("/") else str(Path(head).parent)
    return None if value is None else str(value)


def _check_sweep_dir(overrides: list[str], search: list[str]) -> None:
    """Check ``hydra.sweep.dir`` of a sweep (composed without the swept overrides)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    try:
        fixed = [o for o in overrides if not parser.parse_override(o).is_sweep_override()]
        sweep_dir = _resolved_or_none(_compose(fixed, search), "hydra.sweep.dir")
    except Exception:  # noqa: BLE001 - the jobs report their own composition errors
        return
    if sweep_dir is not None:
        check_output_dir(sweep_dir, "hydra.sweep.dir")


def _job_report(ok: bool, err: ReproError | None = None) -> None:
    """Append how this sweep job ended to the file named by :data:`SWEEP_REPORT_ENV`."""
    hc = HydraConfig.get()
    _report_line({"num": int(hc.job.num), "overrides": list(hc.overrides.task), "ok": ok,
                  "message": err.describe() if err is not None else None})


def _report_line(record: dict) -> None:
    """Append one JSON line to the sweep report (:data:`SWEEP_REPORT_ENV`), if there is one."""
    path = os.environ.get(SWEEP_REPORT_ENV)
    if not path:
        return
    line = json.dumps(record) + "\n"
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, line.encode())
        finally:
            os.close(fd)
    except OSError:
        pass


def _open_sweep_report() -> Path | None:
    """Create the sweep report file (per-user directory) and name it in the environment."""
    from repro.framework.locks import user_lock_dir

    try:
        fd, name = tempfile.mkstemp(prefix="sweep-", suffix=".jsonl", dir=user_lock_dir())
    except OSError:
        return None
    os.close(fd)
    os.environ[SWEEP_REPORT_ENV] = name
    return Path(name)


def sweep_outcome(path: Path) -> str | None:
    """The error message of a sweep whose jobs were refused (None if none was)."""
    try:
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except (OSError, ValueError):
        return None
    rows = [r for r in rows if "num" in r]          # the job outcomes (not the parent-run lines)
    failed = sorted((r for r in rows if not r.get("ok")), key=lambda r: r["num"])
    if not failed:
        return None
    jobs = "; ".join(f"job #{r['num']} ({' '.join(r['overrides'])}): {r['message']}" for r in failed)
    return (f"{len(failed)} of {len(rows)} sweep jobs were refused (each a FAILED run in MLflow when "
            f"tracking is on; the others ran): {jobs}")


def _sweep_dir() -> Path | None:
    from hydra.types import RunMode

    hc = HydraConfig.get()
    return Path(hc.sweep.dir) if hc.mode == RunMode.MULTIRUN else None


def _container(cfg: DictConfig) -> tuple[dict, ReproError | None]:
    """The config as a plain dict, resolved if it can be (else unresolved, with the error)."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        return OmegaConf.to_container(cfg, resolve=True), None
    except OmegaConfBaseException as exc:
        return OmegaConf.to_container(cfg, resolve=False), hydra_error(exc)


def validated_run(plain: dict) -> Any:
    """The pre-check's :class:`~repro.framework.build.RunConfig` when Hydra composed the same config
    (the run then is not validated again), else ``plain`` (validated by the runner)."""
    if _PRECHECKED is not None and _PRECHECKED[0] == plain:
        return _PRECHECKED[1]
    return plain


def run_tracked(cfg: DictConfig, out: Path, sweep: Path | None) -> dict:
    """Validate and run one composed experiment inside its MLflow run; returns its results."""
    from repro.framework.tracking import Tracker, finish_sweep_parent
    from repro.tasks.runner import run as run_experiment

    plain, problem = _container(cfg)
    try:
        with Tracker(plain, out, sweep) as tracker:
            if sweep is not None and tracker.parent_run_id is not None:
                _report_line({"parent_run": tracker.parent_run_id, "uri": tracker.uri})
            if problem is not None:
                raise problem
            results = run_experiment(validated_run(plain), out)  # validated (a refusal ends the run FAILED)
            tracker.log_results(results)
    finally:
        if sweep is not None:
            finish_sweep_parent(sweep, plain)
    return results


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def app(cfg: DictConfig) -> None:
    """Run one composed experiment, track it and print its summary (a refused sweep job returns)."""
    from repro.framework.interrupts import raise_on_signals

    out = Path(HydraConfig.get().runtime.output_dir)
    sweep = _sweep_dir()
    with raise_on_signals():
        try:
            results = run_tracked(cfg, out, sweep)
        except ReproError as err:
            if sweep is None:
                _fail(err)
            print(f"repro: error: job #{HydraConfig.get().job.num}: {err.describe()}", file=sys.stderr)
            _job_report(False, err)
            return
    from repro.tasks.experiment import summary_lines

    if sweep is not None:
        _job_report(True)
    for line in (summary_lines(results) if "guarantee" in results else results.get("summary", [])):
        print(line)
    print(f"results: {out}")


def end_sweep_runs(report: Path, message: str) -> list[str]:
    """Mark KILLED the parent run of an interrupted sweep and its children still RUNNING.

    The jobs name their parent run in the sweep report (:func:`run_tracked`); the launcher's
    workers are torn down without closing their runs, so the driver does it before it exits.

    Returns
    -------
    list of str
        The run ids marked KILLED.
    """
    from repro.framework.tracking import end_interrupted_sweep

    try:
        rows = [json.loads(line) for line in report.read_text().splitlines() if line.strip()]
    except (OSError, ValueError):
        return []
    ended = []
    for uri, parent in dict.fromkeys((r["uri"], r["parent_run"]) for r in rows if r.get("parent_run") and r.get("uri")):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ended += end_interrupted_sweep(uri, parent, message)
        except Exception as exc:  # noqa: BLE001 - a broken store must not hide the interruption
            print(f"repro: warning: could not mark the sweep's runs KILLED in {uri}: {exc}", file=sys.stderr)
    return ended


def _interrupted(exc: BaseException, report: Path | None = None) -> None:
    from repro.framework.interrupts import Terminated, interruption_message

    message = interruption_message(exc)
    where = "its MLflow run is marked KILLED"
    if report is not None:
        ended = end_sweep_runs(report, f"{message} (the sweep was stopped)")
        where = (f"the sweep's parent run and its unfinished jobs are marked KILLED ({len(ended)} runs)"
                 if ended else "no MLflow run of the sweep was open")
    print(f"repro: {message}; {where}", file=sys.stderr)
    sys.exit(exc.exit_status if isinstance(exc, Terminated) else 130)


def main() -> None:
    """Console entry point (``repro``)."""
    from repro.framework.config import register
    from repro.framework.configguard import hydra_args
    from repro.framework.interrupts import Terminated, raise_on_signals
    from repro.framework.tracking import DRIVER_PID_ENV

    argv = sys.argv[1:]
    check_env()
    guard_configs(argv)
    _prestart_tracking(argv)
    register()
    precheck(argv)
    reuse_precheck_mode()
    args = hydra_args(argv)
    report = _open_sweep_report() if args is not None and args.multirun else None
    os.environ[DRIVER_PID_ENV] = str(os.getpid())
    try:
        with raise_on_signals():      # a sweep's driver too: its launcher then stops the jobs
            app()
    except (Terminated, KeyboardInterrupt) as exc:
        _interrupted(exc, report)
    finally:
        message = sweep_outcome(report) if report is not None else None
        if report is not None:
            report.unlink(missing_ok=True)
    if message:
        print(f"repro: error: {message}", file=sys.stderr)
        sys.exit(2)


def _exit_status(exc: SystemExit) -> int:
    """The status ``sys.exit(code)`` gives (a message is printed, as the interpreter does)."""
    if exc.code is None or isinstance(exc.code, int):
        return int(exc.code or 0)
    print(exc.code, file=sys.stderr)
    return 1


def run_and_leave() -> None:
    """``python -m repro``: :func:`main`, then leave without tearing the interpreter down
    (:func:`repro.base.leaving.leave`: the ``atexit`` callbacks run, the log files and the
    tracking helper's close among them; the teardown took about 1 s after the run had ended).
    Other exceptions than ``SystemExit`` leave as usual (with their traceback).
    """
    from repro.base.leaving import leave

    try:
        main()
        status = 0
    except SystemExit as exc:
        status = _exit_status(exc)
    leave(status)


if __name__ == "__main__":
    run_and_leave()
