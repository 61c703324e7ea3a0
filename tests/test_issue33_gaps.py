"""Tests for what no test exercised (issue 33, item 7): four gaps a mutation run found.

* the exact γ3 bound on a two-dimensional cell, whose corners give different values (on a 1-D
  cell both corners give the same one, so a bound taken at the wrong corner passed);
* the exact input-feasibility decision on an asymmetric U, reached past the float pre-filter
  (the asymmetric cases of test_verifier.py are rejected earlier on their float margins);
* the unbounded record's ``lower_at_x0`` (no test read it);
* the disk cache of a repaired published relation, whose hit must be verified again.

Each has its mutant in tests/mutants.py ("issue 33: four gaps no test exercised").
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest

from repro.core.models import Box, Game
from repro.core.reduction import identity_reduction
from repro.core.synthesis import synthesize
from repro.framework import stages
from repro.framework.build import initial_points
from repro.framework.config import compose_experiment
from repro.framework.stages import build_setup, initial_cells, label_epsilon, relation_verify_kwargs
from repro.relation import Relation, verify_relation
from repro.relation import verify as verify_module
from repro.tasks.unbounded import resolve_horizon


def conjugate_game(game: Game, T: np.ndarray) -> Game:
    """The game in the coordinates x' = T x (T a signed permutation: every product is exact)."""
    return Game(A=T @ game.A @ T.T, B=T @ game.B, C=game.C @ T.T, D=T @ game.D, E=T @ game.E.reshape(game.s, -1),
                F=game.F.reshape(-1, game.s) @ T.T, R=T @ game.R, U=game.U, W=game.W, c=T @ np.ravel(game.c),
                nonlinearity=game.nonlinearity, slope_bounds=game.slope_bounds, name=f"{game.name}_conjugate")


def cell_max_norm(M: np.ndarray, eta: np.ndarray, n: int = 201) -> float:
    """max over β on an n × n grid of [−η₁/2, η₁/2] × [−η₂/2, η₂/2] (ends included) of √(βᵀMβ)."""
    b1, b2 = np.meshgrid(np.linspace(-eta[0] / 2, eta[0] / 2, n), np.linspace(-eta[1] / 2, eta[1] / 2, n),
                         indexing="ij")
    beta = np.stack([b1.ravel(), b2.ravel()], axis=1)
    return float(np.sqrt(np.max(np.einsum("ij,jk,ik->i", beta, M, beta))))


# ----------------------------------------------------------------------------- 1. γ3 on a 2-D cell
@pytest.fixture(scope="module")
def quadrotor_repaired(tmp_path_factory):
    """The published quadrotor relation (ψ3) as the run repairs and verifies it, on a fresh cache."""
    cfg = compose_experiment("quadrotor_psi3", ["tracking=none", f"cache.dir={tmp_path_factory.mktemp('cache')}"])
    st = build_setup(cfg)
    return cfg, st, relation_verify_kwargs(cfg["relation"], st.abstraction)


def test_exact_gamma3_of_the_repaired_quadrotor_relation_is_the_max_over_its_2d_cell(quadrotor_repaired):
    """γ3 = max over β ∈ Δ of ‖Pβ‖_M (P = I): the exact bound covers the whole cell, tightly.

    The quadrotor's cell is square and M couples the axes (M₁₂ > 0): the corners ±(η₁/2, η₂/2)
    give 0.0181, the corners ±(η₁/2, −η₂/2) only 0.0103, so a bound at one corner class is wrong.
    """
    _, st, _ = quadrotor_repaired
    ver = st.relation.verification
    assert st.repair["repaired"] and ver["valid"] and ver["decision"] == "exact"
    np.testing.assert_array_equal(st.reduction.P, np.eye(2))
    M, eta = np.asarray(st.relation.M, float), np.asarray(st.abstraction.grid.eta, float)
    assert eta.shape == (2,)
    brute = cell_max_norm(M, eta)
    across = math.sqrt(np.array([eta[0], -eta[1]]) @ M @ np.array([eta[0], -eta[1]])) / 2
    assert brute > 1.5 * across                     # the two corner classes differ: a real 2-D cell
    up = ver["gamma_upper"]["gamma3"]
    # a rigorous upper bound (Δ is η/2 plus 8u(|x̂| + η) per axis: a relative excess below 1e-12)
    assert brute <= up <= brute * (1 + 1e-12)
    assert ver["gamma"]["gamma3"] == pytest.approx(brute, rel=1e-12)


def test_exact_gamma3_is_invariant_under_a_reflection_of_the_cell(quadrotor_repaired):
    """The quadrotor in the coordinates (x₁, −x₂): the same relation conjugated (M₁₂ < 0 now), so the
    largest ‖β‖_M is at the corners ±(η₁/2, −η₂/2).  Every exact quantity is the same, so is γ3's
    bound, bit for bit, and the verdict."""
    cfg, st, kw = quadrotor_repaired
    T = np.diag([1.0, -1.0])
    game = conjugate_game(st.game, T)
    red = identity_reduction(game)
    np.testing.assert_array_equal(red.game_r.R, T @ st.reduction.game_r.R)     # R̂_r = R (δ = 0) in both
    rel = st.relation
    M = T @ np.asarray(rel.M, float) @ T
    assert M[0, 1] < 0
    moved = Relation(M=M, K=np.asarray(rel.K, float) @ T, L=None, epsilon=rel.epsilon, delta=rel.delta,
                     kappa=rel.kappa, R_tilde=rel.R_tilde, u_prime=rel.u_prime, source="reflected")
    kw = dict(kw, x_hat_points=np.asarray(kw["x_hat_points"], float) @ T)
    ver = verify_relation(game, red, moved, **kw)
    assert ver["valid"] and ver["decision"] == "exact"
    brute = cell_max_norm(M, np.asarray(kw["eta"], float))
    up = ver["gamma_upper"]["gamma3"]
    assert up == rel.verification["gamma_upper"]["gamma3"]
    assert brute <= up <= brute * (1 + 1e-12)


# ----------------------------------------------------------------------------- 2. input constraints, asymmetric U
#: x⁺ = u + 0.01ς (P = I: Q = G = 0, R̃ = 1), so ν = K(x − x̂) + û and the (Cd.3) margin is, exactly,
#: min(hi − max Û′ − ε|K|/√M, min Û′ − ε|K|/√M − lo).  √M = 3/2 exactly.
TINY_M, TINY_K, TINY_ETA = 2.25, -0.5, 0.1


def tiny_case(lo: float, hi: float, u_hat: list[float]):
    game = Game(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.01]],
                U=Box([lo], [hi]), W=Box([0.0], [0.0]), name="asymmetric_u")
    red = identity_reduction(game)
    assert not np.any(red.Q) and not np.any(red.G) and not np.any(red.g_c)
    centers = (np.arange(-10, 10) + 0.5)[:, None] * TINY_ETA
    kw = dict(eta=[TINY_ETA], u_prime_points=np.array(u_hat)[:, None], w_hat_points=np.zeros((1, 1)),
              x_hat_points=centers)
    return game, red, kw


def exact_input_margin(lo: float, hi: float, u_hat: list[float], eps: float) -> Fraction:
    """The (Cd.3) margin of the tiny case in rational arithmetic, on the floats as given."""
    spread = Fraction(eps) * abs(Fraction(TINY_K)) / Fraction(3, 2)
    assert Fraction(3, 2) ** 2 == Fraction(TINY_M)
    return min(Fraction(hi) - max(map(Fraction, u_hat)) - spread, min(map(Fraction, u_hat)) - spread - Fraction(lo))


def boundary_epsilons(lo: float, hi: float, u_hat: list[float]) -> tuple[float, float]:
    """The largest float ε whose exact margin is ≥ 0 and the next float (margin < 0)."""
    room = (min(u_hat) - lo) if abs(min(u_hat) - lo) < abs(hi - max(u_hat)) else (hi - max(u_hat))
    eps = room * 1.5 / abs(TINY_K)
    while exact_input_margin(lo, hi, u_hat, eps) < 0:
        eps = math.nextafter(eps, 0.0)
    while exact_input_margin(lo, hi, u_hat, math.nextafter(eps, math.inf)) >= 0:
        eps = math.nextafter(eps, math.inf)
    return eps, math.nextafter(eps, math.inf)


#: U = [−0.3, 0.7] with Û′ near its lower end (the lower side binds), and the mirror image.
ASYMMETRIC = [("lower side binds", -0.3, 0.7, [-0.1, 0.05, 0.2]),
              ("upper side binds", -0.7, 0.3, [-0.2, -0.05, 0.1])]


@pytest.mark.parametrize("what,lo,hi,u_hat", ASYMMETRIC, ids=[a[0] for a in ASYMMETRIC])
@pytest.mark.parametrize("holds", [True, False], ids=["last_float_that_holds", "first_float_that_fails"])
def test_exact_input_decision_on_an_asymmetric_U(what, lo, hi, u_hat, holds):
    """At the boundary ε of (Cd.3), one float apart: the float margins (≈ 1e-17) decide nothing and
    pass the pre-filter, and the exact decision is the sign of the rational margin."""
    game, red, kw = tiny_case(lo, hi, u_hat)
    eps = boundary_epsilons(lo, hi, u_hat)[0 if holds else 1]
    truth = exact_input_margin(lo, hi, u_hat, eps)
    assert (truth >= 0) == holds and abs(truth) < Fraction(1, 10 ** 15)
    # the other side holds by far: the decision is about the binding side only
    other = (Fraction(hi) - Fraction(max(u_hat))) if what == "lower side binds" else \
        (Fraction(min(u_hat)) - Fraction(lo))
    assert other - Fraction(eps) * abs(Fraction(TINY_K)) / Fraction(3, 2) > Fraction(1, 5)
    rel = Relation(M=[[TINY_M]], K=[[TINY_K]], L=None, epsilon=eps, delta=0.01, R_tilde=np.eye(1), source="tiny")
    ver = verify_relation(game, red, rel, **kw)
    m = ver["margins"]["input_constraints"]
    assert abs(m) < 1e-15 and not verify_module._fast_reject(m, 1.0)        # past the float pre-filter
    assert ver["decision"] == "exact"
    assert ver["exact"]["input_constraints"] == holds
    assert ver["valid"] == holds and ver["failed"] == ([] if holds else ["input_constraints"])
    # the rigorous lower bound of the margin is below the exact margin, and within arb's precision of it
    low = Fraction(ver["margin_lower"]["input_constraints"])
    assert low <= truth and truth - low < Fraction(1, 10 ** 30)


# ----------------------------------------------------------------------------- 3. the unbounded record at x̂0
def test_unbounded_record_at_x0_is_the_lower_iterate_and_brackets_longer_horizons(tmp_path):
    """``lower_at_x0`` is L_m(x̂0), the finite-horizon sound value after the m steps taken (computed here by
    the synthesis, not by the interval iteration), ``upper_at_x0`` ≥ L_k(x̂0) for every k (here m + 4)."""
    cfg = compose_experiment("benchmarks/patrol_robot_disturbance",
                             ["tracking=none", f"cache.dir={tmp_path}", "abstraction.eta=[0.5,0.5]",
                              "spec.max_horizon=8"])
    run, rec = resolve_horizon(cfg)
    m = rec["steps"]
    assert run.spec.horizon == m >= 1
    st = build_setup(run)
    assert st.spec.horizon == m and st.reduction.is_identity
    x0, x0_hat = initial_points(run.initial)
    at = initial_cells(x0, x0_hat, st.game, st.abstraction, st.reduction, st.relation, st.spec)
    eps, delta = label_epsilon(st.relation), st.relation.delta
    lower = float(synthesize(st.abstraction, st.spec, eps, delta).V[at.q0_bar, at.cell])
    longer = float(synthesize(st.abstraction, dataclasses.replace(st.spec, horizon=m + 4), eps, delta
                              ).V[at.q0_bar, at.cell])
    lo, up = rec["lower_at_x0"], rec["upper_at_x0"]
    assert rec["gap_at_x0"] > 1e-3                     # the interval is not a point: its ends differ
    assert lo == pytest.approx(lower, abs=1e-12)
    assert lo <= longer + 1e-12 and longer <= up + 1e-12 and lower <= longer + 1e-12
    assert rec["gap_at_x0"] == pytest.approx(up - lo, abs=1e-15) and rec["gap_at_x0"] <= rec["gap_max"]


# ----------------------------------------------------------------------------- 4. a cached repair is re-verified
def test_a_cached_repair_that_no_longer_verifies_is_not_used(tmp_path, monkeypatch):
    """The repair of a published relation is cached on disk and a hit is verified again before use: a
    repaired entry that no longer verifies (as one written by an older verifier would be: here its ε
    lowered to 0.2, its stored verdict still saying valid) is repaired again, never used."""
    cfg = compose_experiment("quadrotor_psi3", ["tracking=none", f"cache.dir={tmp_path}"])
    monkeypatch.setattr(stages, "_VERIFIED", {})           # the in-memory memo would answer before the disk
    first = build_setup(cfg)
    assert first.repair["repaired"] and first.verified
    kw = relation_verify_kwargs(cfg["relation"], first.abstraction)
    real, hits = stages.cached, []

    def stale(stage, key, compute, cfg=None, *, kind):
        value, hit = real(stage, key, compute, cfg, kind=kind)
        if stage == "repair" and hit:
            hits.append(value)
            value = dataclasses.replace(value, epsilon=0.2)
        return value, hit

    monkeypatch.setattr(stages, "cached", stale)
    monkeypatch.setattr(stages, "_VERIFIED", {})
    second = build_setup(cfg)
    assert len(hits) == 1                                   # the disk entry of the first run was hit
    stored = hits[0]
    assert stored.epsilon == first.relation.epsilon and stored.verification["valid"]
    assert not verify_relation(first.game, first.reduction, dataclasses.replace(stored, epsilon=0.2), **kw)["valid"]
    assert second.verified and second.relation.epsilon == first.relation.epsilon
    np.testing.assert_array_equal(second.relation.M, first.relation.M)
    again = verify_relation(second.game, second.reduction, dataclasses.replace(second.relation, verification=None),
                            **kw)
    assert again["valid"] and second.relation.verification["valid"]
    assert second.repair["repaired"] and second.repair["epsilon"] == first.repair["epsilon"]


def test_a_cached_repair_is_verified_on_the_hit(tmp_path, monkeypatch):
    """An intact hit: the verifier runs on the cached relation itself (its stored verdict is not
    trusted), and nothing else is verified (no repair scan)."""
    import repro.relation as relation_pkg

    cfg = compose_experiment("quadrotor_psi3", ["tracking=none", f"cache.dir={tmp_path}"])
    monkeypatch.setattr(stages, "_VERIFIED", {})
    first = build_setup(cfg)
    real, hits, checked = stages.cached, [], []

    def recording(stage, key, compute, cfg=None, *, kind):
        value, hit = real(stage, key, compute, cfg, kind=kind)
        hits.append((stage, hit))
        return value, hit

    def counting(game, reduction, relation, **kw):
        checked.append((float(relation.epsilon), np.asarray(relation.M, float).tolist()))
        return verify_relation(game, reduction, relation, **kw)

    monkeypatch.setattr(stages, "cached", recording)
    monkeypatch.setattr(relation_pkg, "verify_relation", counting)
    monkeypatch.setattr(stages, "_VERIFIED", {})
    second = build_setup(cfg)
    assert ("repair", True) in hits
    assert checked and set(map(repr, checked)) == {repr((first.relation.epsilon,
                                                         np.asarray(first.relation.M, float).tolist()))}
    assert second.verified and second.relation.verification["valid"]
    assert second.relation.epsilon == first.relation.epsilon
