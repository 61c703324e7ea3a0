"""Every number called a guarantee is a proven bound (issue 10).

The smallest systems on which a claim of the paper's method could fail, kept as tests:
the counterexample to Assumption 5.2 (the (1 − δ) operator), relations that do not verify,
conditions the verifier used to skip, exits to φ, the dropped kernel tail, and a cache
key that left out an input.  Each would have passed silently before.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.stats import beta, chi2, norm

from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.controller import RefinedController
from repro.core.models import Box, Game
from repro.core.reduction import identity_reduction, reduce_game
from repro.core.synthesis import synthesize
from repro.core.validation import monte_carlo
from repro.errors import ConfigError, DimensionError, RelationError
from repro.framework.build import relation_from_config
from repro.framework.config import compose_experiment
from repro.framework.stages import build_setup, empirical_record
from repro.framework.tracking import metrics_of
from repro.relation import (
    Relation,
    chi2_radius,
    covering_radius,
    repair_relation,
    verify_relation,
)
from repro.spec.automata import Spec
from repro.tasks.runner import run as run_experiment
from systems import brute_force_operator, quadrotor_game, reach_avoid_spec, tiny_quadrotor


# --------------------------------------------------------------------------------------------
# 1. the (1 − δ) operator needs Assumption 5.2; the sound one does not
# --------------------------------------------------------------------------------------------
def counterexample(H: int = 30):
    """x⁺ = u + 0.01ς, y = x, U = [−1, 1], W = {0}, R̂_r = 1; δ = 0.3, M = 1, K = 0, Û′ = {0}."""
    game = Game(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.01]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    red = reduce_game(game, np.eye(1), R_r=np.array([[1.0]]))
    eta = 0.1
    c = math.sqrt(chi2.ppf(0.7, 1))
    assert c == pytest.approx(1.0364, abs=1e-4)
    eps = (c * abs(0.01 - 1.0) + eta / 2) * (1 + 1e-9)
    rel = Relation(M=np.eye(1), K=np.zeros((1, 1)), L=None, epsilon=eps, delta=0.3, R_tilde=np.eye(1))
    ab = Abstraction(red.game_r, UniformGrid(Box([-6.0], [6.0]), [eta]), np.zeros((1, 1)), np.zeros((1, 1)))
    spec = Spec.from_config(dict(name="reach", problem="satisfaction", horizon=H, states=["q0", "q1"],
                                 initial="q0", accepting=["q1"], labels={"goal": "[0.2, 5]", "other": "else"},
                                 transitions={"q0": {"goal": "q1", "other": "q0"}, "q1": "q1"}))
    return game, red, rel, ab, spec


def test_counterexample_relation_is_valid_but_the_paper_operator_is_not_a_bound():
    game, red, rel, ab, spec = counterexample()
    ver = verify_relation(game, red, rel, eta=[0.1], u_prime_points=ab.u_hat, w_hat_points=ab.w_hat,
                          x_hat_points=ab.centers)
    assert ver["valid"] and ver["eps_tilde"] == 0.0
    assert rel.epsilon == pytest.approx(1.0761, abs=1e-4)
    cell = int(ab.grid.locate([0.0])[0])
    paper = synthesize(ab, spec, rel.epsilon, rel.delta, operator="paper")
    sound = synthesize(ab, spec, rel.epsilon, rel.delta, operator="sound")
    truth_upper = 30 * norm.sf(20.0)                       # P(∃k ≤ 30: 0.01 ς_k ≥ 0.2)
    assert truth_upper < 1e-87
    assert paper.V[0, cell] > 0.18                         # "P_f ≥ 18.4 %": false
    assert sound.V[0, cell] <= truth_upper                 # the sound operator: 0
    # the sound evaluation of the paper operator's own policy is the certificate of that controller
    cert = synthesize(ab, spec, rel.epsilon, rel.delta, operator="sound", policy=paper.policy)
    assert cert.V[0, cell] <= truth_upper
    # and the closed loop agrees: not one hit in 20 000 runs, far below the paper's number
    mc = monte_carlo(game, ab, spec, rel, paper, red, np.array([0.0]), cell, n_runs=20_000, seed=3,
                     executor="serial", latency_steps=0, n_samples=0)
    assert mc.hits == 0
    assert mc.interval()[1] < paper.V[0, cell]


def test_counterexample_run_reports_the_sound_value_as_the_guarantee(compose_config, tmp_path):
    cfg = compose_config(["experiment=counterexample_assumption_5_2", "validation.n_runs=5000",
                          "tracking=none", "validation.latency_steps=0"])
    res = run_experiment(cfg, tmp_path)
    assert res["operator"] == {"synthesis": "paper", "guarantee": "sound at the paper operator's policy"}
    assert res["guarantee"] <= 1e-87 and res["guarantee_best"] <= 1e-87
    assert res["guarantee_paper_operator"] == pytest.approx(0.18418, abs=5e-5)
    emp = res["empirical"]
    assert emp["p"] == 0.0 and emp["contradicts_guarantee"] is False
    assert emp["ci_high"] < res["guarantee_paper_operator"]      # the paper's number is refuted
    with np.load(tmp_path / "values.npz") as v:                  # both value functions are written
        assert {"V", "V_sound"} <= set(v.files) and v["V_sound"][0].max() <= 1e-87 < v["V"][0].max()


def test_operators_coincide_at_delta_zero_and_order_otherwise():
    ab = tiny_quadrotor()
    for problem in ("satisfaction", "violation"):
        spec = reach_avoid_spec(5, problem)
        a = synthesize(ab, spec, 0.03, 0.0, operator="sound")
        b = synthesize(ab, spec, 0.03, 0.0, operator="paper")
        # at δ = 0 they differ only by the rounding charge of the sound one (≤ bound per step,
        # towards the safe side), and play the same policy
        np.testing.assert_array_equal(a.policy, b.policy)
        gap = (b.V - a.V) if problem == "satisfaction" else (a.V - b.V)
        step = ab.rounding_bound
        assert np.all(gap >= 0) and np.all(gap <= 5 * (step + 1e-16) * (1 + 1e-6)) and np.any(gap > 0)
        s = synthesize(ab, spec, 0.03, 0.02, operator="sound").V
        p = synthesize(ab, spec, 0.03, 0.02, operator="paper").V
        # max(0, x − δ) ≤ (1 − δ)x and min(1, x + δ) ≥ (1 − δ)x + δ on [0, 1], step by step
        assert np.all(s <= p + 1e-15) if problem == "satisfaction" else np.all(s >= p - 1e-15)
        assert np.any(np.abs(s - p) > 1e-3)


def test_truncated_ties_pick_the_input_by_its_untruncated_value():
    ab = tiny_quadrotor()
    spec = reach_avoid_spec(1, "satisfaction")
    big = synthesize(ab, spec, 0.0, 0.9, operator="sound")    # every value truncates to 0 …
    assert np.all(big.V[0] == 0.0)
    ref = synthesize(ab, spec, 0.0, 0.0)                       # … the input is still the best one
    np.testing.assert_array_equal(big.policy[0, 0], ref.policy[0, 0])
    assert len(np.unique(ref.policy[0, 0])) > 1


def test_dead_states_are_zero_in_violation():
    """From a DFA state that cannot reach F, violation is impossible: value 0, not 1 − (1 − δ)^n."""
    spec = Spec.from_config(dict(
        name="stay_until_safe", problem="violation", horizon=6, states=["run", "bad", "done"], initial="run",
        accepting=["bad"], labels={"home": "[-0.05, 0.05]", "lane": ["[-0.15, -0.05)", "(0.05, 0.15]"],
                                    "out": "else"},
        transitions={"run": {"home": "done", "lane": "run", "out": "bad"}, "bad": "bad", "done": "done"}))
    ab = tiny_quadrotor()
    sound = synthesize(ab, spec, 0.02, 0.01, operator="sound")
    paper = synthesize(ab, spec, 0.02, 0.01, operator="paper")
    done = spec.dfa.states.index("done")
    assert np.all(sound.V[done] == 0.0) and sound.V_phi[done] == 0.0
    assert np.allclose(paper.V[done], 1 - 0.99 ** 6)
    V_ref, _, _ = brute_force_operator(ab, spec, 0.02, 0.01, "sound")
    np.testing.assert_allclose(sound.V, V_ref[:, :-1], atol=1e-12, rtol=0)


def test_leaving_the_region_is_failure_whatever_phi_letter():
    """A satisfaction spec whose outside letter leads to F must not count exits as success."""
    spec = Spec.from_config(dict(
        name="escape", problem="satisfaction", horizon=4, states=["q0", "q1"], initial="q0", accepting=["q1"],
        labels={"in": "[-0.15, 0.15]", "out": "else"}, sink_letter="out",
        transitions={"q0": {"in": "q0", "out": "q1"}, "q1": "q1"}))
    ab = tiny_quadrotor()                 # region y ∈ [−0.2, 0.2]: "out" is reachable inside it and outside
    res = synthesize(ab, spec, 0.0, 0.0)
    V_ref, _, _ = brute_force_operator(ab, spec, 0.0, 0.0)
    np.testing.assert_allclose(res.V, V_ref[:, :-1], atol=1e-12, rtol=0)
    assert res.V_phi[0] == 0.0
    # the mass leaving the region is not counted: one step from the edge is below 1 − (mass to φ)
    one = synthesize(ab, Spec(**{**spec.__dict__, "horizon": 1}), 0.0, 0.0)
    T = ab.dense_kernel()
    inside_out = (np.abs(ab.game.output(ab.centers)).ravel() > 0.15)
    best = (T[..., :-1] @ inside_out.astype(float)).min(axis=2).max(axis=1)   # max_û min_ŵ P(out, inside)
    np.testing.assert_allclose(one.V[0], best, atol=1e-12)
    as_success = (T[..., :-1] @ inside_out + T[..., -1]).min(axis=2).max(axis=1)   # exits counted as "out"
    assert np.all(one.V[0] <= as_success + 1e-15) and np.any(one.V[0] < as_success - 0.1)


def test_violation_counts_the_dropped_tail_as_violation():
    game = Game(A=[[1.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.05]],
                U=Box([-0.1], [0.1]), W=Box([0.0], [0.0]))
    ab = Abstraction(game, UniformGrid(Box([-1.0], [1.0]), [0.01]), input_points(Box([-0.1], [0.1]), 0.05, "u"),
                     np.zeros((1, 1)))
    bound = ab.dropped_mass_bound
    assert 0 < bound <= ab.truncation_tolerance          # partial bands: something is dropped
    # a true bound: the exact in-region mass outside every band, from scratch
    kernel = ab.kernel
    step = kernel.steps[0]
    edges = ab.grid.edges_along(0)
    means = ab.means().reshape(-1)
    worst = 0.0
    for mu in means:
        c = int(np.floor((mu + 1.0) / 0.01))
        half = (step.probs.shape[1] - 1) // 2
        lo_cell, hi_cell = max(c - half, 0), min(c + half, 199)
        left = norm.cdf(edges[lo_cell], mu, 0.05) - norm.cdf(-1.0, mu, 0.05)
        right = norm.sf(edges[hi_cell + 1], mu, 0.05) - norm.sf(1.0, mu, 0.05)
        worst = max(worst, left + right)
    assert worst <= bound
    spec = reach_avoid_spec(3, "violation")
    assert synthesize(ab, spec, 0.0, 0.0).meta["dropped_mass_bound"] == bound
    assert synthesize(ab, reach_avoid_spec(3, "satisfaction"), 0.0, 0.0).meta["dropped_mass_bound"] == 0.0


# --------------------------------------------------------------------------------------------
# 2. a relation is used only when it verifies
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("experiment,mode", [("quadrotor_psi3", "scale"), ("running_example_psi", "scale"),
                                             ("compare_haesaert", "shift")])
def test_published_relations_are_repaired_minimally(experiment, mode):
    st = build_setup(compose_experiment(experiment, ["tracking=none"]))
    rep = st.repair
    assert rep is not None and not rep["printed_valid"] and rep["repaired"] and st.verified
    assert st.relation.verification["valid"] and min(st.relation.verification["margins"].values()) >= 0
    if mode == "scale":
        assert "M_succeq_CtC" in rep["printed_failed"] and rep["M_shift"] == 0.0
        assert 1.0 < rep["M_scale"] <= 1.001
    else:
        assert "M_positive_definite" in rep["printed_failed"] and rep["M_scale"] == 1.0
        assert 5.8e-5 < rep["M_shift"] < 1e-3            # the printed M has eigenvalue −5.8e-5
    assert rep["epsilon_printed"] <= rep["epsilon"] <= rep["epsilon_printed"] * 1.01


def test_repair_scans_because_validity_is_not_monotone():
    """The comparison system at its printed ε: a shift verifies only in a window of t."""
    st = build_setup(compose_experiment("compare_haesaert", ["tracking=none"]))
    from dataclasses import replace

    from repro.framework.stages import relation_verify_kwargs
    kw = relation_verify_kwargs(compose_experiment("compare_haesaert")["relation"], st.abstraction)
    M0 = np.asarray(compose_experiment("compare_haesaert")["relation"]["M"], float)
    rel0 = replace(st.relation, M=M0, epsilon=0.2466, verification=None)

    def valid(t: float) -> bool:
        return verify_relation(st.game, st.reduction, replace(rel0, M=M0 + t * np.eye(3)), **kw)["valid"]

    assert [valid(t) for t in (1e-4, 3e-4, 6e-4, 6.7e-4, 8e-4)] == [False, False, False, True, False]
    rel, rec = repair_relation(rel0, lambda r: verify_relation(st.game, st.reduction, r, **kw))
    assert rec["repaired"] and 6e-4 < rec["M_shift"] < 7e-4


HALF_M = "relation.M=[[0.885,0.2747],[0.2747,0.196]]"      # the published M halved: M ⪰ CᵀC fails by 0.275


def test_a_too_small_epsilon_is_raised_to_the_smallest_valid_one():
    """ε = 0.02 (margin −0.916 as given) is not a guarantee of 100 %: ε is raised and recorded."""
    st = build_setup(compose_experiment("quadrotor_psi3", ["relation.epsilon=0.02", "tracking=none"]))
    rep = st.repair
    assert rep["printed_margins"]["sqrt_kappa_le_1_minus_gamma_over_eps"] == pytest.approx(-0.916, abs=1e-3)
    assert rep["repaired"] and rep["epsilon_printed"] == 0.02 and 0.2911 < rep["epsilon"] < 0.2913
    assert st.verified and st.relation.epsilon == rep["epsilon"]


def test_unrepairable_relation_is_refused_with_margins():
    cfg = compose_experiment("quadrotor_psi3", [HALF_M, "tracking=none"])
    with pytest.raises(RelationError) as err:
        build_setup(cfg)
    msg = err.value.describe()
    assert "M_succeq_CtC (-0.275)" in msg and "no repair of printing size verifies" in msg and "allow_unverified" in msg


def test_allow_unverified_reports_no_guarantee(compose_config, tmp_path):
    cfg = compose_config(["experiment=quadrotor_psi3", HALF_M, "relation.allow_unverified=true",
                          "abstraction.eta=[0.1,0.1]", "initial.x0=[-0.45,0.5]", "initial.x0_hat=null",
                          "spec.horizon=5",
                          "validation.n_runs=200", "validation.latency_steps=0", "tracking=none"])
    with pytest.warns(UserWarning, match="allow_unverified"):
        res = run_experiment(cfg, tmp_path)
    assert res["guarantee"] is None and res["guarantee_best"] is None and res["value"] is None
    assert 0 <= res["value_unverified"] <= 1
    assert "guarantee" not in metrics_of(res) and "P_f" not in metrics_of(res)
    assert res["empirical"]["contradicts_guarantee"] is False


@pytest.mark.parametrize("change,key", [({"delta": 1.5}, "relation.delta"), ({"delta": -0.1}, "relation.delta"),
                                        ({"epsilon": 0.0}, "relation.epsilon"), ({"kappa": 1.0}, "relation.kappa"),
                                        ({"M": [[1.7699, 0.5494], [0.5493, 0.392]]}, "relation.M"),
                                        ({"K": [[-0.4294], [-0.2773]]}, "relation.K")])
def test_impossible_relation_numbers_are_refused(change, key):
    cfg = dict(compose_experiment("quadrotor_psi3")["relation"], **change)
    with pytest.raises((RelationError, DimensionError)) as err:
        relation_from_config(cfg, quadrotor_game(), 1)
    assert err.value.key == key


def fine_quadrotor(w_hat: np.ndarray | None = None) -> Abstraction:
    """The quadrotor on a small region with the paper's cells (0.02, 0.02), where its relation fits."""
    game = quadrotor_game()
    return Abstraction(game, UniformGrid(Box([-0.2, -0.12], [0.2, 0.12]), [0.02, 0.02]),
                       input_points(Box([-0.12], [0.12]), 0.02, "u"),
                       input_points(game.W, 0.1, "w") if w_hat is None else w_hat)


def test_kappa_at_printing_precision_is_lifted_to_kappa_min():
    game = quadrotor_game()
    red = identity_reduction(game)
    ab = fine_quadrotor()
    M = np.array([[1.7699, 0.5494], [0.5494, 0.3920]]) * 1.001
    K = np.array([[-0.4294, -0.2773]])
    kw = dict(eta=ab.grid.eta, u_prime_points=ab.u_hat, w_hat_points=ab.w_hat, x_hat_points=ab.centers)
    free = verify_relation(game, red, Relation(M=M, K=K, L=None, epsilon=0.3, delta=0.0), **kw)
    k_min = free["kappa_min"]
    near = verify_relation(game, red, Relation(M=M, K=K, L=None, epsilon=0.3, delta=0.0,
                                               kappa=k_min / (1 + 1e-7)), **kw)
    # κ_min lifted to a certified upper bound (exact: κM − A_bᵀMA_b ⪰ 0): the float κ_min·(1 + 2⁻³⁴)
    # rounded up to 32 significant bits
    assert near["valid"] and k_min <= near["kappa_used"] <= k_min * (1 + 1e-9)
    assert "κ_min is used" in near["notes"][0]
    far = verify_relation(game, red, Relation(M=M, K=K, L=None, epsilon=0.3, delta=0.0,
                                              kappa=k_min / (1 + 1e-5)), **kw)
    assert not far["valid"] and any(f.startswith("contraction") for f in far["failed"])


# --------------------------------------------------------------------------------------------
# 3. the verifier checks every condition
# --------------------------------------------------------------------------------------------
def test_R_w_needs_every_w_within_eps_tilde_of_its_abstract_input():
    W = Box([-0.6], [0.6])
    assert covering_radius(W, input_points(W, 0.1, "w")) == pytest.approx(0.05)
    assert covering_radius(W, np.array([[-0.3], [0.3]])) == pytest.approx(0.3)
    assert covering_radius(Box([0.0], [0.0]), np.zeros((1, 1))) == 0.0
    assert covering_radius(Box([1.0], [1.0]), np.ones((1, 1))) == 0.0       # an offset written as D·w
    W2 = Box([-1.0, 0.0], [1.0, 2.0])
    assert covering_radius(W2, input_points(W2, [1.0, 1.0], "w"), np.diag([4.0, 1.0])) == \
        pytest.approx(math.sqrt(4 * 0.25 + 0.25))
    game = quadrotor_game()
    ab = fine_quadrotor(np.array([[-0.3], [0.3]]))
    rel = Relation(M=np.array([[1.7699, 0.5494], [0.5494, 0.3920]]) * 1.001, K=np.array([[-0.4294, -0.2773]]),
                   L=None, epsilon=0.3, delta=0.0)
    kw = dict(eta=ab.grid.eta, u_prime_points=ab.u_hat, w_hat_points=ab.w_hat, x_hat_points=ab.centers)
    bad = verify_relation(game, identity_reduction(game), rel, eps_tilde=0.0, **kw)
    assert not bad["valid"] and bad["failed"] == ["R_w_covering"]
    assert bad["margins"]["R_w_covering"] == pytest.approx(-0.3)
    auto = verify_relation(game, identity_reduction(game), rel, **kw)
    assert auto["eps_tilde"] == pytest.approx(0.3) and auto["gamma"]["gamma0"] > 0
    fine = verify_relation(game, identity_reduction(game), rel, **dict(kw, w_hat_points=input_points(game.W, 0.1, "w")))
    assert fine["valid"] and fine["eps_tilde"] == pytest.approx(0.05)
    assert fine["gamma"]["gamma0"] == pytest.approx(auto["gamma"]["gamma0"] / 6)


def test_offset_as_adversary_point_uses_exact_eps_tilde():
    """W = {1} (an affine offset written as D·w): ε̃ = 0 is exact, γ0 = 0."""
    game = Game(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.2]], E=[0.0], F=[0.0], R=[[0.1]],
                U=Box([-2.0], [2.0]), W=Box([1.0], [1.0]))
    ab = Abstraction(game, UniformGrid(Box([-1.0], [1.0]), [0.1]), input_points(Box([-0.5], [0.5]), 0.1, "u"),
                     np.ones((1, 1)))
    rel = Relation(M=np.eye(1), K=np.array([[-0.5]]), L=None, epsilon=0.1, delta=0.0)
    ver = verify_relation(game, identity_reduction(game), rel, eta=[0.1], u_prime_points=ab.u_hat,
                          w_hat_points=ab.w_hat, x_hat_points=ab.centers)
    assert ver["eps_tilde"] == 0.0 and ver["gamma"]["gamma0"] == 0.0 and ver["valid"]


def test_slope_bounds_must_hold_for_the_nonlinearity():
    kw = dict(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[[0.3]], F=[[1.0]], R=[[0.1]],
              U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    with pytest.raises(ConfigError, match="do not hold") as err:
        Game(nonlinearity="sin", slope_bounds=(0.0, 0.5), **kw)
    assert err.value.key == "model.slope_bounds"
    assert Game(nonlinearity="sin", slope_bounds=(-1.5, 1.0), **kw).slope_bounds == (-1.5, 1.0)
    with pytest.raises(ConfigError):
        Game(nonlinearity="tanh", slope_bounds=(0.0, 0.9), **kw)


def test_literal_chi2_reading_only_where_conservative():
    for d, ok, bad in ((1, 0.3, 0.32), (2, 0.6, 0.61)):
        q = chi2.ppf(1 - ok, d)
        assert chi2_radius(ok, d, "literal") == pytest.approx(q) and q >= math.sqrt(q)
        with pytest.raises(ConfigError, match="literal") as err:
            chi2_radius(bad, d, "literal")
        assert err.value.key == "relation.chi2_reading"
        assert chi2_radius(bad, d, "sqrt") == pytest.approx(math.sqrt(chi2.ppf(1 - bad, d)))


# --------------------------------------------------------------------------------------------
# 5. silent wrong results from the input
# --------------------------------------------------------------------------------------------
def test_cache_key_covers_u_prime(compose_config, tmp_path):
    """Changing Û′ alone must not be served the policy of another Û′ (it indexes the wrong inputs)."""
    base = ["experiment=counterexample_assumption_5_2", "abstraction.u={lo:[-0.15],hi:[0.15],eta:[0.1]}",
            "validation.n_runs=300", "validation.latency_steps=0", "tracking=none", f"cache.dir={tmp_path / 'c'}"]
    one = base + ["abstraction.u_prime={lo:[0.0],hi:[0.0]}"]
    first = run_experiment(compose_config(one), tmp_path / "a")
    again = run_experiment(compose_config(one), tmp_path / "b")
    assert again["cache_hits"]["synthesis"] and again["guarantee"] == first["guarantee"]
    wide = run_experiment(compose_config(base + ["abstraction.u_prime={lo:[-0.1],hi:[0.1]}"]), tmp_path / "c")
    assert not wide["cache_hits"]["synthesis"]
    assert (first["sizes"]["inputs"], wide["sizes"]["inputs"]) == (1, 3)
    with np.load(tmp_path / "c" / "policy.npz") as p:
        assert p["u_hat"].shape[0] == 3 and p["policy"].max() < 3
    assert wide["guarantee_paper_operator"] > first["guarantee_paper_operator"]


def test_controller_refuses_a_policy_of_another_abstraction():
    ab = tiny_quadrotor()
    spec = reach_avoid_spec(3)
    res = synthesize(ab, spec, 0.0, 0.0)
    game = ab.game
    rel = Relation(M=np.eye(2), K=np.array([[-0.4294, -0.2773]]), L=None, epsilon=0.3, delta=0.0)
    bad = type(res)(**{**res.__dict__, "policy": res.policy + ab.u_hat.shape[0]})
    with pytest.raises(DimensionError, match="outside Û′"):
        RefinedController(game, ab, spec, rel, bad)
    wrong = type(res)(**{**res.__dict__, "adversary": res.adversary + ab.w_hat.shape[0]})
    with pytest.raises(DimensionError, match="λ"):
        RefinedController(game, ab, spec, rel, wrong)


def test_monte_carlo_below_a_guarantee_is_flagged():
    class Fake:
        def summary(self):
            return {"p": 0.5, "ci_low": 0.49, "ci_high": 0.51, "n_runs": 10_000}

    with pytest.warns(RuntimeWarning, match="lies below the guarantee"):
        assert empirical_record(Fake(), 0.6)["contradicts_guarantee"] is True
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert empirical_record(Fake(), 0.5)["contradicts_guarantee"] is False
        assert empirical_record(Fake(), None)["contradicts_guarantee"] is False


# --------------------------------------------------------------------------------------------
# the property: with δ > 0 and R ≠ P R̂_r, the sound guarantee never exceeds the truth
# --------------------------------------------------------------------------------------------
def random_case(seed: int):
    """A 1-D game x⁺ = a x + b u + d w + r ς whose abstraction has noise r̂ ≠ r, with a verified relation."""
    rng = np.random.default_rng(seed)
    a, b, d = rng.uniform(0.6, 1.1), rng.uniform(0.5, 1.5), rng.uniform(0.0, 0.3)
    r = rng.uniform(0.3, 0.6)
    r_hat = r * (1 + rng.choice([-1, 1]) * rng.uniform(0.03, 0.15))
    delta = float(rng.choice([0.005, 0.02, 0.05]))
    k0 = rng.uniform(0.0, 0.3)                       # closed loop a + bK = k0, κ = k0²
    K = (k0 - a) / b
    eta, w_eta = 0.05, 0.2
    game = Game(A=[[a]], B=[[b]], C=[[1.0]], D=[[d]], E=[0.0], F=[0.0], R=[[r]],
                U=Box([-3.0], [3.0]), W=Box([-0.2], [0.2]))
    red = reduce_game(game, np.eye(1), R_r=np.array([[r_hat]]))
    u_hat = input_points(Box([-0.5], [0.5]), 0.1, "u")
    w_hat = input_points(game.W, w_eta, "w")
    ab = Abstraction(red.game_r, UniformGrid(Box([-2.0], [2.0]), [eta]), u_hat, w_hat)
    gamma = covering_radius(game.W, w_hat) * d + math.sqrt(chi2.ppf(1 - delta, 1)) * abs(r - r_hat) + eta / 2
    rel = Relation(M=np.eye(1), K=np.array([[K]]), L=None, epsilon=gamma / (1 - k0) * (1 + 1e-9), delta=delta,
                   R_tilde=np.eye(1))
    ver = verify_relation(game, red, rel, eta=[eta], u_prime_points=u_hat, w_hat_points=w_hat,
                          x_hat_points=ab.centers)
    assert ver["valid"], ver["failed"]
    spec = Spec.from_config(dict(name="reach", problem="satisfaction", horizon=int(rng.integers(4, 9)),
                                 states=["q0", "q1", "q2"], initial="q0", accepting=["q1"],
                                 labels={"lane": ["[-1.8, -0.6)", "(0.6, 1.8]"], "goal": "[-0.6, 0.6]",
                                         "out": "else"},
                                 transitions={"q0": {"lane": "q0", "goal": "q1", "out": "q2"},
                                              "q1": "q1", "q2": "q2"}))
    return game, red, rel, ab, spec, float(rng.choice([-1.4, 1.1, 1.6]))


@pytest.mark.parametrize("adversary", ["uniform", "worst_case"])
@pytest.mark.parametrize("seed", range(6))
def test_sound_guarantee_never_exceeds_a_monte_carlo_upper_bound(seed, adversary):
    game, red, rel, ab, spec, x0 = random_case(seed)
    res = synthesize(ab, spec, rel.epsilon, rel.delta, operator="sound")
    cell = int(ab.grid.locate([x0])[0])
    letter = spec.labelling.label(np.array([x0]))[0]
    q0_bar = int(spec.dfa.delta[spec.dfa.initial, letter])
    guarantee = float(res.V[q0_bar, cell])
    mc = monte_carlo(game, ab, spec, rel, res, red, np.array([x0]), cell, n_runs=20_000, seed=seed,
                     adversary=adversary, executor="serial", latency_steps=0, n_samples=0)
    k, n = mc.successes, mc.n_runs
    upper = 1.0 if k == n else float(beta.ppf(1 - 1e-6, k + 1, n - k))    # one-sided, α = 1e-6
    assert guarantee <= upper, (seed, adversary, guarantee, k / n)
    assert 0.05 < guarantee < 1.0                      # not vacuous


def test_running_example_guarantee_is_one_minus_H_delta(compose_config):
    """ψ at full size: the sound operator certifies 1 − 20δ = 98.000 %; the paper's gives (1 − δ)^20."""
    res = run_experiment(compose_config(["experiment=running_example_psi", "validation.enabled=false",
                                         "tracking=none"]))
    assert res["guarantee"] == pytest.approx(1 - 20 * 1e-3, abs=1e-8) and res["guarantee"] <= 0.98
    assert res["guarantee_paper_operator"] == pytest.approx((1 - 1e-3) ** 20, abs=1e-8)
    assert res["operator"]["synthesis"] == "sound" and res["relation"]["repair"]["repaired"]
