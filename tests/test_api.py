"""The Python API (issue 13): the README snippet, objects instead of configs, refusals, the cache's home."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import repro
from repro.errors import RelationError

SNIPPET = ["abstraction.eta=[0.016,0.022]", "tracking=none", "spec.horizon=12"]


@pytest.fixture(scope="module")
def solved():
    problem = repro.Problem.from_experiment("quadrotor_psi3", overrides=SNIPPET)
    return problem, problem.solve()


def test_exports():
    assert set(repro.__all__) >= {"Problem", "Game", "Spec", "Abstraction", "Relation", "Solution",
                                  "MonteCarloResult", "run", "find_relation", "verify_relation", "ReproError"}


def test_snippet_agrees_with_the_command_line(solved, tmp_path):
    problem, solution = solved
    assert problem.relation.verification["valid"] and problem.repair["repaired"]
    g = solution.guarantee_at([-0.48, 0.45])
    proc = subprocess.run([sys.executable, "-m", "repro", "experiment=quadrotor_psi3", *SNIPPET,
                           "validation.n_runs=500", f"hydra.run.dir={tmp_path / 'cli'}"],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path,
                          env=dict(os.environ, REPRO_CACHE_DIR=str(tmp_path / "cache")))
    assert proc.returncode == 0, proc.stderr
    cli = json.loads((tmp_path / "cli" / "results.json").read_text())
    assert abs(g - cli["guarantee"]) <= 1e-12
    run = repro.run("quadrotor_psi3", overrides=SNIPPET + ["validation.n_runs=500"], out_dir=tmp_path / "api")
    assert run.results == json.loads((tmp_path / "api" / "results.json").read_text())
    assert abs(run.guarantee - cli["guarantee"]) <= 1e-12
    with np.load(tmp_path / "cli" / "values.npz") as v:
        np.testing.assert_array_equal(v["V"], solution.V)
    with np.load(tmp_path / "cli" / "policy.npz") as p:
        np.testing.assert_array_equal(p["policy"], solution.policy)


def test_solution_views(solved):
    problem, solution = solved
    da = solution.to_xarray()
    assert da.dims == ("q", "x1", "x2") and da.shape == solution.V.shape
    np.testing.assert_allclose(da.coords["x1"].values, problem.abstraction.grid.centers_along(0))
    df = solution.to_pandas()
    assert len(df) == solution.V.size and {"q", "x1", "x2", "V"} <= set(df.columns)
    assert solution.plot() is not None
    mc = solution.simulate(x0=[-0.48, 0.45], n_runs=600, adversary="worst_case", seed=0, executor="serial")
    assert mc.ci_low <= mc.p <= mc.ci_high
    assert mc.ci_low >= solution.guarantee_at([-0.48, 0.45]) - 0.05
    table = mc.to_pandas()
    assert table.index.name == "k" and table["first_hit"].sum() == mc.hits and table.attrs["n_runs"] == 600
    assert mc.plot() is not None


def test_simulate_takes_the_run_settings_of_the_cli(solved, monkeypatch):
    """Solution.simulate passes the validation and executor settings as the CLI's Monte Carlo does."""
    import repro.core.validation
    from repro.framework.build import run_config
    from repro.framework.stages import monte_carlo_options

    problem, solution = solved
    seen = {}

    class Stop(Exception):
        pass

    def fake(*a, **kw):
        seen.update(kw)
        raise Stop

    monkeypatch.setattr(repro.core.validation, "monte_carlo", fake)
    settings = {**problem.settings, "executor": {"backend": "dask", "address": "tcp://127.0.0.1:8786"},
                "validation": {**problem.settings["validation"], "chunk_size": 300}}
    problem = dataclasses.replace(problem, settings=settings)      # the settings, read once as the CLI reads them
    solution = problem.solve()
    with pytest.raises(Stop):
        solution.simulate(x0=[-0.48, 0.45], n_runs=600, seed=3)
    want = {**monte_carlo_options(run_config(settings)), "n_runs": 600, "adversary": "uniform", "seed": 3, "latency_steps": 0}
    assert seen == want and seen["address"] == "tcp://127.0.0.1:8786" and seen["chunk_size"] == 300


def test_problem_from_objects_verifies_its_relation():
    cx = repro.Problem.from_experiment("counterexample_assumption_5_2", overrides=["tracking=none"])
    again = repro.Problem(game=cx.game, spec=cx.spec, abstraction=cx.abstraction, relation=cx.relation,
                          reduction=cx.reduction, x0=np.array([0.0]))
    assert again.verified
    sol = again.solve()
    assert sol.guarantee_at([0.0]) == pytest.approx(0.0, abs=1e-80)
    assert sol.paper is not None and sol.paper.V[0].max() > 0.1
    from dataclasses import replace
    bad = replace(cx.relation, epsilon=0.5, verification=None)
    with pytest.raises(RelationError, match="does not verify"):
        repro.Problem(game=cx.game, spec=cx.spec, abstraction=cx.abstraction, relation=bad, reduction=cx.reduction)
    with pytest.warns(UserWarning, match="allow_unverified"):
        loose = repro.Problem(game=cx.game, spec=cx.spec, abstraction=cx.abstraction, relation=bad,
                              reduction=cx.reduction, allow_unverified=True)
    assert loose.solve().guarantee_at([0.0]) is None


def test_a_grid_without_a_valid_relation_is_refused():
    """The issue's η = (0.04, 0.05): the published relation needs ε = 0.598 there, where ν leaves U."""
    with pytest.raises(RelationError, match="input_constraints"):
        repro.Problem.from_experiment("quadrotor_psi3", overrides=["abstraction.eta=[0.04,0.05]"])


def test_the_api_cache_is_per_user_not_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("REPRO_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    problem = repro.Problem.from_experiment("counterexample_assumption_5_2", overrides=["spec.horizon=4"])
    first = problem.solve()
    assert not (tmp_path / ".cache").exists()
    assert list((tmp_path / "xdg").rglob("*.npz"))
    assert problem.solve().cache_hits["synthesis"] and not first.cache_hits["synthesis"]
    elsewhere = repro.Problem.from_experiment("counterexample_assumption_5_2", overrides=["spec.horizon=4"],
                                              cache_dir=tmp_path / "mine")
    elsewhere.solve()
    assert list(Path(tmp_path / "mine").rglob("*.npz"))
