"""The Haesaert–Soudjani operator (eqs. (41)–(43)) and Lemma 5.5 / Corollary 5.6.

* a plain-loop reference on the dense kernel agrees with the implementation to 1e-12;
* our robust-satisfaction operator dominates it at every abstract state:
  V̄_H ≥ max{1_F, V_H} (inequality (key) of the appendix) and
  min_{q'∈Q'_ε(x̂,q)} V̄_H(x̂, q') ≥ S_q(x̂), on the comparison system of Section 6.4
  and on random small systems, both for the optimal operators (Corollary 5.6) and
  for a fixed Markov policy (Lemma 5.5).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from repro.baselines import haesaert_operator
from repro.baselines.haesaert import effective_values
from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.synthesis import synthesize
from repro.framework.build import abstraction_from_config
from repro.framework.testing import paper_case, paper_config
from repro.spec.automata import Spec

CONF = Path(__file__).resolve().parents[1] / "src" / "repro" / "conf"


def load(group: str, name: str) -> dict:
    return yaml.safe_load((CONF / group / f"{name}.yaml").read_text())


# ----------------------------------------------------------------------------- systems
def reach_avoid(horizon: int) -> Spec:
    """Reach [-0.1, 0.1] while staying in [-0.6, 0.6] (ψ′ in miniature)."""
    return Spec.from_config(dict(
        name="reach", problem="satisfaction", horizon=horizon, states=["q0", "q1", "q2"],
        initial="q0", accepting=["q1"],
        labels={"p1": ["[-0.6, -0.1)", "(0.1, 0.6]"], "p2": "[-0.1, 0.1]", "p3": "else"},
        sink_letter="p3", transitions={"q0": {"p1": "q0", "p2": "q1", "p3": "q2"}, "q1": "q1", "q2": "q2"}))


def two_stage(horizon: int) -> Spec:
    """Visit the right band, then the left band, staying inside [-0.8, 0.8]: more DFA states."""
    return Spec.from_config(dict(
        name="two_stage", problem="satisfaction", horizon=horizon, states=["q0", "q1", "q2", "q3"],
        initial="q0", accepting=["q2"],
        labels={"a": "(0.2, 0.8]", "b": "[-0.8, -0.2)", "c": "[-0.2, 0.2]", "d": "else"},
        sink_letter="d",
        transitions={"q0": {"a": "q1", "b": "q0", "c": "q0", "d": "q3"},
                     "q1": {"a": "q1", "b": "q2", "c": "q1", "d": "q3"}, "q2": "q2", "q3": "q3"}))


def phi_to_accepting(horizon: int) -> Spec:
    """Leave [-0.6, 0.6] (φ's letter p3) to accept: φ is a DFA-labelled state in eqs. (41)–(43), failure in ours."""
    return Spec.from_config(dict(
        name="leave", problem="satisfaction", horizon=horizon, states=["q0", "q1"], initial="q0", accepting=["q1"],
        labels={"p1": ["[-0.6, -0.1)", "(0.1, 0.6]"], "p2": "[-0.1, 0.1]", "p3": "else"}, sink_letter="p3",
        transitions={"q0": {"p1": "q0", "p2": "q0", "p3": "q1"}, "q1": "q1"}))


def phi_to_live(horizon: int) -> Spec:
    """φ's letter toggles between two live states; reaching [-0.1, 0.1] accepts."""
    return Spec.from_config(dict(
        name="toggle", problem="satisfaction", horizon=horizon, states=["q0", "q1", "q2"], initial="q0",
        accepting=["q2"], labels={"p1": ["[-0.6, -0.1)", "(0.1, 0.6]"], "p2": "[-0.1, 0.1]", "p3": "else"},
        sink_letter="p3", transitions={"q0": {"p1": "q0", "p2": "q2", "p3": "q1"},
                                       "q1": {"p1": "q1", "p2": "q2", "p3": "q0"}, "q2": "q2"}))


def random_system(seed: int, s: int, n_w: int = 1) -> Abstraction:
    """A random linear system on a small grid of [-1, 1]^s, without adversary unless ``n_w`` > 1."""
    rng = np.random.default_rng(seed)
    game = Game(A=rng.normal(size=(s, s)) * 0.5, B=rng.normal(size=(s, 1)) * 0.6, C=np.eye(1, s),
                D=rng.normal(size=(s, 1)) * 0.2 if n_w > 1 else np.zeros((s, 1)), E=np.zeros(s), F=np.zeros(s),
                R=np.diag(rng.uniform(0.08, 0.3, size=s)), U=Box([-1.0], [1.0]),
                W=Box([-0.5], [0.5]) if n_w > 1 else Box([0.0], [0.0]), name=f"random{s}")
    etas = {1: [0.1], 2: [0.2, 0.25]}[s]
    grid = UniformGrid(Box(-np.ones(s), np.ones(s)), etas)
    w_hat = input_points(Box([-0.5], [0.5]), 1.0 / n_w, "w") if n_w > 1 else np.zeros((1, 1))
    return Abstraction(game, grid, input_points(Box([-1.0], [1.0]), 0.25, "u"), w_hat)


# ----------------------------------------------------------------------------- references
def neighbourhood_sets(ab: Abstraction, spec: Spec, eps: float) -> list[list[set]]:
    nbh = spec.neighbourhood(ab.game.output(ab.centers), eps)
    return [[set(np.flatnonzero(nbh[i, q]).tolist()) for q in range(spec.dfa.n_states)]
            for i in range(ab.grid.size)]


def haesaert_bruteforce(ab: Abstraction, spec: Spec, eps: float, delta: float, H: int,
                        policy: np.ndarray | None = None):
    """Eqs. (41)–(43) with plain loops on the dense kernel (one ŵ)."""
    T = ab.dense_kernel()[:, :, 0, :]          # (n_x, n_u, n_x + 1), last = φ
    n_x, n_u = T.shape[0], T.shape[1]
    dfa = spec.dfa
    nq = dfa.n_states
    F = set(np.flatnonzero(dfa.accepting_mask()).tolist())
    tau_bar = neighbourhood_sets(ab, spec, eps)
    phi_next = [int(dfa.delta[q, spec.sink_letter]) for q in range(nq)]
    one_F = [1.0 if q in F else 0.0 for q in range(nq)]
    V = [[0.0] * n_x for _ in range(nq)]
    Vphi = [0.0] * nq
    for n in range(H):
        t = H - n - 1
        Vn = [[0.0] * n_x for _ in range(nq)]
        Vphin = [0.0] * nq
        for q in range(nq):
            best = -np.inf
            for x in range(n_x):
                vals = []
                for u in range(n_u):
                    acc = 0.0
                    for xp in range(n_x):
                        m = min(max(one_F[qp], V[qp][xp]) for qp in tau_bar[xp][q])
                        acc += T[x, u, xp] * m
                    qp = phi_next[q]
                    acc += T[x, u, n_x] * max(one_F[qp], Vphi[qp])
                    vals.append(acc)
                best = vals[int(policy[t, q, x])] if policy is not None else max(vals)
                Vn[q][x] = min(1.0, max(0.0, best - delta))
            qp = phi_next[q]
            Vphin[q] = min(1.0, max(0.0, max(one_F[qp], Vphi[qp]) - delta))
        V, Vphi = Vn, Vphin
    S = [min(max(one_F[qp], V[qp][x]) for qp in tau_bar[x][dfa.initial]) for x in range(n_x)]
    return np.array(V), np.array(Vphi), np.array(S)


def haesaert_own_loop(ab: Abstraction, spec: Spec, eps: float, delta: float, H: int,
                      policy: np.ndarray | None = None):
    """The operator's own numpy loop before it became an instance of the protocol (commit 5670e6e),
    kept as the reference that the shared backward induction reproduces bit for bit."""
    dfa = spec.dfa
    nq, n_x = dfa.n_states, ab.grid.size
    nbh = spec.neighbourhood(ab.game.output(ab.centers), eps)
    accepting = dfa.accepting_mask()
    phi_next = np.asarray(dfa.delta[:, spec.sink_letter])
    V, V_phi = np.zeros((nq, n_x)), np.zeros(nq)
    pol = np.zeros((H, nq, n_x), dtype=np.int16)
    for n in range(H):
        t = H - n - 1
        V_eff, V_eff_phi = effective_values(V, V_phi, nbh, accepting, phi_next)
        E = ab.expect(V_eff, V_eff_phi).min(axis=3)
        u_idx = np.argmax(E, axis=2) if policy is None else np.asarray(policy[t], dtype=np.int64)
        best = np.take_along_axis(E, u_idx[..., None], axis=2)[..., 0]
        V, V_phi = np.clip(best - delta, 0.0, 1.0), np.clip(V_eff_phi - delta, 0.0, 1.0)
        pol[t] = u_idx
    S_all, _ = effective_values(V, V_phi, nbh, accepting, phi_next)
    return V, V_phi, S_all, pol


def ours_policy_bruteforce(ab: Abstraction, spec: Spec, eps: float, delta: float, H: int,
                           policy: np.ndarray):
    """Our operator (robust satisfaction, no adversary) evaluated for a fixed Markov policy."""
    T = ab.dense_kernel()[:, :, 0, :]
    n_x = T.shape[0]
    dfa = spec.dfa
    acc = dfa.accepting_mask()
    tau_bar = neighbourhood_sets(ab, spec, eps)
    phi_next = dfa.delta[:, spec.sink_letter]
    V = np.repeat(acc[:, None].astype(float), n_x, axis=1)
    Vphi = acc.astype(float)
    for n in range(H):
        t = H - n - 1
        Vn, Vphin = np.ones_like(V), np.ones_like(Vphi)
        for q in np.flatnonzero(~acc):
            low = np.array([min(V[qp, xp] for qp in tau_bar[xp][q]) for xp in range(n_x)])
            for x in range(n_x):
                row = T[x, policy[t, q, x]]
                Vn[q, x] = (1 - delta) * (row[:n_x] @ low + row[n_x] * Vphi[phi_next[q]])
            Vphin[q] = (1 - delta) * Vphi[phi_next[q]]
        V, Vphi = Vn, Vphin
    return V, Vphi


def start_values(V, V_phi, ab, spec, eps):
    """min_{q'∈Q'_ε(x̂,q)} V(x̂, q') for every (q, x̂): our value at the start, as S uses it."""
    nbh = spec.neighbourhood(ab.game.output(ab.centers), eps)
    out, _ = effective_values(V, V_phi, nbh, spec.dfa.accepting_mask(),
                              np.asarray(spec.dfa.delta[:, spec.sink_letter]))
    return out


def assert_dominates(V_ours, Vphi_ours, hs, ab, spec, eps, tol=1e-12):
    acc = spec.dfa.accepting_mask()
    assert np.all(V_ours >= np.maximum(hs.V, acc[:, None]) - tol)           # (key) of the appendix
    assert np.all(Vphi_ours >= np.maximum(hs.V_phi, acc) - tol)
    assert np.all(start_values(V_ours, Vphi_ours, ab, spec, eps) >= hs.S_all - tol)   # Lemma 5.5


# ----------------------------------------------------------------------------- tests
@pytest.mark.parametrize("spec_fn,eps,delta,H", [(reach_avoid, 0.05, 0.02, 5), (two_stage, 0.12, 0.05, 4)])
def test_matches_bruteforce(spec_fn, eps, delta, H):
    ab = random_system(3, 1)
    spec = spec_fn(H)
    hs = haesaert_operator(ab, spec, eps, delta)
    V, Vphi, S = haesaert_bruteforce(ab, spec, eps, delta, H)
    np.testing.assert_allclose(hs.V, V, atol=1e-12, rtol=0)
    np.testing.assert_allclose(hs.V_phi, Vphi, atol=1e-12, rtol=0)
    np.testing.assert_allclose(hs.S, S, atol=1e-12, rtol=0)
    assert hs.policy.shape == (H, spec.dfa.n_states, ab.grid.size)
    # the stored argmax policy, evaluated (eq. (41)), reproduces the optimal values (eq. (42))
    ev = haesaert_operator(ab, spec, eps, delta, policy=hs.policy)
    np.testing.assert_allclose(ev.V, hs.V, atol=1e-12, rtol=0)
    np.testing.assert_allclose(ev.S, hs.S, atol=1e-12, rtol=0)


@pytest.mark.parametrize("spec_fn", [reach_avoid, two_stage, phi_to_accepting, phi_to_live])
@pytest.mark.parametrize("seed,s,n_w", [(3, 1, 1), (11, 2, 2), (7, 1, 3)])
def test_the_protocol_instance_is_the_old_loop_bit_for_bit(spec_fn, seed, s, n_w):
    """haesaert_operator (HAESAERT through synthesize's backward induction) against its former own loop:
    V, V_φ, S, the policy, optimal and evaluated, with several ŵ and φ leading to a trap, F or live states."""
    ab, spec, H = random_system(seed, s, n_w), spec_fn(5), 5
    pol = np.random.default_rng(seed).integers(0, ab.u_hat.shape[0], size=(H, spec.dfa.n_states, ab.grid.size))
    for eps, delta in [(0.0, 0.0), (0.13, 0.07)]:
        for given in (None, pol):
            hs = haesaert_operator(ab, spec, eps, delta, policy=given)
            V, V_phi, S_all, p = haesaert_own_loop(ab, spec, eps, delta, H, given)
            for got, want in [(hs.V, V), (hs.V_phi, V_phi), (hs.S_all, S_all), (hs.policy, p)]:
                np.testing.assert_array_equal(got, want)


def test_phi_is_a_labelled_state_bruteforce():
    """Eqs. (41)–(43) by plain loops when φ's letter leads to F or to another live state."""
    ab = random_system(3, 1)
    for spec in (phi_to_accepting(4), phi_to_live(4)):
        hs = haesaert_operator(ab, spec, 0.05, 0.02)
        V, Vphi, S = haesaert_bruteforce(ab, spec, 0.05, 0.02, 4)
        np.testing.assert_allclose(hs.V, V, atol=1e-12, rtol=0)
        np.testing.assert_allclose(hs.V_phi, Vphi, atol=1e-12, rtol=0)
        np.testing.assert_allclose(hs.S, S, atol=1e-12, rtol=0)
    assert hs.V_phi.max() > 0          # φ → F: the baseline credits leaving the region (ours counts it as failure)


def test_matches_bruteforce_2d_fixed_policy():
    ab = random_system(5, 2)
    spec = reach_avoid(3)
    pol = np.random.default_rng(0).integers(0, ab.u_hat.shape[0], size=(3, 3, ab.grid.size))
    hs = haesaert_operator(ab, spec, 0.07, 0.03, policy=pol)
    V, Vphi, S = haesaert_bruteforce(ab, spec, 0.07, 0.03, 3, policy=pol)
    np.testing.assert_allclose(hs.V, V, atol=1e-12, rtol=0)
    np.testing.assert_allclose(hs.S, S, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(hs.policy, pol)


def test_zero_delta_zero_eps_equals_dp():
    """ε = δ = 0: both operators are the plain reachability DP (up to F's convention)."""
    ab = random_system(7, 1)
    spec = reach_avoid(6)
    ours = synthesize(ab, spec, 0.0, 0.0, operator="paper", store_adversary=False, progress=False)
    hs = haesaert_operator(ab, spec, 0.0, 0.0)
    np.testing.assert_allclose(start_values(ours.V, ours.V_phi, ab, spec, 0.0), hs.S_all, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_lemma_5_5_random_systems(seed):
    rng = np.random.default_rng(100 + seed)
    s = 1 + seed % 2
    ab = random_system(seed, s)
    H = int(rng.integers(3, 9))
    spec = (reach_avoid if seed % 2 == 0 else two_stage)(H)
    eps, delta = float(rng.uniform(0.0, 0.2)), float(rng.uniform(0.0, 0.15))
    # Corollary 5.6: the optimal operators (the paper's operator, eq. (5.9))
    ours = synthesize(ab, spec, eps, delta, operator="paper", store_adversary=False, progress=False)
    hs = haesaert_operator(ab, spec, eps, delta)
    assert_dominates(ours.V, ours.V_phi, hs, ab, spec, eps)
    # the sound operator max(0, ΣVT̂ − δ) is Haesaert's up to the start state: it dominates S too
    sound = synthesize(ab, spec, eps, delta, operator="sound", store_adversary=False, progress=False)
    charge = spec.horizon * ab.rounding_bound          # the sound operator's rounding charge over H steps
    assert_dominates(np.minimum(sound.V + charge, 1.0), np.minimum(sound.V_phi + charge, 1.0), hs, ab, spec, eps)
    assert np.all(sound.V <= ours.V + 1e-15)
    # Lemma 5.5: one fixed Markov policy (random) evaluated by both operators
    pol = rng.integers(0, ab.u_hat.shape[0], size=(H, spec.dfa.n_states, ab.grid.size))
    V_r, Vphi_r = ours_policy_bruteforce(ab, spec, eps, delta, H, pol)
    hs_r = haesaert_operator(ab, spec, eps, delta, policy=pol)
    assert_dominates(V_r, Vphi_r, hs_r, ab, spec, eps)
    # our brute-force policy evaluation reproduces synthesize under its own policy
    V_o, _ = ours_policy_bruteforce(ab, spec, eps, delta, H, ours.policy)
    np.testing.assert_allclose(V_o, ours.V, atol=1e-12)


@pytest.fixture(scope="module")
def comparison_system():
    case, cfg = paper_case("comparison"), paper_config("compare_haesaert")
    rel = case["relation"]            # the published relation with the experiment's δ = 0.1
    red = case["reduction"].with_R_r(rel.R_r)
    ab = abstraction_from_config(red.game_r, cfg["abstraction"])
    return ab, Spec.from_config(cfg["spec"]), rel


def test_corollary_5_6_comparison_system(comparison_system):
    ab, spec, rel = comparison_system
    assert (ab.grid.size, ab.u_hat.shape[0], ab.w_hat.shape[0], spec.horizon) == (200, 48, 1, 90)
    assert (rel.epsilon, rel.delta) == (0.2466, 0.1)
    ours = synthesize(ab, spec, rel.epsilon, rel.delta, operator="paper", store_adversary=False,
                      progress=False)
    hs = haesaert_operator(ab, spec, rel.epsilon, rel.delta)
    assert_dominates(ours.V, ours.V_phi, hs, ab, spec, rel.epsilon)
    # strictly less conservative where it matters: the start region [-2, 2] of ψ′ in y
    y = ab.game.output(ab.centers).ravel()
    start = (np.abs(y) > 0.3 + rel.epsilon) & (np.abs(y) < 2 - rel.epsilon)
    gap = start_values(ours.V, ours.V_phi, ab, spec, rel.epsilon)[0] - hs.S
    assert gap[start].min() > 0.01
    # with δ = 0 the operators coincide (the gap is δ's: (1 − δ)·E versus E − δ)
    h0 = haesaert_operator(ab, spec, rel.epsilon, 0.0, horizon=20)
    spec20 = Spec(**{**spec.__dict__, "horizon": 20})
    o0 = synthesize(ab, spec20, rel.epsilon, 0.0, store_adversary=False, progress=False)
    np.testing.assert_allclose(start_values(o0.V, o0.V_phi, ab, spec20, rel.epsilon), h0.S_all, atol=1e-12)


def test_refuses_violation_problems():
    spec = Spec.from_config(dict(name="stay", problem="violation", horizon=2, states=["q0", "q1"],
                                 initial="q0", accepting=["q1"], labels={"p1": "[-0.5, 0.5]", "p2": "else"},
                                 sink_letter="p2", transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"}))
    with pytest.raises(ValueError, match="satisfaction"):
        haesaert_operator(random_system(0, 1), spec, 0.0, 0.0)


def test_refuses_a_policy_of_the_wrong_shape_or_inputs():
    ab, spec = random_system(0, 1), reach_avoid(2)
    with pytest.raises(ValueError, match="shape"):
        haesaert_operator(ab, spec, 0.0, 0.0, policy=np.zeros((3, 3, ab.grid.size), int))
    with pytest.raises(ValueError, match="input indices"):
        haesaert_operator(ab, spec, 0.0, 0.0, policy=np.full((2, 3, ab.grid.size), -1))
