"""The game class: dimensions validated on construction, dynamics as in (4.1)."""

import numpy as np
import pytest

from repro.core.models import Box, Game
from repro.errors import ConfigError, DimensionError


def test_dimension_errors_name_the_matrix():
    with pytest.raises(DimensionError, match="B has shape"):
        Game(A=np.eye(2), B=np.ones((3, 1)), C=[[1, 0]], D=np.zeros((2, 1)), E=[0, 0], F=[0, 0],
             R=np.eye(2), U=Box([-1], [1]), W=Box([0], [0]))
    with pytest.raises(DimensionError, match="A must be square"):
        Game(A=np.ones((2, 3)), B=np.ones((2, 1)), C=[[1, 0]], D=np.zeros((2, 1)), E=[0, 0],
             F=[0, 0], R=np.eye(2), U=Box([-1], [1]), W=Box([0], [0]))
    with pytest.raises(DimensionError, match="U has dimension"):
        Game(A=np.eye(2), B=np.ones((2, 1)), C=[[1, 0]], D=np.zeros((2, 1)), E=[0, 0], F=[0, 0],
             R=np.eye(2), U=Box([-1, -1], [1, 1]), W=Box([0], [0]))


def test_unknown_nonlinearity_and_bad_slopes():
    kw = dict(A=np.eye(1), B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[1.0], F=[1.0], R=[[1.0]],
              U=Box([-1], [1]), W=Box([0], [0]))
    with pytest.raises(ConfigError, match="unknown nonlinearity"):
        Game(nonlinearity="cube", **kw)
    with pytest.raises(ConfigError, match="b_lo > b_hi"):
        Game(nonlinearity="sin", slope_bounds=(1.0, -1.0), **kw)
    assert Game(nonlinearity="sin", **kw).slope_bounds == (-1.0, 1.0)


def test_step_is_the_difference_equation():
    rng = np.random.default_rng(0)
    A, B, D, E, F, R = (rng.normal(size=s) for s in [(3, 3), (3, 2), (3, 1), (3, 1), (1, 3), (3, 2)])
    g = Game(A=A, B=B, C=np.eye(1, 3), D=D, E=E, F=F, R=R, U=Box([-1, -1], [1, 1]), W=Box([-1], [1]),
             nonlinearity="sin")
    x, u, w, z = rng.normal(size=3), rng.normal(size=2), rng.normal(size=1), rng.normal(size=2)
    expected = A @ x + B @ u + E[:, 0] * np.sin(F[0] @ x) + D @ w + R @ z
    np.testing.assert_allclose(g.step(x, u, w, z), expected, atol=1e-14)
    assert not Game(A=A, B=B, C=np.eye(1, 3), D=D, E=E, F=F, R=R, U=Box([-1, -1], [1, 1]),
                    W=Box([0], [0])).has_adversary
