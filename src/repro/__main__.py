"""Command line: ``python -m repro experiment=<name> [key=value ...]``.

A Hydra application (``version_base="1.3"``) composing the config groups under
``repro/conf``.  Before Hydra starts, the overrides are composed once and
checked against the schemas (:mod:`repro.schemas`), so that an unknown key, a
wrong type or a missing config is refused before any work.  Every
:class:`~repro.errors.ReproError` ends the run with a one-paragraph message and
exit status 2, without a traceback; the MLflow run is then marked FAILED.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from .errors import ConfigError, ReproError

#: Command-line flags after which the pre-check is skipped (Hydra handles them).
_HYDRA_FLAGS = ("-m", "--multirun", "--help", "-h", "--hydra-help", "--cfg", "-c", "--info",
                "--resolve", "--package", "-p", "--run", "-r", "--shell-completion", "-sc",
                "--config-path", "-cp", "--config-name", "-cn", "--version", "--experimental-rerun")


def _fail(err: ReproError) -> None:
    print(f"repro: error: {err.describe()}", file=sys.stderr)
    sys.exit(2)


def _record_failure(argv: list[str], err: ReproError) -> None:
    """Track a run refused before it started as FAILED, with its message (unless tracking is off)."""
    if any(a in ("tracking=none", "tracking.enabled=false", "tracking.enabled=False") for a in argv):
        return
    try:
        from .tracking import record_failure
        record_failure(argv, err.describe())
    except Exception:  # noqa: BLE001 - tracking must never hide the user's error
        pass


def _config_dir_overrides(argv: list[str]) -> tuple[list[str], list[str]] | None:
    """Split argv into overrides and a search-path override for ``--config-dir``.

    Returns None when argv holds a Hydra flag the pre-check does not handle.
    """
    overrides, extra = [], []
    it = iter(argv)
    for arg in it:
        if arg in ("--config-dir", "-cd") or arg.startswith("--config-dir="):
            value = arg.split("=", 1)[1] if "=" in arg else next(it, "")
            extra.append(Path(value).resolve().as_uri())
        elif arg.startswith("-"):
            if arg.split("=", 1)[0] in _HYDRA_FLAGS:
                return None
            overrides.append(arg)
        else:
            overrides.append(arg)
    return overrides, extra


def precheck(argv: list[str]) -> None:
    """Compose the config of a single run and validate it; exit 2 on a user error."""
    split = _config_dir_overrides(argv)
    if split is None:
        return
    overrides, search = split
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from .schemas import validate

    if search:
        overrides = overrides + [f"hydra.searchpath=[{','.join(search)}]"]
    try:
        with initialize_config_module("repro.conf", version_base="1.3"):
            cfg = compose("config", overrides=overrides)
        validate(cfg)
    except ReproError as err:
        _record_failure(argv, err)
        _fail(err)
    except (HydraException, OmegaConfBaseException) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        quoted = re.search(r"'([^']+)'", first)
        err = ConfigError(first, key=quoted.group(1) if quoted else "overrides",
                          fix="check the key names and values (python -m repro --help lists the groups)")
        _record_failure(argv, err)
        _fail(err)
    finally:
        GlobalHydra.instance().clear()


def _sweep_dir() -> Path | None:
    from hydra.types import RunMode

    hc = HydraConfig.get()
    return Path(hc.sweep.dir) if hc.mode == RunMode.MULTIRUN else None


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def app(cfg: DictConfig) -> None:
    """Run one composed experiment, track it and print its summary."""
    from .pipeline import run_experiment, summary_lines
    from .schemas import validate
    from .tracking import Tracker, finish_sweep_parent

    out = Path(HydraConfig.get().runtime.output_dir)
    sweep = _sweep_dir()
    plain = OmegaConf.to_container(cfg, resolve=True)
    try:
        validate(cfg)
        with Tracker(plain, out, sweep) as tracker:
            results = run_experiment(plain, out)
            tracker.log_results(results)
    except ReproError as err:
        if sweep is not None:
            finish_sweep_parent(sweep, plain)
        _fail(err)
    if sweep is not None:
        finish_sweep_parent(sweep, plain)
    for line in (summary_lines(results) if "guarantee" in results else results.get("summary", [])):
        print(line)
    print(f"results: {out}")


def main() -> None:
    """Console entry point (``repro``)."""
    from .schemas import register

    register()
    precheck(sys.argv[1:])
    app()


if __name__ == "__main__":
    main()
