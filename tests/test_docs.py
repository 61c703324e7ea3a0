"""The numpydoc ``Examples`` of the most-used public functions run as doctests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["repro.core.models", "repro.spec.automata", "repro.core.synthesis", "repro.relation.verify", "repro.relation.noise",
           "repro.relation.record",
           "repro.relation.search",
           "repro.core.validation", "repro.api", "repro.base.schemas", "repro.framework.build"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no Examples"
    assert result.failed == 0
