"""Tests of the (ε,δ)-approximate probabilistic relation (repro.relation)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from repro.core.models import Box, Game
from repro.core.reduction import identity_reduction, reduce_game, reduced_noise
from repro.errors import RelationError
from repro.framework.build import relation_from_config
from repro.framework.testing import paper_case
from repro.relation import (
    CHI2_READINGS,
    SDP_STATUSES,
    RelationSDP,
    check_stabilisable,
    chi2_radius,
    constraint_polytope,
    epsilon_grid,
    find_relation,
    gamma_terms,
    input_constraint_alphas,
    remove_redundant,
    verify_relation,
)

CONF = Path(__file__).resolve().parents[1] / "src" / "repro" / "conf"
ABS_KEYS = ("eta", "u_prime_points", "w_hat_points", "x_hat_points", "M_tilde", "eps_tilde")

QUAD_PUBLISHED = dict(M=[[1.7699, 0.5494], [0.5494, 0.3920]], K=[[-0.4294, -0.2773]], L=None,
                      epsilon=0.2911, delta=0.0, kappa=None, R_tilde=[[1.0]],
                      u_prime={"lo": [-0.12], "hi": [0.12]}, source="paper_quadrotor")


#: ε found by Algorithm 1 for the running example at δ = 10⁻³ with the locked solver
#: (requirements/lock.txt: Clarabel 0.11.1).  The search decides on fixed grids (its ε is a point
#: of ``epsilon_grid``), so with one solver release it is the same on every machine and thread
#: setting; another release returns other SDP solutions, which may move ε by up to
#: ALG1_SOLVER_TOLERANCE (measured: ≤ 0.4 % between Clarabel 0.10.0 and 0.11.1; README
#: "Reproducibility").  Pinning tighter than that would pin one solver release, not the method.
RUNNING_EPS = {"sqrt": 0.03656005859375, "literal": 0.04095458984375}
ALG1_SOLVER_TOLERANCE = 0.01


def assert_search_contract(rel, eps_tol=1e-3):
    """What Algorithm 1 guarantees: verified exactly, ε on its grid, within one grid step of what M supports."""
    assert rel.verification["valid"] and rel.verification["decision"] == "exact"
    assert rel.epsilon in epsilon_grid(rel.epsilon, rel.epsilon, eps_tol)
    need = rel.search["epsilon_needed"]
    assert need <= rel.epsilon < need * (1 + eps_tol)
    assert rel.verification["epsilon_min"] <= rel.epsilon


def abs_kwargs(case):
    return {k: case[k] for k in ABS_KEYS}


@pytest.fixture(scope="module")
def quad():
    return paper_case("quadrotor")


@pytest.fixture(scope="module")
def quad_relation(quad):
    return find_relation(quad["game"], quad["reduction"], delta=0.0, eps_range=quad["eps_range"],
                         u_prime=quad["u_prime"], **abs_kwargs(quad))


@pytest.fixture(scope="module")
def running():
    return paper_case("running_example")


@pytest.fixture(scope="module")
def comparison():
    return paper_case("comparison")


# ----------------------------------------------------------------------------- γ terms

def test_chi2_radius_readings():
    for d in (1, 2, 3):
        for delta in (1e-3, 0.1):
            c = chi2_radius(delta, d, "sqrt")
            assert chi2.cdf(c ** 2, d) == pytest.approx(1 - delta, abs=1e-12)   # P{‖ς‖ ≤ c} = 1 − δ
            assert chi2_radius(delta, d, "literal") == pytest.approx(c ** 2)
    assert chi2_radius(0.0, 2) == np.inf
    assert CHI2_READINGS == ("sqrt", "literal")


def _small_case(seed: int):
    rng = np.random.default_rng(seed)
    s = 2
    game = Game(A=0.5 * rng.normal(size=(s, s)), B=rng.normal(size=(s, 2)) + 2 * np.eye(s),
                C=rng.normal(size=(1, s)), D=rng.normal(size=(s, 2)), E=np.zeros((s, 1)), F=np.zeros((1, s)),
                R=rng.normal(size=(s, 2)), U=Box([-1, -1], [1, 1]), W=Box([-1, -1], [1, 1]))
    P = rng.normal(size=(s, 1))
    red = reduce_game(game, P, U_r=Box([-1.0], [1.0]), W_r=Box([-1, -1], [1, 1]))
    X = rng.normal(size=(s, s))
    M = X @ X.T + 0.2 * np.eye(s)
    red = red.with_R_r(reduced_noise(P, M, game.R))
    return rng, game, red, M


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gamma_terms_against_brute_force(seed):
    rng, game, red, M = _small_case(seed)
    Rt = rng.normal(size=(2, 1))
    Mt = np.array([[2.0, 0.3], [0.3, 1.0]])
    up = rng.uniform(-1, 1, size=(7, 1))
    wh = rng.uniform(-1, 1, size=(5, 2))
    eta = [0.3]
    g = gamma_terms(game, red, M, R_tilde=Rt, eta=eta, u_prime_points=up, w_hat_points=wh, M_tilde=Mt,
                    eps_tilde=0.05, delta=0.01, chi2_reading="sqrt")
    nM = lambda v: np.sqrt(np.einsum("...i,ij,...j->...", v, M, v))
    th = np.linspace(0, 2 * np.pi, 20001)
    circle = np.stack([np.cos(th), np.sin(th)], axis=1)
    # γ0: boundary of the M̃-ellipse of radius ε̃
    Lc = np.linalg.cholesky(Mt)
    wbar = 0.05 * np.linalg.solve(Lc.T, circle.T).T
    assert np.allclose(np.einsum("ij,jk,ik->i", wbar, Mt, wbar), 0.05 ** 2)
    b0 = nM(wbar @ game.D.T).max()
    assert b0 <= g["gamma0"] + 1e-12 and b0 == pytest.approx(g["gamma0"], rel=1e-6)
    assert g["gamma1"] == pytest.approx(max(nM((game.B @ Rt - red.P @ red.game_r.B) @ u) for u in up), rel=1e-12)
    c = np.sqrt(chi2.ppf(0.99, 2))
    b2 = nM(c * circle @ (game.R - red.P @ red.game_r.R).T).max()
    assert b2 <= g["gamma2"] + 1e-12 and b2 == pytest.approx(g["gamma2"], rel=1e-6)
    beta = np.linspace(-0.15, 0.15, 1001)[:, None]
    assert g["gamma3"] == pytest.approx(nM(beta @ red.P.T).max(), rel=1e-12)
    assert g["gamma4"] == pytest.approx(max(nM(game.B @ red.S @ w) for w in wh), rel=1e-12)
    assert g["total"] == pytest.approx(sum(g[f"gamma{i}"] for i in range(5)))


def test_gamma2_delta_zero():
    rng, game, red, M = _small_case(3)
    kw = dict(R_tilde=np.zeros((2, 1)), eta=[0.1], u_prime_points=[[0.0]], w_hat_points=[[0.0, 0.0]],
              M_tilde=1.0, eps_tilde=0.0, delta=0.0)
    assert gamma_terms(game, red, M, **kw)["gamma2"] == np.inf
    ident = identity_reduction(game)
    kw.update(R_tilde=np.eye(2), eta=[0.1, 0.1], u_prime_points=np.zeros((1, 2)))
    assert gamma_terms(game, ident, M, **kw)["gamma2"] == 0.0


# ----------------------------------------------------------------------------- input constraints

def test_constraint_polytope_quadrotor(quad):
    A, b = constraint_polytope(quad["game"], quad["reduction"], np.eye(1), quad["x_hat_points"],
                               quad["u_prime_points"])
    assert np.allclose(b, [0.13, 0.13])        # 0.25 − 0.12 (Q = G = 0)
    al = input_constraint_alphas(quad["game"], quad["reduction"], np.eye(1), quad["x_hat_points"],
                                 quad["u_prime_points"])
    assert np.allclose(np.sort(al.ravel()), [-1 / 0.13, 1 / 0.13])


def test_constraint_polytope_brute_force(running):
    from repro.core.reduction import default_R_tilde
    g, red = running["game"], running["reduction"]
    Rt = default_R_tilde(g.B, red.P, red.game_r.B)
    A, b = constraint_polytope(g, red, Rt, running["x_hat_points"], running["u_prime_points"])
    brute = np.full(A.shape[0], np.inf)
    for x in running["x_hat_points"]:
        for u in running["u_prime_points"]:
            off = red.Q @ x + Rt @ u + red.G @ np.sin(g.F @ red.P @ x)
            brute = np.minimum(brute, np.concatenate([g.U.hi, -g.U.lo]) - A @ off)
    assert np.allclose(b, brute, atol=1e-12)
    assert np.all(b > 0)


def test_infeasible_constraint_set_refused(quad):
    with pytest.raises(RelationError, match="infeasible"):
        input_constraint_alphas(quad["game"], quad["reduction"], np.eye(1), quad["x_hat_points"],
                                np.array([[-0.25], [0.25]]))


def test_remove_redundant():
    A = np.array([[1.0, 0], [0, 1], [-1, 0], [0, -1], [1, 1], [1, 0]])
    b = np.array([1.0, 1, 1, 1, 5, 2])
    A2, b2 = remove_redundant(A, b)
    assert A2.shape[0] == 4 and not any(np.allclose(r, [1, 1]) for r in A2)


# ----------------------------------------------------------------------------- SDP and search

def test_sdp_status_vocabulary(quad):
    al = input_constraint_alphas(quad["game"], quad["reduction"], np.eye(1), quad["x_hat_points"],
                                 quad["u_prime_points"])
    sdp = RelationSDP(quad["game"], al)
    # an uncontrollable mode 1.2 needs κ ≥ 1.44: κ = 0.9 is infeasible
    bad = Game(A=np.diag([1.2, 0.5]), B=np.array([[0.0], [1.0]]), C=np.array([[1.0, 0.0]]),
               D=np.zeros((2, 1)), E=np.zeros((2, 1)), F=np.zeros((1, 2)), R=0.1 * np.eye(2),
               U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    assert RelationSDP(bad, np.array([[1.0], [-1.0]])).solve(0.9, 0.2).status == "infeasible"
    assert RelationSDP(bad, np.array([[1.0], [-1.0]])).solve(0.9, 0.2).M is None
    ok = sdp.solve(0.9, 0.2)
    assert ok.status in ("optimal", "inaccurate") and ok.M.shape == (2, 2)
    scs = RelationSDP(quad["game"], al, solver="SCS").solve(0.9, 0.2)
    assert scs.status in SDP_STATUSES and scs.status in ("optimal", "inaccurate")
    assert np.allclose(scs.M, ok.M, rtol=1e-2, atol=1e-3)


def test_quadrotor_search(quad_relation):
    rel = quad_relation
    assert rel.verification["valid"] and min(v for k, v in rel.verification["margins"].items()) >= 0
    assert rel.epsilon <= 0.2911                             # no larger than the paper's
    assert_search_contract(rel)
    assert rel.epsilon == pytest.approx(0.2883, abs=2e-3)
    assert rel.L is None and rel.K.shape == (1, 2)
    assert rel.search["n_sdp"] > 0 and rel.search["wall_time_s"] > 0
    assert set(rel.summary()) == {"M", "K", "L", "epsilon", "delta", "kappa", "R_tilde", "source",
                                  "verification"}


def test_verifier_rejects_perturbations(quad, quad_relation):
    kw = abs_kwargs(quad)
    g, red, rel = quad["game"], quad["reduction"], quad_relation
    assert verify_relation(g, red, rel, **kw)["valid"]
    v = verify_relation(g, red, replace(rel, epsilon=rel.epsilon * 0.999), **kw)
    assert not v["valid"] and "sqrt_kappa_le_1_minus_gamma_over_eps" in v["failed"]
    v = verify_relation(g, red, replace(rel, M=rel.M * 0.999, epsilon=rel.epsilon), **kw)
    assert not v["valid"] and "M_succeq_CtC" in v["failed"]
    v = verify_relation(g, red, replace(rel, epsilon=rel.epsilon * 1.01), **kw)   # ellipsoid too big for U
    assert not v["valid"] and v["failed"] == ["input_constraints"]
    v = verify_relation(g, red, replace(rel, kappa=rel.kappa * 0.99), **kw)
    assert "contraction_b=0" in v["failed"]


def test_input_margin_against_sampling(quad, quad_relation):
    """The support-function margin of Cd.3 matches sampling the ellipsoid boundary."""
    rel = quad_relation
    Lc = np.linalg.cholesky(rel.M)
    th = np.linspace(0, 2 * np.pi, 200001)
    xbar = rel.epsilon * np.linalg.solve(Lc.T, np.stack([np.cos(th), np.sin(th)])).T
    u = (xbar @ rel.K.T)[:, 0][:, None] + quad["u_prime_points"][:, 0][None, :]   # Q = G = 0
    sampled = min(0.25 - u.max(), u.min() + 0.25)
    assert sampled >= rel.verification["margins"]["input_constraints"] - 1e-12
    assert sampled == pytest.approx(rel.verification["margins"]["input_constraints"], abs=1e-8)


def test_running_example_search(running):
    rel = find_relation(running["game"], running["reduction"], delta=1e-3, eps_range=[0.01, 2.0],
                        **abs_kwargs(running))
    assert rel.verification["valid"] and rel.epsilon <= 0.1509
    assert_search_contract(rel)
    # Pinned to what Algorithm 1 gives, to the tolerance across solver releases (above); the old
    # pin, 0.0386 ± 2e-3, predates the κ refinement and admitted a search 10 % worse.  The
    # verifier (below) is the independent check that the relation holds.
    assert rel.epsilon == pytest.approx(RUNNING_EPS["sqrt"], rel=ALG1_SOLVER_TOLERANCE)
    assert rel.L is not None and rel.L.shape == (3, 3) and rel.R_r.shape == (1, 1)
    red = running["reduction"].with_R_r(rel.R_r)
    assert verify_relation(running["game"], red, rel, **abs_kwargs(running))["valid"]
    # γ2 is infinite at δ = 0 with a reduction: refused
    with pytest.raises(RelationError, match="infinite"):
        find_relation(running["game"], running["reduction"], delta=0.0, eps_range=[0.01, 2.0],
                      **abs_kwargs(running))


def test_comparison_search(comparison):
    rel = find_relation(comparison["game"], comparison["reduction"], delta=0.1, eps_range=[0.05, 1.0],
                        **abs_kwargs(comparison))
    assert rel.verification["valid"] and rel.epsilon <= 0.2466 and rel.L is None
    assert_search_contract(rel)
    # γ3 ≥ (η/2)|CP| since M ⪰ CᵀC: the cell size alone forces ε > 0.0105
    assert rel.epsilon > 0.075 * 0.14
    assert rel.search["below_eps_min"]


def test_non_stabilisable_refused():
    game = Game(A=np.diag([1.2, 0.5]), B=np.array([[0.0], [1.0]]), C=np.array([[1.0, 0.0]]),
                D=np.zeros((2, 1)), E=np.zeros((2, 1)), F=np.zeros((1, 2)), R=0.1 * np.eye(2),
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    with pytest.raises(RelationError, match="stabilisable"):
        check_stabilisable(game)
    with pytest.raises(RelationError, match="stabilisable"):
        find_relation(game, identity_reduction(game), eta=[0.1, 0.1], u_prime_points=[[0.0]],
                      w_hat_points=[[0.0]], x_hat_points=[[0.0, 0.0]], delta=0.0, eps_range=[0.1, 1.0])
    # nonlinear: stable for b' = 0 but not for b' = b_hi
    game2 = Game(A=np.diag([0.5, 0.5]), B=np.array([[0.0], [1.0]]), C=np.array([[1.0, 0.0]]),
                 D=np.zeros((2, 1)), E=np.array([[1.0], [0.0]]), F=np.array([[1.0, 0.0]]), R=0.1 * np.eye(2),
                 U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]), nonlinearity="tanh")
    with pytest.raises(RelationError, match="b′ = 1"):
        check_stabilisable(game2)


# ----------------------------------------------------------------------------- published relations

def _published(name):
    if name == "quadrotor":
        return relation_from_config(QUAD_PUBLISHED)
    return paper_case(name)["relation"]


def test_relation_from_config_shapes():
    rel = _published("running_example")
    assert rel.M.shape == (3, 3) and rel.K.shape == (3, 3) and rel.L.shape == (3, 3)
    assert rel.R_tilde.shape == (3, 1) and rel.u_prime.hi[0] == 1.5 and rel.kappa is None
    q = _published("quadrotor")
    assert q.K.shape == (1, 2) and q.L is None and q.delta == 0.0


def test_published_quadrotor(quad):
    """As printed (4 digits) the relation misses M ⪰ CᵀC and (4.12) by rounding-level margins."""
    v = verify_relation(quad["game"], quad["reduction"], _published("quadrotor"), **abs_kwargs(quad))
    m = v["margins"]
    assert not v["valid"] and set(v["failed"]) == {"M_succeq_CtC", "sqrt_kappa_le_1_minus_gamma_over_eps"}
    assert m["M_succeq_CtC"] == pytest.approx(-3.4e-5, abs=1e-6)
    assert m["sqrt_kappa_le_1_minus_gamma_over_eps"] == pytest.approx(-1.6e-5, abs=2e-6)
    assert m["input_constraints"] == pytest.approx(5.27e-4, abs=1e-5)
    assert v["epsilon_min"] == pytest.approx(0.29117, abs=1e-5)      # > 0.2911 printed


@pytest.mark.parametrize("reading, eps_min, failed", [
    ("sqrt", 0.10025, {"M_succeq_CtC"}),
    ("literal", 0.15141, {"M_succeq_CtC", "sqrt_kappa_le_1_minus_gamma_over_eps"}),
])
def test_published_running_example(running, reading, eps_min, failed):
    rel = _published("running_example")
    red = running["reduction"].with_R_r(rel.R_r)
    v = verify_relation(running["game"], red, rel, chi2_reading=reading, **abs_kwargs(running))
    assert not v["valid"] and set(v["failed"]) == failed
    assert v["margins"]["M_succeq_CtC"] == pytest.approx(-1.0e-5, abs=1e-6)
    assert v["epsilon_min"] == pytest.approx(eps_min, abs=1e-5)          # literal reading ≈ printed 0.1509
    assert v["margins"]["input_constraints"] > 0


def test_published_comparison_not_positive_definite(comparison):
    rel = _published("comparison")
    red = comparison["reduction"].with_R_r(rel.R_r)
    v = verify_relation(comparison["game"], red, rel, **abs_kwargs(comparison))
    assert not v["valid"] and "M_positive_definite" in v["failed"]
    assert v["margins"]["M_positive_definite"] == pytest.approx(-5.8e-5, abs=2e-6)


# ----------------------------------------------------------------------------- homogeneity

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st


@settings(max_examples=20, deadline=None)
@given(st.floats(1.0, 50.0))
def test_verifier_scaling_invariance(quad, quad_relation, s):
    """(sM, √s ε) stays valid for s ≥ 1: γ̃ and the input bound scale with √s, M ⪰ CᵀC improves."""
    rel = replace(quad_relation, M=quad_relation.M * s, epsilon=quad_relation.epsilon * np.sqrt(s) * (1 + 1e-9))
    v = verify_relation(quad["game"], quad["reduction"], rel, **abs_kwargs(quad))
    assert v["margins"]["M_succeq_CtC"] >= 0
    assert v["margins"]["sqrt_kappa_le_1_minus_gamma_over_eps"] >= 0
    assert v["margins"]["input_constraints"] == pytest.approx(
        quad_relation.verification["margins"]["input_constraints"], abs=1e-7)


def test_running_example_literal_reading(running):
    """The literal radius c = χ⁻¹(1−δ) inflates γ2 by √χ⁻¹ ≈ 3.29 and gives a larger ε."""
    rel = find_relation(running["game"], running["reduction"], delta=1e-3, eps_range=[0.01, 2.0],
                        chi2_reading="literal", **abs_kwargs(running))
    assert rel.verification["valid"] and rel.verification["chi2_reading"] == "literal"
    assert_search_contract(rel)
    assert rel.epsilon == pytest.approx(RUNNING_EPS["literal"], rel=ALG1_SOLVER_TOLERANCE)   # pinned, as above
    assert RUNNING_EPS["sqrt"] < rel.epsilon < 0.1509        # larger than the sqrt reading's, below the paper's
    g = rel.search["gamma"]
    assert g["gamma2"] > 0 and np.isfinite(g["total"])
