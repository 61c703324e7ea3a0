"""The build step (issue 24): one command-line run validates its config once and builds each object once,
and nothing below the framework layer reads a config mapping.

The counts are taken with :mod:`cProfile` (every call of the function's code object, whoever holds a
reference to it), on the real entry point ``repro.__main__.main`` in this process.
"""

from __future__ import annotations

import ast
import cProfile
import importlib
import json
import pstats
import sys
from pathlib import Path

import pytest

import repro.framework.build as build
import repro.framework.config as config
from repro.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "repro"

#: The functions that read a block of the config (each should run once per run), by module.
PARSERS = {build: ("game_from_config", "reduction_from_config", "spec_from_config",
                   "abstraction_inputs", "relation_from_config", "budget_from_config", "initial_points",
                   "input_restriction", "build_objects"),
           config: ("validate",)}


def _calls(profile: cProfile.Profile) -> dict[str, int]:
    """Calls of each function of :data:`PARSERS`, by name (primitive and recursive calls together)."""
    stats = pstats.Stats(profile).stats
    codes = {getattr(module, name).__code__: name for module, names in PARSERS.items() for name in names}
    by_place = {(c.co_filename, c.co_firstlineno, c.co_name): name for c, name in codes.items()}
    out = dict.fromkeys(by_place.values(), 0)
    for place, (_, ncalls, *_rest) in stats.items():
        if place in by_place:
            out[by_place[place]] += ncalls
    return out


def test_a_command_line_run_validates_once_and_builds_each_object_once(tmp_path, monkeypatch, capsys):
    from repro import __main__ as cli_main

    monkeypatch.setattr(cli_main, "_PRECHECKED", None)
    run_dir = tmp_path / "run"
    monkeypatch.setattr(sys, "argv", ["repro", "experiment=counterexample_assumption_5_2", "tracking=none",
                                      "validation.enabled=false", f"cache.dir={tmp_path / 'cache'}",
                                      f"hydra.run.dir={run_dir}"])
    profile = cProfile.Profile()
    profile.enable()
    try:
        cli_main.main()
    finally:
        profile.disable()
    assert "P_f ≥" in capsys.readouterr().out
    assert json.loads((run_dir / "results.json").read_text())["guarantee"] is not None
    calls = _calls(profile)
    assert calls["validate"] == 1, calls                 # the pre-check's validation is the run's
    for name in ("build_objects", "game_from_config", "reduction_from_config", "spec_from_config",
                 "abstraction_inputs", "relation_from_config", "budget_from_config", "input_restriction"):
        assert calls[name] == 1, (name, calls)
    assert calls["initial_points"] == 1, calls    # read by the task that starts the run


def test_the_python_api_goes_through_the_same_build():
    import repro

    profile = cProfile.Profile()
    profile.enable()
    try:
        problem = repro.Problem.from_experiment("counterexample_assumption_5_2")
    finally:
        profile.disable()
    assert problem.verified
    calls = _calls(profile)
    assert calls["validate"] == 1 and calls["build_objects"] == 1, calls
    assert calls["game_from_config"] == 1 and calls["abstraction_inputs"] == 1, calls


def test_a_run_config_is_never_validated_again():
    run = build.run_config({"spec": {"horizon": 3}})
    assert build.run_config(run) is run
    shorter = run.with_groups(spec={"horizon": 2})
    assert shorter.spec.horizon == 2 and shorter.plain["spec"]["horizon"] == 2 and run.spec.horizon == 3
    with pytest.raises(ConfigError) as err:
        run.with_groups(spec={"horizn": 2})
    assert err.value.key == "spec.horizn"


#: The layers below the framework: no config mapping is read there (the parsers are the build step's).
LOWER = ("core", "spec", "relation", "baselines", "crosscheck")
#: The spec layer's translators read the ``spec`` block's forms (a DFA written out, an LTLf formula):
#: that is what a new form of property adds (``spec/``), after the build step checked the block's keys.
TRANSLATORS = {("spec", "automata.py"), ("spec", "ltlf.py"), ("spec", "dfa_ops.py")}


def test_nothing_below_the_framework_parses_a_config():
    """No ``*_from_config`` parser and no ``check_keys``/``read`` of a schema below the framework layer."""
    found = []
    for layer in LOWER:
        for path in sorted((SRC / layer).rglob("*.py")):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.FunctionDef) and node.name.endswith("from_config") \
                        and (layer, path.name) not in TRANSLATORS:
                    found.append(f"{layer}/{path.name}: def {node.name}")
                if isinstance(node, ast.Call):
                    name = getattr(node.func, "id", getattr(node.func, "attr", ""))
                    if name in ("check_keys", "read"):
                        found.append(f"{layer}/{path.name}:{node.lineno}: {name}(...)")
    assert found == []


def test_old_names_of_the_parsers_forward_with_a_warning():
    import repro
    from repro.core.models import Box

    block = {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "R": [[0.1]], "U": {"lo": [-1.0], "hi": [1.0]}}
    with pytest.warns(FutureWarning, match="repro.framework.build.game_from_config"):
        game = repro.Game.from_config(block)
    assert game.to_config() == build.game_from_config(block).to_config()
    with pytest.warns(FutureWarning):
        box = Box.from_config({"lo": [0.0], "hi": [1.0]})
    assert box.hi.tolist() == [1.0]
    sys.modules.pop("repro.abstraction", None)
    with pytest.warns(FutureWarning):
        old = importlib.import_module("repro.abstraction")
    assert old.abstraction_from_config is build.abstraction_from_config


def test_a_run_config_holds_every_group_of_the_schemas():
    """RunConfig's fields are the groups of repro.base.schemas.GROUPS, each typed by its schema."""
    import dataclasses

    from repro.base.schemas import GROUPS

    run = build.run_config({})
    groups = [f.name for f in dataclasses.fields(build.RunConfig) if f.name not in ("plain", "name", "task")]
    assert sorted(groups) == sorted(GROUPS)
    assert all(isinstance(getattr(run, g), GROUPS[g]) for g in groups)
