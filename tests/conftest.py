"""Shared fixtures: composing the package's Hydra configs; the CI settings.

When the environment variable ``CI`` is set (``.ci/run`` sets it):

* hypothesis is derandomised (profile ``ci``: examples derived from each test, no example
  database), so a CI run is reproducible;
* every test extra of ``pyproject.toml`` and every optional module a test imports with
  ``importorskip`` must be installed: a missing one fails the run instead of silently
  skipping, e.g., the Storm cross-check (the only engine check independent of ours).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import re
import sys
import tomllib
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hypothesis import settings

sys.path.insert(0, str(Path(__file__).parent))  # the shared reference systems

ROOT = Path(__file__).resolve().parents[1]

# The pinned reference kernel inlines functions of the package: its cached machine code is stale
# when the package changes (see repro.base.numba_cache), so it is stamped with the package's digest too.
import repro  # noqa: E402
from repro.base import numba_cache  # noqa: E402

_REFERENCE_KERNELS = Path(__file__).parent / "reference_montecarlo.py"
numba_cache.install(_REFERENCE_KERNELS, numba_cache.source_digest(_REFERENCE_KERNELS, Path(repro.__file__).parent))


def optional_modules() -> list[str]:
    """The modules the tests import with ``pytest.importorskip`` (read from the test files)."""
    found = set()
    for path in Path(__file__).parent.glob("test_*.py"):
        found.update(re.findall(r"importorskip\(\s*[\"']([\w.]+)[\"']", path.read_text()))
    return sorted(found)

settings.register_profile("ci", derandomize=True, database=None)


def extra_requirements() -> list[str]:
    """Distribution names of the ``test`` extra of pyproject.toml."""
    with open(ROOT / "pyproject.toml", "rb") as fh:
        reqs = tomllib.load(fh)["project"]["optional-dependencies"]["test"]
    return [re.split(r"[\s<>=!~;\[]", r, maxsplit=1)[0] for r in reqs]


def missing_test_dependencies() -> list[str]:
    missing = []
    for name in extra_requirements():
        try:
            importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            missing.append(name)
    for mod in optional_modules():
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            missing.append(f"{mod} ({exc})")
    return missing


def pytest_configure(config):
    if os.environ.get("CI"):
        settings.load_profile("ci")
        missing = missing_test_dependencies()
        if missing:
            raise pytest.UsageError(
                f"CI: test dependencies missing: {missing}; install them with pip install -e '.[test]' "
                "(without them tests would be skipped silently)")


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """Tests never read or write the user's cache, nor its secret key (``REPRO_CACHE_KEY``: created on first use)."""
    import os
    os.environ["REPRO_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))
    os.environ["REPRO_CACHE_KEY"] = str(tmp_path_factory.mktemp("cache-key") / "cache.key")
    os.environ.setdefault("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path_factory.mktemp('mlflow')}/mlflow.db")
    yield


@pytest.fixture
def compose_config():
    """compose_config(overrides) → the composed DictConfig of ``repro.conf``."""
    from repro.framework.config import register

    register()

    def _compose(overrides: list[str]):
        with initialize_config_module("repro.conf", version_base="1.3"):
            return compose("config", overrides=overrides)
    return _compose


@pytest.fixture(scope="module")
def shared_store(tmp_path_factory):
    """One MLflow store (its schema takes seconds to create) and lock dir for the in-process tests."""
    root = tmp_path_factory.mktemp("store")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", uri)
        mp.setenv("REPRO_LOCK_DIR", str(root / "locks"))
        mp.chdir(root)
        yield uri, root


@pytest.fixture
def store(shared_store):
    """The URI of :func:`shared_store`, set in MLflow; runs a test left active are ended after it."""
    import mlflow

    uri, _ = shared_store
    mlflow.set_tracking_uri(uri)
    yield uri
    while mlflow.active_run() is not None:
        mlflow.end_run()
