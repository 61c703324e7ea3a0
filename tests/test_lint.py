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
        if mod in ("repro.pipeline", "repro", "repro.__main__"):
            continue          # the deprecated shim and the package's re-exports; the entry point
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
