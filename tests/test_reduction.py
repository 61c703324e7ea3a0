"""Tests of the model-order reduction of Section 4.1 (repro.core.reduction)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from repro.core.models import Box, Game
from repro.core.reduction import (
    check_image_conditions,
    default_R_tilde,
    identity_reduction,
    reduce_game,
    reduced_noise,
)
from repro.errors import ConfigError, RelationError
from repro.framework.build import game_from_config, reduction_from_config

CONF = Path(__file__).resolve().parents[1] / "src" / "repro" / "conf"


def load(kind: str, name: str) -> dict:
    return yaml.safe_load((CONF / kind / f"{name}.yaml").read_text())


@pytest.fixture(scope="module")
def running():
    game = game_from_config(load("model", "running_example"))
    return game, reduction_from_config(game, load("reduction", "running_example"))


@pytest.fixture(scope="module")
def comparison():
    game = game_from_config(load("model", "comparison"))
    return game, reduction_from_config(game, load("reduction", "comparison"))


def assert_identities(game, red, tol=1e-9):
    P, gr = red.P, red.game_r
    assert np.allclose(gr.C, game.C @ P, atol=tol, rtol=0)
    assert np.allclose(gr.F, game.F @ P, atol=tol, rtol=0)
    assert np.allclose(game.E, P @ gr.E - game.B @ red.G, atol=tol, rtol=0)
    assert np.allclose(game.A @ P, P @ gr.A - game.B @ red.Q, atol=tol, rtol=0)
    assert np.allclose(game.D, P @ gr.D - game.B @ red.S, atol=tol, rtol=0)


def test_running_example_identities(running):
    game, red = running
    assert_identities(game, red)
    assert red.game_r.A[0, 0] == 0.55 and red.game_r.E[0, 0] == 0.32
    assert red.game_r.nonlinearity == "sin" and red.game_r.slope_bounds == (-1.0, 1.0)
    assert max(red.residuals.values()) < 1e-12


def test_running_example_against_print(running):
    game, red = running
    # printed values that the definitions reproduce (4 decimals)
    assert red.game_r.C[0, 0] == pytest.approx(0.1686, abs=6e-5)
    assert np.allclose(red.G.ravel(), [-0.0334, -0.0311, -0.0342], atol=6e-5)
    assert np.allclose(red.S.ravel(), [0.0021, 0.0038, -0.0014], atol=6e-5)
    assert np.allclose(red.Q.ravel()[1:], [-0.1269, 0.1877], atol=6e-5)
    Rt = default_R_tilde(game.B, red.P, red.game_r.B)
    assert np.allclose(Rt.ravel(), [0.0422, 0.0213, 0.0562], atol=1e-4)
    M = np.array(load("relation", "paper_running_example")["M"])
    assert reduced_noise(red.P, M, game.R)[0, 0] == pytest.approx(0.8256, abs=6e-5)
    # disagreements with the print (recorded in reports/findings_relation.md)
    assert red.game_r.F[0, 0] == pytest.approx(0.917753, abs=1e-6)        # paper prints 0.7957
    assert red.Q[0, 0] == pytest.approx(-0.16705, abs=1e-5)               # paper prints -0.1617


def test_comparison_against_print(comparison):
    game, red = comparison
    assert_identities(game, red)
    assert red.game_r.C[0, 0] == pytest.approx(0.14, abs=1e-12)
    assert np.allclose(red.Q.ravel(), [-0.1179, -0.0694, 0.1094], atol=6e-5)
    assert not np.any(red.G) and not np.any(red.S)
    Rt = default_R_tilde(game.B, red.P, red.game_r.B)
    assert np.allclose(Rt.ravel(), [0.0369, 0.0172, 0.0340], atol=6e-5)
    M = np.array(load("relation", "paper_comparison")["M"])
    assert reduced_noise(red.P, M, game.R)[0, 0] == pytest.approx(0.9939, abs=6e-5)


def test_identity_reduction(running):
    game, _ = running
    red = identity_reduction(game)
    assert red.is_identity
    for name in "ABCDEFR":
        assert np.array_equal(getattr(red.game_r, name), getattr(game, name))
    assert not np.any(red.Q) and not np.any(red.G) and not np.any(red.S)
    red2 = reduction_from_config(game, load("reduction", "identity"))
    assert np.array_equal(red2.P, np.eye(3)) and not np.any(red2.Q)


def _bad_game(A=None, D=None, E=None):
    A = np.diag([0.5, 0.4, 0.3]) if A is None else A
    return Game(A=A, B=np.array([[1.0], [0.0], [0.0]]), C=np.ones((1, 3)),
                D=np.zeros((3, 1)) if D is None else D, E=np.zeros((3, 1)) if E is None else E,
                F=np.zeros((1, 3)), R=np.ones((3, 1)), U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))


@pytest.mark.parametrize("which, kwargs", [
    ("im AP", dict(A=np.array([[0.5, 0, 0], [0, 0.4, 0], [0, 0.3, 0.3]]))),
    ("im D", dict(D=np.array([[0.0], [0.0], [1.0]]))),
    ("im E", dict(E=np.array([[0.0], [0.0], [1.0]]))),
])
def test_image_condition_refused(which, kwargs):
    game = _bad_game(**kwargs)
    P = np.array([[0.0], [1.0], [0.0]])
    with pytest.raises(RelationError) as info:
        reduce_game(game, P, U_r=Box([-1.0], [1.0]), W_r=Box([0.0], [0.0]))
    assert which in str(info.value) and info.value.key == "reduction.P"


def test_image_conditions_pass_report():
    game = _bad_game()
    res = check_image_conditions(game.A, game.B, game.D, game.E, np.array([[0.0], [1.0], [0.0]]))
    assert set(res) == {"im AP", "im D", "im E"} and max(res.values()) < 1e-12


def test_incompatible_given_A_r_refused():
    game = _bad_game()
    P = np.array([[0.0], [1.0], [0.0]])     # A P = 0.4 e2; with Â_r = 0.9 the rest 0.5 e2 is not in im B
    with pytest.raises(RelationError, match="A_r"):
        reduce_game(game, P, A_r=[[0.9]], U_r=Box([-1.0], [1.0]), W_r=Box([0.0], [0.0]))
    red = reduce_game(game, P, A_r=[[0.4]], U_r=Box([-1.0], [1.0]), W_r=Box([0.0], [0.0]))
    assert_identities(game, red)


def test_missing_reduced_input_box(running):
    game, _ = running
    with pytest.raises(ConfigError):
        reduce_game(game, np.array([[0.6199], [0.4443], [0.6219]]))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_reduced_noise_is_M_optimal(seed):
    rng = np.random.default_rng(seed)
    s, sh, d = 3, rng.integers(1, 3), rng.integers(1, 3)
    P = rng.normal(size=(s, sh))
    R = rng.normal(size=(s, d))
    X = rng.normal(size=(s, s))
    M = X @ X.T + 0.1 * np.eye(s)
    Rr = reduced_noise(P, M, R)

    def cost(Z):
        E = R - P @ Z
        return np.trace(E.T @ M @ E)
    base = cost(Rr)
    for _ in range(5):
        assert cost(Rr + 1e-3 * rng.normal(size=Rr.shape)) >= base - 1e-12
    # Remark 4.3: with B invertible B R̃ = P B̂_r exactly
    B = rng.normal(size=(s, s)) + 3 * np.eye(s)
    Br = rng.normal(size=(sh, 2))
    assert np.allclose(B @ default_R_tilde(B, P, Br), P @ Br, atol=1e-9)
