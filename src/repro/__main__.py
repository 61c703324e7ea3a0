"""Command line: ``python -m repro experiment=<name> [key=value ...]``.

A Hydra application (``version_base="1.3"``) composing the config groups under
``repro/conf``.  A :class:`~repro.errors.ReproError` ends the run with a
one-paragraph message and exit status 2, without a traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from .errors import ReproError


def _output_dir() -> Path:
    try:
        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:  # pragma: no cover - not under Hydra
        return Path.cwd()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def app(cfg: DictConfig) -> None:
    """Run one composed experiment and print its summary."""
    from .pipeline import run_experiment, summary_lines

    out = _output_dir()
    try:
        results = run_experiment(cfg, out)
    except ReproError as err:
        print(f"repro: error: {err.describe()}", file=sys.stderr)
        sys.exit(2)
    for line in (summary_lines(results) if "guarantee" in results else results.get("summary", [])):
        print(line)
    print(f"results: {out}")


def main() -> None:
    """Console entry point (``repro``)."""
    app()


if __name__ == "__main__":
    main()
