"""A user's own system in three lines (issue 26 §1): the constructor that builds the abstraction and
Algorithm 1's relation, ``describe()``, and ``to_config()`` giving the same run from YAML."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import repro
from repro.core.models import Box
from repro.errors import ReproError
from repro.framework.build import spec_from_config
from repro.framework.config import compose_experiment
from repro.tasks.runner import run as run_experiment

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "user_config"


def tour():
    game = repro.Game(A=[[0.9]], B=[[1.0]], C=[[1.0]], D=[[1.0]], E=[0.0], F=[0.0], R=[[0.1]],
                      U=Box([-1.0], [1.0]), W=Box([-0.05], [0.05]), name="tour")
    spec = repro.Spec.from_config({
        "name": "reach", "problem": "satisfaction", "horizon": 6, "states": ["q0", "done", "trap"],
        "initial": "q0", "accepting": ["done"],
        "labels": {"lane": ["[-1.4, -0.2)", "(0.2, 1.4]"], "goal": "[-0.2, 0.2]", "out": "else"},
        "transitions": {"q0": {"lane": "q0", "goal": "done", "out": "trap"}, "done": "done", "trap": "trap"}})
    return game, spec


def yaml_guarantee(folder: Path, name: str) -> float:
    cfg = compose_experiment(name, [f"hydra.searchpath=[file://{folder}]", "tracking=none", "validation.enabled=false",
                                    "cache.enabled=false"])
    return run_experiment(cfg, None)["guarantee"]


def test_the_tour_in_three_lines_and_back_to_yaml(tmp_path):
    game, spec = tour()
    problem = repro.Problem(game, spec, grid=dict(region=([-1.5], [1.5]), eta=0.05),
                            inputs=dict(step=0.1, u_prime=([-0.5], [0.5])), disturbances=dict(step=0.05),
                            x0=[1.0], eps_range=(0.01, 0.5))
    g = problem.solve().guarantee_at([1.0])
    text = problem.describe()
    assert "60 cells" in text and "|Û′| = 10" in text and "|Ŵ| = 2" in text and "verified (exact): True" in text
    assert "input_constraints" in text and repr(problem) == text
    exp = problem.to_config(tmp_path)
    assert exp.exists() and yaml.safe_load((tmp_path / "relation" / f"{exp.stem}.yaml").read_text())["M"]
    assert yaml_guarantee(tmp_path, exp.stem) == pytest.approx(g, abs=1e-12)


def test_the_lane_keeping_example_in_three_lines_equals_its_yaml():
    game = repro.game_from_config(yaml.safe_load((EXAMPLES / "model" / "double_integrator.yaml").read_text()))
    spec = spec_from_config(yaml.safe_load((EXAMPLES / "spec" / "stay_in_lane.yaml").read_text()), output_dim=game.q)
    ab = yaml.safe_load((EXAMPLES / "abstraction" / "double_integrator.yaml").read_text())
    problem = repro.Problem(game, spec, grid=dict(region=ab["region"], eta=ab["eta"]),
                            inputs=dict(step=ab["u"]["eta"], u_prime=([-0.2], [0.2])),
                            disturbances=dict(step=ab["w"]["eta"]), x0=[0.1, 0.0], eps_range=(0.02, 2.0))
    g = problem.solve().guarantee_at([0.1, 0.0])
    assert yaml_guarantee(EXAMPLES, "lane_keeping") == pytest.approx(g, abs=1e-12)


def test_a_2d_system_with_2d_inputs_and_box_atoms(tmp_path):
    game = repro.Game(A=[[0.8, 0.1], [0.0, 0.8]], B=[[1.0, 0.0], [0.0, 1.0]], C=[[1.0, 0.0], [0.0, 1.0]],
                      D=[[0.0], [0.0]], E=[0.0, 0.0], F=[0.0, 0.0], R=[[0.05, 0.0], [0.0, 0.05]],
                      U=Box([-0.5, -0.5], [0.5, 0.5]), W=Box([0.0], [0.0]), name="plane")
    spec = spec_from_config({"name": "reach_box", "problem": "satisfaction", "horizon": 5,
                             "atoms": {"goal": "[0.3, 0.7] x [0.3, 0.7]", "safe": "[-1, 1] x [-1, 1]"},
                             "formula": "safe U goal"}, output_dim=2)
    problem = repro.Problem(game, spec, grid=dict(region=([-1.0, -1.0], [1.0, 1.0]), eta=[0.1, 0.1]),
                            inputs=dict(step=[0.25, 0.25], u_prime=([-0.25, -0.25], [0.25, 0.25])),
                            x0=[-0.2, -0.2], eps_range=(0.02, 0.5))
    g = problem.solve().guarantee_at([-0.2, -0.2])
    assert 0.0 < g <= 1.0
    exp = problem.to_config(tmp_path)
    assert yaml_guarantee(tmp_path, exp.stem) == pytest.approx(g, abs=1e-12)


@pytest.mark.parametrize("kwargs,key", [
    (dict(grid=dict(region=([-1.5], [1.5]), etta=0.05)), "grid.etta"),
    (dict(grid=dict(region=([-1.5], [1.5]))), "grid"),
    (dict(grid=dict(region=([-1.5], [1.5]), eta=0.05), inputs=dict(u_prime=([-0.5], [0.5]))), "inputs.step"),
    (dict(grid=dict(region=([-1.5], [1.5]), eta=0.05), inputs=dict(step=0.1)), "disturbances.step"),
    (dict(grid=dict(region="everywhere", eta=0.05), inputs=dict(step=0.1), disturbances=dict(step=0.05)),
     "grid.region"),
    (dict(grid=dict(region=([-1.5], [1.5]), eta=0.05), inputs=dict(step=0.1), disturbances=dict(step=0.05),
          x0=[1.0, 2.0]), "x0"),
])
def test_what_a_user_gets_wrong_is_refused_naming_the_key(kwargs, key):
    game, spec = tour()
    with pytest.raises(ReproError) as err:
        repro.Problem(game, spec, **kwargs)
    assert err.value.key == key
