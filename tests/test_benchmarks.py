"""The benchmarks' cases still build from the shipped configs (no timing here: timings are the
benchmarks' own output).  A benchmark that no longer starts is found by the tests, not by the
next person who wants a number.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def bench(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"bench_{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(BENCH))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH))
    return module


@pytest.mark.parametrize("case,cells,inputs", [("psi1", 3500, 13), ("psi2", 7500, 13), ("psi3", 4400, 13)])
def test_synthesis_benchmark_cases(case, cells, inputs):
    ab, spec, eps, delta = bench("synthesis").paper_case(case)
    assert (ab.grid.size, ab.u_hat.shape[0], delta) == (cells, inputs, 0.0) and eps > 0
    assert spec["name"] == case


def test_cs1bas_benchmark_case_is_the_shipped_model():
    from repro.framework.config import compose_experiment
    ab, spec, _, _ = bench("synthesis").cs1bas_case()
    shipped = compose_experiment("arch_cs1bas")["model"]
    np.testing.assert_array_equal(ab.game.A, np.asarray(shipped["A"], float))
    assert ab.grid.size == 160_000 and ab.game.q == 1


def test_storm_and_monte_carlo_benchmark_cases():
    ab, spec = bench("storm").setup()
    assert ab.w_hat.shape == (1, 1) and ab.grid.size == 4400 and spec.horizon == 40
    game, ab1, spec1, rel = bench("montecarlo").quadrotor_psi1(horizon=3)
    assert spec1.horizon == 3 and rel.verification["valid"]
