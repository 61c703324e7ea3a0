"""Ŵ, Û′ and the grids are sets (issue 33, item 4).

The audit gave Ŵ as the 3 diagonal points of a 2-D W, each listed 3 times: 9 points, 3 distinct
values per axis, so the product-grid test of the covering radius took them for a 3 × 3 grid and
certified R_w for a W they do not cover (0.99999943 certified, 0 successes in 20 000 runs).  A
repeated point is refused now wherever points enter: the abstraction, the config's inputs, and the
covering radius itself.
"""

from __future__ import annotations

import numpy as np
import pytest

import repro
from repro.core.abstraction import Abstraction, UniformGrid
from repro.core.models import Box, Game
from repro.errors import GridError, RelationError
from repro.relation.noise import covering_radius_squared

W = Box([-0.5, -0.5], [0.5, 0.5])
DIAGONAL = np.array([[-0.5, -0.5], [0.0, 0.0], [0.5, 0.5]])


def game() -> Game:
    """x⁺ = u + 0.1(w₁ + w₂) + 0.01ς on a 2-D W."""
    return Game(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.1, 0.1]], E=[0.0], F=[0.0], R=[[0.01]],
                U=Box([-1.0], [1.0]), W=W, name="two_disturbances")


def grid() -> UniformGrid:
    return UniformGrid(Box([-1.0], [1.0]), [0.1])


def test_the_audits_diagonal_listed_three_times_is_refused_as_w_hat():
    repeated = np.repeat(DIAGONAL, 3, axis=0)
    with pytest.raises(GridError, match="lists the point") as err:
        Abstraction(game(), grid(), np.array([[0.5]]), repeated)
    assert err.value.key == "abstraction.w"


def test_a_repeated_abstract_input_is_refused_as_u_prime():
    with pytest.raises(GridError, match="lists the point") as err:
        Abstraction(game(), grid(), np.array([[0.5], [0.2], [0.5]]), DIAGONAL)
    assert err.value.key == "abstraction.u_prime"


def test_the_covering_radius_counts_distinct_points():
    """9 points with 3 values per axis are no 3 × 3 grid; the 3 × 3 grid itself is one."""
    with pytest.raises(RelationError, match="not a product grid"):
        covering_radius_squared(W, np.repeat(DIAGONAL, 3, axis=0))
    with pytest.raises(RelationError, match="not a product grid"):
        covering_radius_squared(W, DIAGONAL)
    axis = np.array([-1 / 3, 0.0, 1 / 3])
    full = np.array([[a, b] for a in axis for b in axis])
    assert float(covering_radius_squared(W, full)) == pytest.approx(2 * (0.5 - 1 / 3) ** 2, rel=1e-12)


def test_distinct_points_of_a_grid_pass_and_a_single_point_is_a_set():
    axis = np.array([-0.25, 0.25])
    Abstraction(game(), grid(), np.array([[0.5], [0.2]]), np.array([[a, b] for a in axis for b in axis]))
    Abstraction(game(), grid(), np.array([[0.5]]), np.zeros((1, 2)))


def test_a_problem_from_grids_has_distinct_points():
    """The API's grid keywords make Û′ and Ŵ on uniform grids: distinct points, nothing to refuse."""
    p = repro.Problem(game(), _spec(), grid=dict(region=([-1.0], [1.0]), eta=0.1),
                      inputs=dict(step=0.1, u_prime=([-0.5], [0.5])), disturbances=dict(step=0.5))
    for pts in (p.abstraction.u_hat, p.abstraction.w_hat):
        assert np.unique(pts, axis=0).shape[0] == pts.shape[0]


def _spec():
    from repro.spec.automata import Spec

    return Spec.from_config({"name": "reach", "problem": "satisfaction", "horizon": 2,
                             "states": ["go", "done"], "initial": "go", "accepting": ["done"],
                             "labels": {"goal": "[0.3, 0.7]", "other": "else"},
                             "transitions": {"go": {"goal": "done", "other": "go"}, "done": "done"}})
