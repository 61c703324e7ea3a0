"""The independent verifier beyond the linear, symmetric quadrotor (issue 12).

The perturbation tests of test_relation.py use the quadrotor only: γ1 = γ2 = γ4 = 0, one
slope, symmetric U, Û′ and X̂ — a verifier with the wrong slopes, the wrong γ2 or one side
of the input check flipped passes them.  Here:

* the running example (nonlinear, reduced, δ = 10⁻³): every margin of the verifier against
  a value computed another way (Cholesky factors instead of generalized eigenvalues,
  explicit pairs and a sampled ellipsoid instead of the support function), and
  perturbations of L, K, ε and the slope bounds, each failing its own condition;
* an asymmetric input box for the quadrotor: the binding side of U is the one checked;
* γ3 on a two-dimensional cell.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2

from repro.core.models import Box, Game
from repro.core.reduction import reduce_game, reduced_noise
from repro.framework.build import relation_from_config
from repro.framework.testing import paper_case
from repro.relation import Relation, epsilon_grid, find_relation, gamma_terms, verify_relation

ABS_KEYS = ("eta", "u_prime_points", "w_hat_points", "x_hat_points", "M_tilde", "eps_tilde")
QUAD_PUBLISHED = dict(M=[[1.7699, 0.5494], [0.5494, 0.3920]], K=[[-0.4294, -0.2773]], L=None,
                      epsilon=0.2911, delta=0.0, kappa=None, R_tilde=[[1.0]],
                      u_prime={"lo": [-0.12], "hi": [0.12]}, source="paper_quadrotor")


def abs_kwargs(case):
    return {k: case[k] for k in ABS_KEYS}


def with_game(game: Game, **changes) -> Game:
    kw = dict(A=game.A, B=game.B, C=game.C, D=game.D, E=game.E, F=game.F, R=game.R, U=game.U, W=game.W,
              nonlinearity=game.nonlinearity, slope_bounds=game.slope_bounds, name=game.name)
    kw.update(changes)
    return Game(**kw)


def m_norm(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """‖v‖_M = ‖Lᵀ v‖ with M = L Lᵀ (columns of v)."""
    return np.linalg.norm(np.linalg.cholesky(M).T @ v, axis=0)


@pytest.fixture(scope="module")
def running():
    case = paper_case("running_example")
    rel = find_relation(case["game"], case["reduction"], delta=1e-3, eps_range=[0.01, 2.0], **abs_kwargs(case))
    return case, rel, case["reduction"].with_R_r(rel.R_r)


def verify(case, red, rel, game=None, **kw):
    return verify_relation(game or case["game"], red, rel, **abs_kwargs(case), **kw)


# ----------------------------------------------------------------------------- running example: values
def test_running_example_contraction_margins(running):
    """κ − κ_b for b ∈ {b_lo, 0, b_hi}, κ_b = λ_max(L⁻¹ A_bᵀ M A_b L⁻ᵀ), A_b = A + BK + b(BL + EF)."""
    case, rel, red = running
    g = case["game"]
    v = verify(case, red, rel)
    assert v["valid"]
    keys = {k for k in v["margins"] if k.startswith("contraction_b=")}
    assert keys == {"contraction_b=-1", "contraction_b=0", "contraction_b=1"}
    Lc = np.linalg.cholesky(rel.M)
    Li = np.linalg.inv(Lc)
    for b in (-1.0, 0.0, 1.0):
        Ab = g.A + g.B @ rel.K + b * (g.B @ rel.L + g.E @ g.F)
        kb = float(np.linalg.eigvalsh(Li @ Ab.T @ rel.M @ Ab @ Li.T)[-1])
        assert v["margins"][f"contraction_b={b:g}"] == pytest.approx(rel.kappa - kb, abs=1e-12)
    # the search returns the smallest point of its dyadic ε grid (relative spacing ≤ eps_tol = 1e-3)
    # at or above the smallest ε its (M, K, L) supports: the bracket the search guarantees
    assert v["epsilon_min"] <= rel.epsilon <= v["epsilon_min"] * (1 + 1e-3) * (1 + 1e-7)
    assert rel.epsilon in epsilon_grid(rel.epsilon, rel.epsilon, 1e-3)


@pytest.mark.parametrize("reading", ["sqrt", "literal"])
def test_running_example_gamma_terms(running, reading):
    """γ0 … γ4 of Definition 4.2 by Cholesky factors, for both chi-square readings of γ2."""
    case, rel, red = running
    g, P, M = case["game"], red.P, rel.M
    v = verify(case, red, rel, chi2_reading=reading)
    gam = v["gamma"]
    Mt = float(np.asarray(case["M_tilde"]).reshape(-1)[0])
    assert np.size(case["M_tilde"]) == 1 and g.p == 1
    # ε̃: the configured one, or (None) the covering radius of Ŵ in W: max_w min_ŵ ‖w − ŵ‖_M̃
    w = np.linspace(g.W.lo[0], g.W.hi[0], 200_001)
    cover = np.sqrt(Mt) * np.abs(w[:, None] - np.asarray(case["w_hat_points"])[:, 0][None, :]).min(axis=1).max()
    eps_t = cover if case["eps_tilde"] is None else float(case["eps_tilde"])
    assert v["eps_tilde"] == pytest.approx(eps_t, rel=1e-9) and eps_t > 0
    assert gam["gamma0"] == pytest.approx(eps_t / np.sqrt(Mt) * m_norm(g.D, M)[0], rel=1e-9)
    U1 = np.asarray(case["u_prime_points"], float)
    g1 = m_norm((g.B @ rel.R_tilde - P @ red.game_r.B) @ U1.T, M).max()
    assert gam["gamma1"] == pytest.approx(g1, rel=1e-9, abs=1e-14)
    q = chi2.ppf(1 - rel.delta, g.d)
    c = np.sqrt(q) if reading == "sqrt" else q
    Rres = g.R - P @ red.game_r.R
    g2 = c * np.linalg.svd(np.linalg.cholesky(M).T @ Rres, compute_uv=False)[0]
    assert g2 > 1e-4 and gam["gamma2"] == pytest.approx(g2, rel=1e-10)
    eta = np.asarray(case["eta"], float)
    corners = np.array(np.meshgrid(*[[-e / 2, e / 2] for e in eta], indexing="ij")).reshape(eta.size, -1)
    assert gam["gamma3"] == pytest.approx(m_norm(P @ corners, M).max(), rel=1e-12)
    W1 = np.asarray(case["w_hat_points"], float)
    assert gam["gamma4"] == pytest.approx(m_norm(g.B @ red.S @ W1.T, M).max(), rel=1e-12)
    assert gam["total"] == pytest.approx(sum(gam[f"gamma{i}"] for i in range(5)), rel=1e-14)


def sampled_input_margin(game, red, rel, x_hat, u_hat, n_dir: int = 400_000, seed: int = 0) -> float:
    """min over (x̂, û) pairs, b ∈ {b_lo, b_hi} and e on the ellipsoid eᵀMe = ε² of the slack of
    ν = (K + bL) e + Q x̂ + R̃ û + G φ(F P x̂) in U (both sides, every coordinate)."""
    s = game.s
    d = np.random.default_rng(seed).standard_normal((n_dir, s))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e = rel.epsilon * np.linalg.solve(np.linalg.cholesky(rel.M).T, d.T).T          # eᵀ M e = ε²
    X, Uh = np.asarray(x_hat, float), np.asarray(u_hat, float)
    centre = np.array([red.Q @ x + rel.R_tilde @ u + red.G @ game.phi(game.F @ red.P @ x)
                       for x in X for u in Uh])                                     # every pair
    L = np.zeros_like(rel.K) if rel.L is None else rel.L
    b_values = sorted(set(game.slope_bounds)) if rel.L is not None else [0.0]
    spread = np.concatenate([e @ (rel.K + b * L).T for b in b_values])             # (n, m)
    up = game.U.hi - centre.max(axis=0) - spread.max(axis=0)
    down = centre.min(axis=0) + spread.min(axis=0) - game.U.lo
    return float(min(up.min(), down.min()))


def test_running_example_input_margin_against_sampling(running):
    case, rel, red = running
    v = verify(case, red, rel)
    sampled = sampled_input_margin(case["game"], red, rel, case["x_hat_points"], case["u_prime_points"])
    m = v["margins"]["input_constraints"]
    assert sampled >= m - 1e-12 and sampled == pytest.approx(m, abs=2e-5)


# ----------------------------------------------------------------------------- running example: perturbations
def test_running_example_perturbations_fail_their_condition(running):
    case, rel, red = running
    base = verify(case, red, rel)["margins"]
    v = verify(case, red, replace(rel, epsilon=rel.epsilon * 0.999))       # ε below γ̃/(1 − √κ)
    assert "sqrt_kappa_le_1_minus_gamma_over_eps" in v["failed"] and "input_constraints" not in v["failed"]
    v = verify(case, red, replace(rel, epsilon=rel.epsilon * 1.5))         # ellipsoid too big for U
    assert "input_constraints" in v["failed"] and "sqrt_kappa_le_1_minus_gamma_over_eps" not in v["failed"]
    for f in (1.01, 0.99):                                                  # L enters A_b only for b ≠ 0
        v = verify(case, red, replace(rel, L=rel.L * f))
        assert {"contraction_b=-1", "contraction_b=1"} <= set(v["failed"]), f
        assert v["margins"]["contraction_b=0"] == pytest.approx(base["contraction_b=0"], abs=1e-14)
    v = verify(case, red, replace(rel, K=rel.K * 1.01))
    assert "contraction_b=0" in v["failed"]


@pytest.mark.parametrize("bounds,failing", [
    ((-1.3, 1.0), {"contraction_b=-1.3"}),
    ((-1.0, 1.3), {"contraction_b=1.3"}),
    ((-1.2, 1.2), {"contraction_b=-1.2", "contraction_b=1.2"}),
])
def test_running_example_slope_bounds(running, bounds, failing):
    """The verifier takes the slopes from the model: a wider slope bound fails at that slope."""
    case, rel, red = running
    game = with_game(case["game"], slope_bounds=bounds)
    v = verify(case, red, rel, game=game)
    keys = {k for k in v["margins"] if k.startswith("contraction_b=")}
    assert keys == {f"contraction_b={b:g}" for b in (*bounds, 0.0)}
    assert failing <= set(v["failed"]) and "contraction_b=0" not in v["failed"]
    assert "input_constraints" in v["failed"]            # b = 1.3 also widens ν beyond U
    m = v["margins"]["input_constraints"]
    sampled = sampled_input_margin(game, red, rel, case["x_hat_points"], case["u_prime_points"])
    assert sampled >= m - 1e-12 and sampled == pytest.approx(m, abs=2e-5)
    # bounds that do not contain sin's slopes [-1, 1] are not slope bounds at all (eq. (4.3))
    from repro.errors import ConfigError
    with pytest.raises(ConfigError) as err:
        with_game(case["game"], slope_bounds=(-0.5, 0.5))
    assert err.value.key == "model.slope_bounds"


# ----------------------------------------------------------------------------- asymmetric inputs
@pytest.mark.parametrize("lo,hi,eps_scale,fails", [
    (-0.2, 0.3, 1.0, True),     # the lower side binds and fails, the upper holds
    (-0.3, 0.2, 1.0, True),     # the mirror image: the upper side fails
    (-0.2, 0.3, 0.5, False),    # both hold; the margin is the lower side's
    (-0.3, 0.2, 0.5, False),
])
def test_asymmetric_input_box(lo, hi, eps_scale, fails):
    quad = paper_case("quadrotor")
    rel = relation_from_config(QUAD_PUBLISHED)
    rel = replace(rel, epsilon=rel.epsilon * eps_scale)
    game = with_game(quad["game"], U=Box([lo], [hi]))
    v = verify_relation(game, quad["reduction"], rel, **abs_kwargs(quad))
    m = v["margins"]["input_constraints"]
    # by sampling: ν = K e + û (Q = G = 0, R̃ = 1) for e on the ellipse eᵀMe = ε² and every û ∈ Û′
    Lc = np.linalg.cholesky(rel.M)
    th = np.linspace(0, 2 * np.pi, 400_001)
    e = rel.epsilon * np.linalg.solve(Lc.T, np.stack([np.cos(th), np.sin(th)])).T
    u = (e @ rel.K.T)[:, 0][:, None] + np.asarray(quad["u_prime_points"])[:, 0][None, :]
    sampled = min(hi - u.max(), u.min() - lo)
    assert sampled >= m - 1e-12 and sampled == pytest.approx(m, abs=1e-8)
    assert ("input_constraints" in v["failed"]) == fails
    assert (m < 0) == fails


# ----------------------------------------------------------------------------- γ3 on a 2-D cell
def test_gamma3_two_dimensional_cell():
    """γ3 = max over β ∈ [−η/2, η/2]² of ‖P β‖_M (a 3-D game reduced to 2-D), on a grid of β."""
    rng = np.random.default_rng(4)
    s = 3
    game = Game(A=0.5 * rng.normal(size=(s, s)), B=rng.normal(size=(s, s)) + 2 * np.eye(s),
                C=rng.normal(size=(1, s)), D=rng.normal(size=(s, 1)), E=np.zeros((s, 1)), F=np.zeros((1, s)),
                R=rng.normal(size=(s, 2)), U=Box(-np.ones(s), np.ones(s)), W=Box([-1.0], [1.0]))
    P = rng.normal(size=(s, 2))
    red = reduce_game(game, P, U_r=Box([-1.0, -1.0], [1.0, 1.0]), W_r=Box([-1.0], [1.0]))
    X = rng.normal(size=(s, s))
    M = X @ X.T + 0.2 * np.eye(s)
    red = red.with_R_r(reduced_noise(P, M, game.R))
    eta = [0.3, 0.12]
    b1, b2 = np.meshgrid(np.linspace(-0.15, 0.15, 301), np.linspace(-0.06, 0.06, 121), indexing="ij")
    beta = np.stack([b1.ravel(), b2.ravel()])
    brute = m_norm(P @ beta, M).max()
    kw = dict(eta=eta, u_prime_points=np.zeros((1, 2)), w_hat_points=[[0.0]], M_tilde=1.0, eps_tilde=0.05)
    g = gamma_terms(game, red, M, R_tilde=np.eye(s)[:, :2], delta=0.01, **kw)
    assert g["gamma3"] == pytest.approx(brute, rel=1e-12)
    # not a 1-D cell in disguise: both sides of the cell matter
    assert brute > m_norm(P @ np.array([[0.15], [0.0]]), M)[0] + 1e-3
    assert brute > m_norm(P @ np.array([[0.0], [0.06]]), M)[0] + 1e-3
    rel = Relation(M=M, K=np.zeros((s, s)), L=None, epsilon=1.0, delta=0.01, R_tilde=np.eye(s)[:, :2])
    v = verify_relation(game, red, rel, x_hat_points=np.zeros((1, 2)), **kw)
    assert v["gamma"]["gamma3"] == pytest.approx(brute, rel=1e-12)


# ----------------------------------------------------------------------------- the pairs' extremes
def _table_extremes(a, b):
    table = a[:, None, :] + b[None, :, :]                       # every pair (i, k), per column
    return table.min(axis=(0, 1)), table.max(axis=(0, 1))


@pytest.mark.parametrize("seed", range(20))
def test_pair_sum_extremes_are_the_tables_floats(seed):
    """fl(min a + min b) and fl(max a + max b) are, bit for bit, the extremes of the table of every
    float sum (rounding is monotone): on values of mixed signs and magnitudes, repeats and
    subnormals, where a sum rounds."""
    from repro.relation.verify import pair_sum_extremes

    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 4))
    pool = np.concatenate([rng.standard_normal(8) * 10.0 ** rng.integers(-20, 20, 8),
                           [1.0, 1e16, -1e16, 3e-310, -5e-324, 0.1, 0.2, 0.3]])
    a = rng.choice(pool, size=(int(rng.integers(1, 40)), m))
    b = rng.choice(pool, size=(int(rng.integers(1, 15)), m))
    got = pair_sum_extremes(a, b)
    lo, hi = _table_extremes(a, b)
    if got is None:                                             # only where the argument does not reach
        assert np.any(lo == 0) or np.any(hi == 0)
        return
    assert got[0].tobytes() == lo.tobytes() and got[1].tobytes() == hi.tobytes()


@pytest.mark.parametrize("a,b", [
    (np.array([[np.inf], [1.0]]), np.array([[-np.inf], [0.0]])),      # inf − inf: NaN in the table
    (np.array([[np.nan], [1.0]]), np.array([[1.0]])),
    (np.array([[-1.0], [2.0]]), np.array([[1.0], [3.0]])),            # min sum 0: +0 or −0 in the table
    (np.array([[1e308], [1.0]]), np.array([[1e308]])),                 # overflow
    (np.zeros((0, 1)), np.array([[1.0]])),
])
def test_pair_sum_extremes_defer_where_the_argument_does_not_reach(a, b):
    from repro.relation.verify import pair_sum_extremes

    assert pair_sum_extremes(a, b) is None


@pytest.mark.parametrize("name", ["running_example", "quadrotor"])
def test_input_margin_from_extremes_is_the_tables(monkeypatch, name):
    """The verifier's input margin and verdict are the same floats with the shortcut and with every
    pair summed."""
    from repro.relation import verify as V

    case = paper_case(name)
    rel = find_relation(case["game"], case["reduction"], delta=1e-3, eps_range=[0.01, 2.0], **abs_kwargs(case)) \
        if name == "running_example" else relation_from_config(QUAD_PUBLISHED)
    red = case["reduction"].with_R_r(rel.R_r) if rel.R_r is not None else case["reduction"]
    runs = []
    for shortcut in (True, False):
        if not shortcut:
            monkeypatch.setattr(V, "pair_sum_extremes", lambda a, b: None)
        for scale in (1.0, 0.5, 1.5):
            v = verify_relation(case["game"], red, replace(rel, epsilon=rel.epsilon * scale), **abs_kwargs(case))
            runs.append((shortcut, scale, np.float64(v["margins"]["input_constraints"]).tobytes(),
                         v["valid"], tuple(v["failed"])))
    assert [r[1:] for r in runs[:3]] == [r[1:] for r in runs[3:]]
