"""The code checks that run with the tests: ruff (pyflakes rules) and the layer contracts.

``ruff check`` finds unused and undefined names; ``lint-imports`` checks the contracts of
``[tool.importlinter]`` in pyproject.toml (the layers of README "Architecture", the
mathematics without Hydra or MLflow, the verifier without the search).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def tool(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is not installed: pip install -e '.[test]' installs it")
    return path


def test_ruff_finds_nothing():
    proc = subprocess.run([tool("ruff"), "check", "src", "tests", "benchmarks", "examples"], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_import_contracts_are_kept():
    proc = subprocess.run([tool("lint-imports")], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 broken" in proc.stdout


def test_no_module_cycle_counting_function_level_imports():
    """Every ``import`` of a repro module, at any depth, as a graph: it has no cycle."""
    import ast

    import networkx as nx

    src = ROOT / "src" / "repro"
    graph = nx.DiGraph()
    for path in src.rglob("*.py"):
        rel = path.relative_to(src.parent).with_suffix("")
        mod = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        if mod in ("repro", "repro.__main__"):
            continue          # the package's re-exports; the entry point
        package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    target = f"{base}.{node.module}" if node.module else base
                else:
                    target = node.module or ""
                names = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                if name.startswith("repro.") and (src.parent / (name.replace(".", "/") + ".py")).exists() \
                        or (src.parent / name.replace(".", "/") / "__init__.py").exists() and name != "repro":
                    if name != mod and not mod.startswith(name + "."):
                        graph.add_edge(mod, name)
    cycles = list(nx.simple_cycles(graph))
    assert cycles == [], cycles[:5]


LAYERS = ("base", "spec", "core", "relation", "baselines", "crosscheck", "framework", "export", "report", "tasks")


def test_the_floor_plan_is_the_layers():
    """At most 8 modules at the top of src/repro, and every layer of the contracts is a package."""
    src = ROOT / "src" / "repro"
    top = sorted(p.name for p in src.glob("*.py"))
    assert len(top) <= 8, top
    for layer in LAYERS:
        assert (src / layer / "__init__.py").is_file(), layer
    import tomllib

    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    layers = {name.strip() for c in contracts if c["type"] == "layers" for floor in c["layers"]
              for name in floor.split(":")}
    for layer in LAYERS:
        assert f"repro.{layer}" in layers, f"no layer of the import contracts is repro.{layer}"


def test_no_cycle_between_packages():
    """The layers as a graph of packages (every import at any depth): no cycle, so the floors are floors."""
    import ast

    import networkx as nx

    src = ROOT / "src" / "repro"
    graph = nx.DiGraph()
    for path in src.rglob("*.py"):
        rel = path.relative_to(src)
        if len(rel.parts) < 2 or rel.parts[0] in ("conf", "data"):
            continue
        layer = rel.parts[0]
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            for name in names:
                parts = name.split(".")
                if parts[0] == "repro" and len(parts) > 1 and parts[1] in LAYERS and parts[1] != layer:
                    graph.add_edge(layer, parts[1])
    assert set(graph.nodes) <= set(LAYERS)
    assert list(nx.simple_cycles(graph)) == []


def test_old_module_paths_forward_and_warn():
    """``repro.abstraction`` etc. (the pre-package paths) still import, warn, and give the same objects."""
    import importlib

    import repro
    import repro.core.abstraction as new

    sys.modules.pop("repro.abstraction", None)
    with pytest.warns(FutureWarning, match="repro.abstraction moved to repro.core.abstraction"):
        old = importlib.import_module("repro.abstraction")
    assert old.Abstraction is new.Abstraction
    for name, target in repro.MOVED_MODULES.items():
        assert importlib.util.find_spec(target) is not None, (name, target)
