"""Shared fixtures: composing the package's Hydra configs."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

sys.path.insert(0, str(Path(__file__).parent))  # the shared reference systems


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """Tests never read or write the user's cache."""
    import os
    os.environ["REPRO_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))
    os.environ.setdefault("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path_factory.mktemp('mlflow')}/mlflow.db")
    yield


@pytest.fixture
def compose_config():
    """compose_config(overrides) → the composed DictConfig of ``repro.conf``."""
    def _compose(overrides: list[str]):
        with initialize_config_module("repro.conf", version_base="1.3"):
            return compose("config", overrides=overrides)
    return _compose
