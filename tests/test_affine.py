"""Affine dynamics x⁺ = Ax + Bu + Eφ(Fx) + Dw + Rς + c and vector outputs (issue 15), on tiny grids.

The affine model is checked against the same model written in shifted coordinates
z = x − x* (x* = (I − A)⁻¹ c), where it has no constant term: the abstractions, the
operators and the closed loop must agree.
"""

from __future__ import annotations

import numpy as np
import pytest

from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.reduction import identity_reduction, reduce_game
from repro.core.synthesis import synthesize
from repro.core.validation import monte_carlo
from repro.errors import RelationError
from repro.framework.build import reduction_from_config
from repro.relation import Relation, verify_relation
from repro.spec.automata import Spec
from systems import brute_force_operator

A = np.array([[0.6, 0.1], [0.0, 0.7]])
B = np.array([[0.5], [0.3]])
R = np.diag([0.08, 0.06])
C_OUT = np.eye(2)
c = np.array([1.2, -0.9])
X_STAR = np.linalg.solve(np.eye(2) - A, c)          # the fixed point of x⁺ = Ax + c


def games():
    kw = dict(A=A, B=B, C=C_OUT, D=np.zeros((2, 1)), E=[0, 0], F=[0, 0], R=R, U=Box([-2.0], [2.0]),
              W=Box([0.0], [0.0]))
    return Game(c=c, name="affine", **kw), Game(name="shifted", **kw)


def box_spec(shift: np.ndarray, horizon: int = 4) -> Spec:
    a, b = X_STAR - shift - 0.25, X_STAR - shift + 0.25
    goal = f"[{float(a[0])!r}, {float(b[0])!r}] x [{float(a[1])!r}, {float(b[1])!r}]"
    return Spec.from_config(dict(name="reach_box", problem="satisfaction", horizon=horizon, states=["q0", "q1"],
                                 initial="q0", accepting=["q1"], labels={"goal": goal, "other": "else"},
                                 transitions={"q0": {"goal": "q1", "other": "q0"}, "q1": "q1"}), output_dim=2)


def abstraction(game: Game, shift: np.ndarray) -> Abstraction:
    lo = X_STAR - shift - 0.8
    return Abstraction(game, UniformGrid(Box(lo, lo + 1.6), [0.2, 0.2]), input_points(Box([-0.5], [0.5]), 0.25, "u"),
                       np.zeros((1, 1)))


def test_the_constant_term_enters_the_means_and_the_dense_kernel():
    affine, shifted = games()
    x, u = np.array([0.3, -0.2]), np.array([0.4])
    np.testing.assert_allclose(affine.mean(x, u, [0.0]), A @ x + B @ u + c, atol=1e-15)
    ab = abstraction(affine, np.zeros(2))
    np.testing.assert_allclose(ab.means()[:, :, 0, :],
                               ab.centers[:, None, :] @ A.T + ab.u_hat[None] @ B.T + c, atol=1e-14)
    T = ab.dense_kernel()
    T_shift = abstraction(shifted, X_STAR).dense_kernel()
    np.testing.assert_allclose(T, T_shift, atol=1e-12)
    assert T[..., :-1].sum(axis=-1).max() > 0.3          # the goal is not outside the grid


def test_affine_model_equals_the_hand_shifted_one():
    affine, shifted = games()
    spec_a, spec_s = box_spec(np.zeros(2)), box_spec(X_STAR)
    ab_a, ab_s = abstraction(affine, np.zeros(2)), abstraction(shifted, X_STAR)
    for eps in (0.0, 0.05):
        va = synthesize(ab_a, spec_a, eps, 0.0).V
        vs = synthesize(ab_s, spec_s, eps, 0.0).V
        np.testing.assert_allclose(va, vs, atol=1e-10)
        assert np.any((va > 1e-3) & (va < 1 - 1e-3))
        V_ref, _, _ = brute_force_operator(ab_a, spec_a, eps, 0.0)
        np.testing.assert_allclose(va, V_ref[:, :-1], atol=1e-12)


def test_closed_loop_with_affine_term_matches_the_shifted_one():
    affine, shifted = games()
    rel = Relation(M=np.eye(2), K=np.array([[-0.4, -0.1]]), L=None, epsilon=0.05, delta=0.0)
    ab_a, ab_s = abstraction(affine, np.zeros(2)), abstraction(shifted, X_STAR)
    spec_a, spec_s = box_spec(np.zeros(2), 2), box_spec(X_STAR, 2)
    res_a = synthesize(ab_a, spec_a, rel.epsilon, 0.0)
    res_s = synthesize(ab_s, spec_s, rel.epsilon, 0.0)
    x0 = X_STAR + np.array([0.55, -0.45])
    cell_a = int(ab_a.grid.locate(x0)[0])
    cell_s = int(ab_s.grid.locate(x0 - X_STAR)[0])
    kw = dict(n_runs=20_000, seed=5, executor="serial", latency_steps=0, n_samples=10)
    mc_a = monte_carlo(affine, ab_a, spec_a, rel, res_a, identity_reduction(affine), x0, cell_a, **kw)
    mc_s = monte_carlo(shifted, ab_s, spec_s, rel, res_s, identity_reduction(shifted), x0 - X_STAR, cell_s, **kw)
    assert abs(mc_a.p - mc_s.p) < 0.02 and 0.2 < mc_a.p < 0.99
    np.testing.assert_allclose(res_a.V, res_s.V, atol=1e-10)
    lo, hi = mc_a.interval()
    assert 0.2 < res_a.V[0, cell_a] <= hi                            # the bound holds for the affine loop
    np.testing.assert_allclose(mc_a.samples["y"][:, 0], np.tile(x0, (10, 1)))


def test_reduction_carries_the_constant_term():
    """c ∈ im P + im B: c = P ĉ_r − B g_c, and the interface adds g_c (error dynamics unchanged)."""
    game = Game(A=np.diag([0.5, 0.5, 0.5]), B=np.array([[1.0], [0.0], [0.0]]), C=[[0.0, 1.0, 1.0]],
                D=np.zeros((3, 1)), E=[0, 0, 0], F=[0, 0, 0], R=np.array([[0.1], [0.1], [0.1]]),
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]), c=[0.7, 0.2, 0.2])
    P = np.array([[0.0], [1.0], [1.0]])
    red = reduce_game(game, P, B_r=[[1.0]])
    c_r, g_c = red.game_r.c, red.g_c
    np.testing.assert_allclose(P @ c_r - game.B @ g_c, game.c, atol=1e-12)
    assert red.residuals["c"] <= 1e-12 and red.residuals["im c"] <= 1e-12 and g_c[0] == pytest.approx(-0.7)
    with pytest.raises(RelationError, match="image condition im c"):
        reduce_game(Game(**{**_fields(game), "c": [0.7, 0.2, -0.2]}), P, B_r=[[1.0]])
    red_cfg = reduction_from_config(game, {"P": P.tolist(), "B_r": [[1.0]]})
    np.testing.assert_allclose(red_cfg.g_c, g_c)


def _fields(game: Game) -> dict:
    return dict(A=game.A, B=game.B, C=game.C, D=game.D, E=game.E, F=game.F, R=game.R, U=game.U, W=game.W)


def test_verifier_counts_the_offset_in_the_input_constraints():
    """g_c shifts ν: with |g_c| near the input bound the input-constraint margin shrinks by |g_c|."""
    base = dict(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.1]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    P = np.array([[1.0]])
    rel = Relation(M=np.eye(1), K=np.array([[-0.5]]), L=None, epsilon=0.2, delta=0.0)
    margins = []
    for offset in (0.0, 0.3):
        game = Game(c=[offset], **base)
        red = reduce_game(game, P, c_r=[0.0])            # the abstraction drops c: g_c = −c
        ab = Abstraction(red.game_r, UniformGrid(Box([-1.0], [1.0]), [0.05]), input_points(Box([-0.5], [0.5]), 0.1, "u"),
                         np.zeros((1, 1)))
        ver = verify_relation(game, red, rel, eta=[0.05], u_prime_points=ab.u_hat, w_hat_points=ab.w_hat,
                              x_hat_points=ab.centers)
        margins.append(ver["margins"]["input_constraints"])
    assert margins[0] - margins[1] == pytest.approx(0.3, abs=1e-12)


def test_greedy_adversary_on_box_letters_in_the_plane():
    """Two outputs, W pushes y1: the greedy Player II pushes towards the bad box and does worse than uniform."""
    game = Game(A=np.eye(2) * 0.5, B=np.array([[0.0], [0.5]]), C=np.eye(2), D=np.array([[0.5], [0.0]]),
                E=[0, 0], F=[0, 0], R=np.diag([0.1, 0.1]), U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]))
    spec = Spec.from_config(dict(name="stay", problem="violation", horizon=5, states=["ok", "bad"], initial="ok",
                                 accepting=["bad"], labels={"safe": "[-0.6, 0.6] x [-0.6, 0.6]", "out": "else"},
                                 transitions={"ok": {"safe": "ok", "out": "bad"}, "bad": "bad"}), output_dim=2)
    ab = Abstraction(game, UniformGrid(Box([-0.8, -0.8], [0.8, 0.8]), [0.1, 0.1]),
                     input_points(Box([-0.5], [0.5]), 0.5, "u"), input_points(game.W, 0.5, "w"))
    rel = Relation(M=np.eye(2), K=np.zeros((1, 2)), L=None, epsilon=0.1, delta=0.0)
    res = synthesize(ab, spec, rel.epsilon, 0.0)
    x0 = np.array([0.45, 0.0])
    cell = int(ab.grid.locate(x0)[0])
    kw = dict(n_runs=20_000, seed=1, executor="serial", latency_steps=0, n_samples=0)
    uni = monte_carlo(game, ab, spec, rel, res, None, x0, cell, adversary="uniform", **kw)
    greedy = monte_carlo(game, ab, spec, rel, res, None, x0, cell, adversary="greedy", **kw)
    hi = monte_carlo(game, ab, spec, rel, res, None, x0, cell, adversary="hi", **kw)
    assert greedy.p < uni.p - 0.05                      # P_e: the greedy adversary hurts
    assert abs(greedy.p - hi.p) < 0.03                 # from x0 > 0 pushing +0.5 on y1 is the riskiest move
