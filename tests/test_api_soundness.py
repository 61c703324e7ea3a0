"""The Python API certifies only what it checks (issue 21 §1, §5): every case is a refusal or a true bound.

Each test builds the smallest system on which the claim failed: a verification carried by a relation
object, pieces of a problem that do not belong together, in-place edits after solve(), tampered
cache entries.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import beta

import repro
from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.reduction import identity_reduction
from repro.errors import ReproError
from repro.framework.testing import paper_case
from repro.relation import Relation, find_relation
from repro.spec.automata import Spec


def line_game(noise: float = 0.01, c: float = 0.0) -> Game:
    """x⁺ = u + noise·ς (+ c), y = x, U = [−1, 1], W = {0}."""
    return Game(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[noise]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]), c=[c], name="line")


def reach(lo: float, hi: float, horizon: int) -> Spec:
    return Spec.from_config({"name": "reach", "problem": "satisfaction", "horizon": horizon,
                             "states": ["go", "done"], "initial": "go", "accepting": ["done"],
                             "labels": {"goal": f"[{lo}, {hi}]", "other": "else"},
                             "transitions": {"go": {"goal": "done", "other": "go"}, "done": "done"}})


def line_abstraction(game: Game, eta: float, u: float) -> Abstraction:
    return Abstraction(game, UniformGrid(Box([-1.0], [1.0]), [eta]), np.array([[u]]), np.zeros((1, 1)))


def line_relation(eps: float = 0.0505) -> Relation:
    return Relation(M=[[1.0]], K=[[0.0]], L=None, epsilon=eps, delta=0.0, R_tilde=[[1.0]])


def test_a_verification_does_not_travel_with_the_relation_object():
    """Verified on η = 0.1; the same object on η = 1 (needs ε ≥ 0.5) is refused, not trusted."""
    game = line_game()
    fine = repro.Problem(game=game, spec=reach(0.4, 0.6, 3), abstraction=line_abstraction(game, 0.1, 0.9),
                         relation=line_relation())
    assert fine.relation.verification["valid"]
    coarse = line_abstraction(game, 1.0, 0.9)
    with pytest.raises(ReproError, match="does not verify"):
        repro.Problem(game=game, spec=reach(0.4, 0.6, 3), abstraction=coarse, relation=fine.relation)
    forged = dataclasses.replace(line_relation(), verification={"valid": True, "failed": [], "margins": {}})
    with pytest.raises(ReproError, match="does not verify"):
        repro.Problem(game=game, spec=reach(0.4, 0.6, 3), abstraction=coarse, relation=forged)


def test_an_abstraction_of_another_game_is_refused():
    """Concrete noise 0.5, abstraction built on noise 0.01: certified 1.0 before, truth 0.31."""
    concrete = line_game(noise=0.5)
    ab = line_abstraction(line_game(noise=0.01), 0.1, 0.5)
    with pytest.raises(ReproError, match="abstraction is not built on the reduced game") as err:
        repro.Problem(game=concrete, spec=reach(0.3, 0.7, 1), abstraction=ab, relation=line_relation())
    assert err.value.key == "abstraction"


def test_a_reduction_whose_equations_fail_is_refused():
    """c = P ĉ_r − B g_c broken by hand (c = 0.5, ĉ_r = g_c = 0): certified 1.0 before, truth ≈ 5e-198."""
    game = line_game(c=0.5)
    good = identity_reduction(game)
    broken = dataclasses.replace(good, game_r=dataclasses.replace(good.game_r, c=np.zeros(1)), g_c=np.zeros(1))
    ab = line_abstraction(broken.game_r, 0.1, 0.0)
    with pytest.raises(ReproError, match=r"c = P·ĉ_r − B·g_c") as err:
        repro.Problem(game=game, spec=reach(-0.1, 0.1, 3), abstraction=ab, relation=line_relation(),
                      reduction=broken)
    assert err.value.key == "reduction"


def test_a_relation_found_with_another_R_r_than_the_abstraction_is_refused():
    """find_relation's R_r = "optimal" with an abstraction on the reduction's own R̂_r (0.8233 ≠ 0.8189)."""
    case = paper_case("running_example")
    game, red = case["game"], case["reduction"]
    keys = ("eta", "u_prime_points", "w_hat_points", "x_hat_points", "M_tilde", "eps_tilde")
    rel = find_relation(game, red, delta=1e-3, eps_range=[0.01, 2.0], n_kappa=4, n_refine=2,
                        **{k: case[k] for k in keys})
    assert rel.R_r is not None and not np.array_equal(rel.R_r, red.game_r.R)
    setup = repro.Problem.from_experiment("running_example_psi")
    ab = Abstraction(red.game_r, setup.abstraction.grid, setup.abstraction.u_hat, setup.abstraction.w_hat)
    with pytest.raises(ReproError, match="R̂_r") as err:
        repro.Problem(game=game, spec=setup.spec, abstraction=ab, relation=rel, reduction=red)
    assert err.value.key == "relation.R_r"
    # the consistent pair is accepted
    red_r = red.with_R_r(rel.R_r)
    ab_r = Abstraction(red_r.game_r, ab.grid, ab.u_hat, ab.w_hat)
    ok = repro.Problem(game=game, spec=setup.spec, abstraction=ab_r, relation=rel, reduction=red_r)
    assert ok.verified


def test_objects_behind_a_certificate_own_read_only_arrays():
    A = np.array([[0.0]])
    game = Game(A=A, B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.01]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    A[0, 0] = 5.0                                   # the caller's array: the game does not see it
    assert game.A[0, 0] == 0.0
    p = repro.Problem(game=game, spec=reach(0.4, 0.6, 3), abstraction=line_abstraction(game, 0.1, 0.9),
                      relation=line_relation())
    sol = p.solve()
    for arr in (p.relation.K, p.relation.M, p.game.A, p.abstraction.u_hat, p.abstraction.centers, p.reduction.P):
        with pytest.raises(ValueError):
            arr[...] = 0.0
    g = sol.guarantee_at([-0.5])
    assert g is not None and 0.0 <= g <= 1.0
    # replacing a piece after solve(): the old values certify nothing
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.relation = line_relation(0.06)
    q = dataclasses.replace(p, relation=line_relation(0.06))       # a new problem, verified again
    with pytest.raises(ReproError, match="not made by solve"):
        dataclasses.replace(sol, problem=q).guarantee_at([-0.5])
    assert q.solve().guarantee_at([-0.5]) is not None


def test_simulate_sets_contradicts_guarantee_as_the_command_line_does():
    game = line_game()
    p = repro.Problem(game=game, spec=reach(0.4, 0.6, 3), abstraction=line_abstraction(game, 0.1, 0.5),
                      relation=line_relation())
    sol = p.solve()
    mc = sol.simulate(x0=[-0.5], n_runs=500, seed=1)
    assert mc.guarantee == pytest.approx(sol.guarantee_at([-0.5]))
    assert mc.contradicts_guarantee is False and mc.interval()[1] >= mc.guarantee


# ------------------------------------------------------------------- the cache
def _entries(root: Path, stage: str) -> list[Path]:
    return sorted((root / stage).glob("*.json"))


def test_a_synthesis_entry_copied_over_another_or_edited_is_a_miss(tmp_path):
    """Entries record their key and are tagged with the cache's key: a copy or an edit is recomputed."""
    over = ["cache.enabled=true", "spec=psi2_formula"]
    wide = repro.Problem.from_experiment("quadrotor_psi2", over + ["spec.atoms.goal='[-0.5, 0.5]'"], cache_dir=tmp_path)
    g_wide = wide.solve().guarantee_at(wide.x0)
    wide_files = set(_entries(tmp_path, "synthesis"))
    narrow = repro.Problem.from_experiment("quadrotor_psi2", over + ["spec.atoms.goal='[-0.35, 0.35]'"],
                                           cache_dir=tmp_path)
    g_narrow = narrow.solve().guarantee_at(narrow.x0)
    assert g_narrow < g_wide
    narrow_files = sorted(set(_entries(tmp_path, "synthesis")) - wide_files)
    assert wide_files and narrow_files
    assert all(json.loads(f.read_text())["key"] == f.stem for f in wide_files | set(narrow_files))
    src = sorted(wide_files)[0]
    for dst in narrow_files:                            # the wide problem's entry copied over the narrow one's
        for suffix in (".json", ".npz"):
            dst.with_suffix(suffix).write_bytes(src.with_suffix(suffix).read_bytes())
    with pytest.warns(RuntimeWarning, match="set aside"):
        again = narrow.solve()
    assert again.guarantee_at(narrow.x0) == pytest.approx(g_narrow)
    # edit the metadata of the (recomputed) entry: the digest no longer matches
    fresh = narrow_files[0]
    rec = json.loads(fresh.read_text())
    rec["meta"] = json.loads(json.dumps(rec["meta"]).replace('"satisfaction"', '"violation"'))
    fresh.write_text(json.dumps(rec))
    with pytest.warns(RuntimeWarning, match="set aside"):
        narrow.solve()


def test_a_tampered_cached_relation_is_reverified_and_refused(tmp_path):
    """Algorithm 1's relation rewritten with M × 0.01 and its checksum recomputed: without the cache's
    key a miss (tests/test_cache_auth.py); tagged with the key (as whoever holds it could), re-verified
    and refused."""
    import hashlib

    from repro.framework.cache import cache_secret
    from repro.framework.io import entry_tag

    over = ["relation=sdp", "cache.enabled=true"]
    repro.Problem.from_experiment("quadrotor_psi3", over, cache_dir=tmp_path)
    (entry,) = _entries(tmp_path, "relation")
    npz = entry.with_suffix(".npz")
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["M"] = arrays["M"] * 0.01
    import io as _io
    buf = _io.BytesIO()
    np.savez(buf, **arrays)
    npz.write_bytes(buf.getvalue())
    rec = json.loads(entry.read_text())
    rec["npz_sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    rec["hmac"] = entry_tag(cache_secret(tmp_path), rec["key"], rec["type"], buf.getvalue(), rec["meta"])
    entry.write_text(json.dumps(rec))
    with pytest.raises(ReproError, match="does not verify"):
        repro.Problem.from_experiment("quadrotor_psi3", over, cache_dir=tmp_path)


# ------------------------------------------------------------------- property: a bound or a refusal
def _one_sided_upper(k: int, n: int, alpha: float = 1e-6) -> float:
    return 1.0 if k == n else float(beta.ppf(1 - alpha, k + 1, n - k))


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_from_objects_give_a_true_bound_or_a_refusal(seed):
    """Random 1-D problems, some with mismatched pieces: every guarantee ≤ a Monte Carlo upper bound (α = 1e-6)."""
    rng = np.random.default_rng(1000 + seed)
    a = float(rng.uniform(-0.5, 0.9))
    noise = float(rng.uniform(0.02, 0.2))
    game = Game(A=[[a]], B=[[1.0]], C=[[1.0]], D=[[0.2]], E=[0.0], F=[0.0], R=[[noise]],
                U=Box([-1.0], [1.0]), W=Box([-0.2], [0.2]))
    abs_game = game
    if seed % 3 == 2:           # a mismatched abstraction: less noise than the concrete game
        abs_game = dataclasses.replace(game, R=np.array([[noise / 4]]))
    eta = float(rng.choice([0.05, 0.1]))
    grid = UniformGrid(Box([-1.0], [1.0]), [eta])
    u_hat = input_points(Box([-0.5], [0.5]), 0.25, "u")
    w_hat = input_points(Box([-0.2], [0.2]), 0.2, "w")
    ab = Abstraction(abs_game, grid, u_hat, w_hat)
    try:
        rel = find_relation(game, identity_reduction(game), eta=grid.eta, delta=0.0, eps_range=[0.01, 0.6],
                            u_prime_points=u_hat, w_hat_points=w_hat, x_hat_points=grid.centers(),
                            n_kappa=4, n_refine=2)
    except ReproError:
        return                                          # no relation: nothing is certified
    lo = float(rng.uniform(-0.3, 0.1))
    spec = reach(lo, lo + 0.3, int(rng.integers(2, 6)))
    try:
        p = repro.Problem(game=game, spec=spec, abstraction=ab, relation=rel)
    except ReproError:                                  # a refusal is always allowed
        return
    assert seed % 3 != 2, "a mismatched abstraction was accepted"
    sol = p.solve()
    x0 = [float(rng.uniform(-0.6, 0.6))]
    g = sol.guarantee_at(x0)
    mc = sol.simulate(x0=x0, n_runs=3000, adversary="extremes", seed=seed)
    assert g <= _one_sided_upper(mc.successes, mc.n_runs), (g, mc.p)


# ------------------------------------------------------------------- zero tolerance is exact (issue 21 §3)
def test_a_covering_radius_of_exactly_epsilon_tilde_is_accepted_and_one_ulp_less_refused():
    """W = [−0.5, 0.5], Ŵ at step 0.2: the covering radius is exactly 0.1 (float margin −2.8e-17 before)."""
    from repro.relation import verify_relation

    game = Game(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.1]], E=[0.0], F=[0.0], R=[[0.05]],
                U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]))
    grid = UniformGrid(Box([-1.0], [1.0]), [0.1])
    w_hat = input_points(game.W, 0.2, "w")
    assert w_hat.ravel().tolist() == [-0.4, -0.2, 0.0, 0.2, 0.4]          # the grid means what it says
    rel = Relation(M=[[1.0]], K=[[-0.5]], L=None, epsilon=0.2, delta=0.0, R_tilde=[[1.0]])
    kw = dict(eta=grid.eta, u_prime_points=np.array([[0.0]]), w_hat_points=w_hat, x_hat_points=grid.centers())
    ok = verify_relation(game, identity_reduction(game), rel, eps_tilde=0.1, **kw)
    assert ok["exact"]["R_w_covering"] and ok["margins"]["R_w_covering"] == 0.0 and ok["valid"]
    below = verify_relation(game, identity_reduction(game), rel, eps_tilde=float(np.nextafter(0.1, 0)), **kw)
    assert not below["exact"]["R_w_covering"] and "R_w_covering" in below["failed"]


def test_the_all_adversary_keeps_the_smallest_P_e_of_every_adversary():
    """validation.adversary=all (issue 21 §4): each adversary in turn, the strongest one checked."""
    p = repro.Problem.from_experiment("quadrotor_psi3", ["abstraction.eta=[0.016,0.022]", "spec.horizon=8"])
    sol = p.solve()
    mc = sol.simulate(x0=p.x0, n_runs=300, adversary="all", seed=2, executor="serial")
    tried = mc.meta["per_adversary"]
    assert set(tried) == {"uniform", "extremes", "worst_case", "greedy"}
    assert mc.p == min(v["p"] for v in tried.values()) and mc.adversary in tried
    assert mc.contradicts_guarantee is False
