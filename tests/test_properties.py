"""Property tests of the Bellman operators on tiny random games (issue 7).

Every example is a random 1-D or 2-D game (random coefficients, diagonal
noise, optional sin nonlinearity) on a grid of at most ~40 cells, with a
random reach-avoid / stay / two-visit specification, so each example costs
milliseconds.  What is checked:

* ``test_values_are_probabilities``: V_H and V_H(φ) are finite and in [0, 1].
* ``test_expect_is_monotone``: the transition operator Σ_x̂' V(x̂') T̂(x̂'|·) is
  monotone in (V, V(φ)) and maps 1 to 1.
* ``test_expect_matches_reference``: it equals the from-scratch kernel of
  ``reference.py`` applied to V, on coarse grids and on fine grids with small noise
  (bands much narrower than the axes).
* ``test_saddle_is_monotone``: the Stackelberg saddle max_û min_ŵ (and
  min_û max_ŵ) is monotone in its table.  With the previous property this is
  the monotonicity of one operator step in V.
* ``test_values_grow_with_horizon``: a consequence of monotonicity (V_1 ≥ V_0 = 1_F
  and F absorbing), checked end to end through ``synthesize``: V_{H+1} ≥ V_H.
* ``test_larger_eps_delta_never_helps``: ε ≤ ε', δ ≤ δ' ⇒ satisfaction
  values do not rise and violation values do not fall.
* ``test_adversary_never_helps_player_one``: Ŵ ⊂ Ŵ' ⇒ satisfaction ≤ and
  violation ≥; dually Û′ ⊂ Û″ ⇒ satisfaction ≥ and violation ≤.
* ``test_dominates_haesaert`` (Lemma 5.5 for random Markov policies, and
  Corollary 5.6 for the optimal ones): V^ρ_H(x̂, q̄) ≥ S^ρ(x̂).
* ``test_grid_refinement_converges``: see its docstring for what "expected" means.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reference import ref_kernel_of
from repro.baselines import haesaert
from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.synthesis import _saddle, synthesize
from repro.spec.automata import Spec

TOL = 1e-12
SETTINGS = dict(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------------------- random systems
def make_game(seed: int, s: int, nonlinear: bool, noise: float = 1.0) -> Game:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(s, s)) * 0.5
    return Game(A=A, B=rng.normal(size=(s, 1)) * 0.5, C=np.eye(1, s), D=rng.normal(size=(s, 1)) * 0.4,
                E=rng.normal(size=s) * 0.3 if nonlinear else np.zeros(s),
                F=rng.normal(size=s) * 0.5 if nonlinear else np.zeros(s),
                R=np.diag(rng.uniform(0.1, 0.4, size=s)) * noise, U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]),
                nonlinearity="sin" if nonlinear else "zero", name=f"random{s}")


def make_abstraction(game: Game, n_u: int = 3, n_w: int = 3, w_hat: np.ndarray | None = None,
                     u_hat: np.ndarray | None = None, fine: bool = False) -> Abstraction:
    s = game.s
    eta = ({1: [0.02], 2: [0.1, 0.125]} if fine     # 100 cells, or 20 × 16 cells
           else {1: [0.2], 2: [0.4, 0.5]})[s]        # 10 cells, or 5 × 4 cells
    grid = UniformGrid(Box(-np.ones(s), np.ones(s)), eta)
    if u_hat is None:
        u_hat = input_points(Box([-1.0], [1.0]), 2.0 / n_u, "u")
    if w_hat is None:
        w_hat = input_points(Box([-0.5], [0.5]), 1.0 / n_w, "w")
    return Abstraction(game, grid, u_hat, w_hat)


def make_spec(kind: str, horizon: int, problem: str) -> Spec:
    if kind == "reach":
        return Spec.from_config(dict(
            name="reach", problem=problem, horizon=horizon, states=["q0", "q1", "q2"],
            initial="q0", accepting=["q1"],
            labels={"p1": ["[-0.6, -0.2)", "(0.2, 0.6]"], "p2": "[-0.2, 0.2]", "p3": "else"},
            sink_letter="p3", transitions={"q0": {"p1": "q0", "p2": "q1", "p3": "q2"}, "q1": "q1", "q2": "q2"}))
    if kind == "stay":
        return Spec.from_config(dict(
            name="stay", problem=problem, horizon=horizon, states=["q0", "q1"], initial="q0",
            accepting=["q1"], labels={"p1": "[-0.6, 0.6]", "p2": "else"}, sink_letter="p2",
            transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"}))
    return Spec.from_config(dict(
        name="twice", problem=problem, horizon=horizon, states=["a", "b", "acc", "trap"],
        initial="a", accepting=["acc"],
        labels={"in": "[-0.3, 0.3]", "mid": ["[-0.8, -0.3)", "(0.3, 0.8]"], "out": "else"},
        sink_letter="out",
        transitions={"a": {"in": "b", "mid": "a", "out": "trap"}, "b": {"in": "acc", "mid": "a", "out": "trap"},
                     "acc": "acc", "trap": "trap"}))


systems = st.tuples(st.integers(0, 2**31 - 1), st.sampled_from([1, 2]), st.booleans())
specs = st.tuples(st.sampled_from(["reach", "stay", "twice"]), st.integers(1, 5),
                  st.sampled_from(["satisfaction", "violation"]))
epsilons = st.floats(0.0, 0.3)
deltas = st.floats(0.0, 0.1)


def build(system, spec_args, **kw):
    seed, s, nonlinear = system
    return make_abstraction(make_game(seed, s, nonlinear), **kw), make_spec(*spec_args)


# ---------------------------------------------------------------------------- properties
@settings(**SETTINGS)
@given(systems, specs, epsilons, deltas)
def test_values_are_probabilities(system, spec_args, eps, delta):
    ab, spec = build(system, spec_args)
    res = synthesize(ab, spec, eps, delta)
    for arr in (res.V, res.V_phi):
        assert np.all(np.isfinite(arr))
        assert np.all(arr >= 0.0) and np.all(arr <= 1.0)


@settings(**SETTINGS)
@given(systems, st.integers(0, 2**31 - 1))
def test_expect_is_monotone(system, seed):
    ab, _ = build(system, ("stay", 1, "violation"))
    rng = np.random.default_rng(seed)
    n = ab.grid.size
    V = rng.uniform(size=(3, n))
    V_phi = rng.uniform(size=3)
    bump = rng.uniform(size=(3, n)) * (rng.uniform(size=(3, n)) < 0.5)
    bump_phi = rng.uniform(size=3) * (rng.uniform(size=3) < 0.5)
    low, high = ab.expect(V, V_phi), ab.expect(V + bump, V_phi + bump_phi)
    assert np.all(high >= low - TOL)
    # the constant 1 (φ included) is preserved: rows are distributions
    np.testing.assert_allclose(ab.expect(np.ones((1, n)), np.ones(1)), 1.0, atol=1e-12, rtol=0)
    assert np.all((low >= -TOL) & (low <= 1 + TOL))


@settings(**SETTINGS)
@given(systems, st.booleans(), st.integers(0, 2**31 - 1))
def test_expect_matches_reference(system, fine, seed):
    """Σ V T̂ against the from-scratch kernel (tests/reference.py), within the 1e-10 the fast
    path may drop in band tails.  ``fine``: grids of 100 or 20 × 16 cells with σ ∈ [0.005, 0.02],
    so that rows cover a few cells of long axes (partial bands)."""
    seed_g, s, nonlinear = system
    ab = make_abstraction(make_game(seed_g, s, nonlinear, noise=0.05 if fine else 1.0), fine=fine)
    rng = np.random.default_rng(seed)
    V = rng.uniform(size=(2, ab.grid.size))
    V_phi = rng.uniform(size=2)
    T = ref_kernel_of(ab)
    want = np.einsum("xuwj,bj->bxuw", T, np.concatenate([V, V_phi[:, None]], axis=1))
    np.testing.assert_allclose(ab.expect(V, V_phi), want, atol=1e-10, rtol=0)


@settings(**SETTINGS)
@given(st.integers(0, 2**31 - 1), st.booleans(), st.floats(0.0, 0.2))
def test_saddle_is_monotone(seed, maximise, delta):
    rng = np.random.default_rng(seed)
    L, n_x, n_u, n_w = 2, 7, int(rng.integers(1, 5)), int(rng.integers(1, 5))
    E = rng.uniform(size=(L, n_x, n_u, n_w))
    E2 = E + rng.uniform(size=E.shape) * (rng.uniform(size=E.shape) < 0.3)
    outs = []
    for table in (E, E2):
        V = np.empty((L, n_x))
        u = np.empty((L, n_x), dtype=np.int64)
        w = np.empty((L, n_x, n_u), dtype=np.int64)
        _saddle(table, 0.0, 1.0 - delta, 0.0 if maximise else delta, maximise, False,
                np.zeros((0, 0), dtype=np.int64), V, u, w)
        outs.append(V)
        ref = (table.min(axis=3).max(axis=2) if maximise else table.max(axis=3).min(axis=2))
        want = np.clip((1 - delta) * ref + (0.0 if maximise else delta), 0.0, 1.0)   # the step clips
        np.testing.assert_allclose(V, want, atol=1e-15)
    assert np.all(outs[1] >= outs[0] - TOL)


@settings(**SETTINGS)
@given(systems, specs, epsilons, deltas)
def test_values_grow_with_horizon(system, spec_args, eps, delta):
    kind, H, problem = spec_args
    ab, spec = build(system, spec_args)
    longer = make_spec(kind, H + 1, problem)
    a, b = synthesize(ab, spec, eps, delta), synthesize(ab, longer, eps, delta)
    assert np.all(b.V >= a.V - TOL) and np.all(b.V_phi >= a.V_phi - TOL)


@settings(**SETTINGS)
@given(systems, specs, epsilons, epsilons, deltas, deltas)
def test_larger_eps_delta_never_helps(system, spec_args, e1, e2, d1, d2):
    ab, spec = build(system, spec_args)
    (e1, e2), (d1, d2) = sorted((e1, e2)), sorted((d1, d2))
    small, large = synthesize(ab, spec, e1, d1), synthesize(ab, spec, e2, d2)
    eps_only = synthesize(ab, spec, e2, d1)
    if spec.problem == "satisfaction":   # a robust-satisfaction guarantee never rises
        assert np.all(large.V <= eps_only.V + TOL) and np.all(eps_only.V <= small.V + TOL)
        assert np.all(large.V_phi <= small.V_phi + TOL)
    else:                                # a violation bound never falls
        assert np.all(large.V >= eps_only.V - TOL) and np.all(eps_only.V >= small.V - TOL)
        assert np.all(large.V_phi >= small.V_phi - TOL)


@settings(**SETTINGS)
@given(systems, specs, epsilons, deltas, st.integers(0, 2**31 - 1))
def test_adversary_never_helps_player_one(system, spec_args, eps, delta, seed):
    rng = np.random.default_rng(seed)
    w_all = input_points(Box([-0.5], [0.5]), 0.25, "w")          # 4 points
    w_sub = w_all[np.sort(rng.choice(4, size=int(rng.integers(1, 4)), replace=False))]
    u_all = input_points(Box([-1.0], [1.0]), 0.5, "u")           # 4 points
    u_sub = u_all[np.sort(rng.choice(4, size=int(rng.integers(1, 4)), replace=False))]
    seed_g, s, nonlinear = system
    game = make_game(seed_g, s, nonlinear)
    spec = make_spec(*spec_args)
    V = {(iu, iw): synthesize(make_abstraction(game, u_hat=u, w_hat=w), spec, eps, delta).V
         for iu, u in (("sub", u_sub), ("all", u_all)) for iw, w in (("sub", w_sub), ("all", w_all))}
    sign = 1.0 if spec.problem == "satisfaction" else -1.0       # +: larger is better for Player I
    # more adversary inputs: Player I is never better off
    assert np.all(sign * (V["all", "all"] - V["all", "sub"]) <= TOL)
    assert np.all(sign * (V["sub", "all"] - V["sub", "sub"]) <= TOL)
    # more inputs for Player I: never worse off
    assert np.all(sign * (V["all", "sub"] - V["sub", "sub"]) >= -TOL)
    assert np.all(sign * (V["all", "all"] - V["sub", "all"]) >= -TOL)


def _ours_for_policy(ab: Abstraction, spec: Spec, eps: float, delta: float, policy: np.ndarray):
    """Our satisfaction operator (5.9)-(5.11) evaluated for a fixed Markov policy, Ŵ = {0}."""
    dfa = spec.dfa
    acc = dfa.accepting_mask()
    nbh = spec.neighbourhood(ab.game.output(ab.centers), eps)
    phi_next = dfa.delta[:, spec.sink_letter]
    V = np.repeat(acc[:, None].astype(float), ab.grid.size, axis=1)
    V_phi = acc.astype(float)
    H = policy.shape[0]
    for n in range(H):
        V_eff = np.where(nbh, V.T[:, None, :], np.inf).min(axis=2).T
        E = ab.expect(V_eff, V_phi[phi_next])[..., 0]             # (q, x, u)
        chosen = np.take_along_axis(E, policy[H - n - 1][..., None].astype(np.int64), axis=2)[..., 0]
        V_new = np.where(acc[:, None], 1.0, (1 - delta) * chosen)
        V_phi = np.where(acc, 1.0, (1 - delta) * V_phi[phi_next])
        V = V_new
    return V


@settings(**SETTINGS)
@given(systems, st.sampled_from(["reach", "twice"]), st.integers(1, 5), epsilons, deltas,
       st.integers(0, 2**31 - 1))
def test_dominates_haesaert(system, kind, H, eps, delta, seed):
    """Lemma 5.5 (a random Markov policy ρ) and Corollary 5.6 (the optimal ones), Ŵ = {0}.

    Compared at every cell x̂ (x0 = x̂, so q̄0 = τ(q0, L(ĥ(x̂)))) and, more
    strongly, for every DFA state q taken as the start: min_{q'∈Q'_ε(x̂,q)} V_H(x̂, q')
    ≥ S(x̂) with S of eq. (43) started in q.
    """
    seed_g, s, nonlinear = system
    ab = make_abstraction(make_game(seed_g, s, nonlinear), w_hat=np.zeros((1, 1)))
    spec = make_spec(kind, H, "satisfaction")
    nq, n_x, n_u = spec.dfa.n_states, ab.grid.size, ab.u_hat.shape[0]
    nbh = spec.neighbourhood(ab.game.output(ab.centers), eps)
    letters = spec.labelling.label(ab.game.output(ab.centers).reshape(-1))
    q0_bar = spec.dfa.delta[spec.dfa.initial, letters]
    cells = np.arange(n_x)

    def start_values(V):      # min over Q'_ε(x̂, q) of V_H(x̂, ·), shape (q, x)
        return np.where(nbh, V.T[:, None, :], np.inf).min(axis=2).T

    policy = np.random.default_rng(seed).integers(0, n_u, size=(H, nq, n_x))
    ours = _ours_for_policy(ab, spec, eps, delta, policy)
    base = haesaert.haesaert_operator(ab, spec, eps, delta, policy=policy)
    assert np.all(ours[q0_bar, cells] >= base.S - TOL)                    # Lemma 5.5
    assert np.all(start_values(ours) >= base.S_all - TOL)
    opt = synthesize(ab, spec, eps, delta, operator="paper")
    base_opt = haesaert.haesaert_operator(ab, spec, eps, delta)
    assert np.all(opt.V[q0_bar, cells] >= base_opt.S - TOL)              # Corollary 5.6
    assert np.all(start_values(opt.V) >= base_opt.S_all - TOL)
    # our evaluation of a policy is never above our optimum (sanity of the evaluator)
    assert np.all(ours <= opt.V + TOL)
    # the engine's policy evaluation (synthesize(policy=…)) is this plain evaluation
    np.testing.assert_allclose(synthesize(ab, spec, eps, delta, operator="paper", policy=policy).V, ours,
                               atol=1e-12, rtol=0)


def _linear_1d(a: float, b: float, sigma: float, n: int, u_hat: np.ndarray) -> Abstraction:
    game = Game(A=[[a]], B=[[b]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[[0.0]], R=[[sigma]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]), name="linear1d")
    return Abstraction(game, UniformGrid(Box([-1.0], [1.0]), [2.0 / n]), u_hat, np.zeros((1, 1)))


@settings(max_examples=10, deadline=None)
@given(st.floats(-1.1, 1.1), st.floats(0.0, 0.6), st.floats(0.15, 0.5), st.integers(2, 5),
       st.sampled_from(["stay", "reach"]))
def test_grid_refinement_converges(a, b, sigma, H, kind):
    """Refining the grid of a linear 1-D system: P_f converges to the fine-grid value.

    What "expected" means.  No monotone statement holds in general: a coarse
    grid replaces each state by its cell centre, which can be optimistic or
    pessimistic depending on where the value function bends, so V_η at a fixed
    point can move up or down under refinement (both are seen on random
    systems).  What does hold for this model (Gaussian kernel, labels whose
    boundaries are grid edges at every resolution, ε = δ = 0) is consistency:
    the abstract values converge to those of the continuous-state problem as
    η → 0.  Refining by a factor of 3 keeps every coarse centre a centre, so
    values are compared at the same points: the error against a fine-grid
    reference (η/81) at least halves from the coarse grid to the 9× refined one
    (it is about O(η²) on these systems: ~10× smaller), and the refined grid is
    within 0.01 of the reference.
    """
    spec = make_spec(kind, H, "satisfaction" if kind == "reach" else "violation")
    # label boundaries ±0.2, ±0.6 are edges of the grids with n = 10·3^k cells
    u_hat = input_points(Box([-1.0], [1.0]), 0.5, "u")
    coarse_centres = UniformGrid(Box([-1.0], [1.0]), [0.2]).centers()
    values = {}
    for n in (10, 90, 810):
        ab = _linear_1d(a, b, sigma, n, u_hat)
        V = synthesize(ab, spec, 0.0, 0.0).V
        q0_bar = spec.dfa.delta[spec.dfa.initial, spec.labelling.label(coarse_centres.ravel())]
        values[n] = V[q0_bar, ab.grid.locate(coarse_centres)]
    err_coarse = np.abs(values[10] - values[810]).max()
    err_fine = np.abs(values[90] - values[810]).max()
    assert err_fine <= 0.5 * err_coarse + 1e-9
    assert err_fine <= 0.01


def test_ci_profile_is_derandomised():
    """CI runs hypothesis with examples derived from each test (tests/conftest.py)."""
    import os
    ci = settings.get_profile("ci")
    assert ci.derandomize and ci.database is None
    if os.environ.get("CI"):
        assert settings.default.derandomize
