"""The ARCH-COMP benchmark suite (issue 23): each benchmark's experiment at a reduced size, the unbounded
horizons (interval iteration) and the comparison report."""

from __future__ import annotations

import csv
import math
from fractions import Fraction

import numpy as np
import pytest
import yaml

from repro.errors import ConfigError, RelationError
from repro.framework.build import abstraction_from_config, game_from_config, reduction_from_config
from repro.framework.config import compose_experiment
from repro.framework.testing import reach_avoid_spec, tiny_quadrotor
from repro.report.benchmarks import (
    COLUMNS,
    attach_notes,
    build_benchmarks_report,
    default_published_path,
    falls_short,
    load_notes,
    load_published,
)
from repro.tasks.runner import run as run_experiment
from repro.tasks.unbounded import interval_iteration, is_unbounded, resolve_horizon

FAST = ["validation.n_runs=200", "validation.block_size=100", "tracking=none", "executor.backend=serial"]

#: Each benchmark at a reduced size: a smaller region or coarser grid, a short Monte Carlo.
REDUCED = {
    "bas4d_arch19": ["abstraction.region={lo:[19.5,19.5,32.0,32.5],hi:[20.5,20.5,34.0,33.5]}",
                     "abstraction.eta=[0.05,0.05,0.5,0.5]", "spec.horizon=2"],
    "bas4d_impact": ["abstraction.eta=[0.1,0.1,1.0,1.0]", "spec.horizon=2"],
    "integrator_chain_2": ["abstraction.region={lo:[-1.0,-1.0],hi:[1.0,1.0]}"],
    # 5 761 cells on a slice of the reduced state around x̂0, 2 steps, one κ
    "bas7d_sreachtools": ["abstraction.eta=[0.005,0.1,0.1]", "abstraction.region={lo:[4.45,13.9,6.9],hi:[4.85,15.7,7.3]}",
                          "relation.eps_range=[0.02,2.0]", "relation.kappa_grid=[0.965]", "relation.n_refine=0",
                          "spec.horizon=2", "initial.x0_hat=[4.6,15.65,7.25]"],
    "package_delivery_archcomp": ["abstraction.eta=[0.3,0.3]", "spec.max_horizon=8"],
    "package_delivery_syscore": ["abstraction.eta=[0.3,0.3]", "spec.max_horizon=8"],
    "patrol_robot_disturbance": ["abstraction.eta=[0.5,0.5]", "spec.max_horizon=8"],
}
#: Benchmarks on which Algorithm 1 finds no relation (reported as "no certificate" with the reason).
REFUSED = {"anaesthesia_fully_automated": ["abstraction.eta=[0.5,1.0,1.0]", "spec.horizon=3"],
           "integrator_chain_3": ["relation.n_kappa=4", "relation.n_refine=0"]}
#: Refused benchmarks whose specification alone takes long to build (the 9⁵ letters of the 5-D atoms, ~30 s):
#: tested at the relation stage only.
REFUSED_RELATION_ONLY = {"integrator_chain_5": ["relation.n_kappa=4", "relation.n_refine=0"]}


@pytest.mark.parametrize("name", sorted(REDUCED))
def test_each_benchmark_runs_at_a_reduced_size(name):
    cfg = compose_experiment(f"benchmarks/{name}", FAST + REDUCED[name])
    res = run_experiment(cfg)
    assert res["relation"]["verification"]["valid"]
    g = res["guarantee"]
    assert g is not None and 0.0 <= g <= 1.0
    emp = res["empirical"]
    assert emp["ci_high"] >= g and not emp["contradicts_guarantee"]
    if cfg["spec"]["horizon"] == "inf":
        unb = res["unbounded"]
        assert unb["steps"] == res["sizes"]["horizon"] <= 8
        assert unb["gap_max"] >= 0 and unb["max_diff_synthesize"] <= 1e-12


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_benchmarks_without_a_relation_are_refused_with_the_key(name):
    with pytest.raises(RelationError) as err:
        run_experiment(compose_experiment(f"benchmarks/{name}", FAST + REFUSED[name]))
    assert err.value.key == "relation.eps_range"


def test_the_suite_lists_every_benchmark_experiment():
    with open(default_published_path().parents[1] / "src/repro/conf/experiment/benchmarks.yaml") as f:
        suite = yaml.safe_load(f)
    names = {e["name"] for e in suite["experiments"]}
    assert names == set(REDUCED) | set(REFUSED) | set(REFUSED_RELATION_ONLY)


@pytest.mark.parametrize("name", sorted(REFUSED_RELATION_ONLY))
def test_benchmarks_refused_at_the_relation_stage(name):
    """Algorithm 1 on the experiment's game, reduction and abstraction, without building its specification."""
    
    
    from repro.framework.stages import build_relation
    cfg = compose_experiment(f"benchmarks/{name}", FAST + REFUSED_RELATION_ONLY[name])
    game = game_from_config(cfg["model"])
    reduction = reduction_from_config(game, cfg["reduction"])
    assert reduction.residuals["im AP"] <= 1e-12       # Remark 4.1 holds: the refusal is Algorithm 1's
    candidate = abstraction_from_config(reduction.game_r, cfg["abstraction"])
    with pytest.raises(RelationError) as err:
        build_relation(cfg["relation"], game, reduction, candidate)
    assert err.value.key == "relation.eps_range"


#: sreachtools/ARCH2020@19b4546 data/case2_bas.mat: Fhat7 (7 × 6) and the diagonal of Sigma (standard deviations).
FHAT7 = [[0.0, 0.0, 0.0001938092687272581, 0.0, 0.0007924032946203626, 0.0],
         [0.0, 0.0, 0.0, 5.776907353558755e-06, 0.0, 0.0006094022093275321],
         [0.008374717571789092, 0.0, 0.0, 0.0, 0.0, 0.0],
         [0.007756451758623618, 0.0, 0.0, 0.0, 0.0, 0.0],
         [0.0, 0.00725667079457532, 0.0, 0.0, 0.0, 0.0],
         [0.0, 0.0068857836266227115, 0.0, 0.0, 0.0, 0.0],
         [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]
SIGMA7 = [0.03333333333333333, 0.03333333333333333, 100.0, 100.0, 0.16666666666666666, 0.16666666666666666]
#: u* and x* of conf/model/arch_bas7d_sreachtools.yaml (its header).
U_STAR = 21.5
X_STAR = [15.454547311236816, 15.88128181299815, 3.2269794621609336, 3.2275151088166227, 3.2269794621609336,
          3.2275151088166223, 15.421321259125142]


def _q(M):
    return [[Fraction(float(v)) for v in row] for row in M]


def test_bas7d_noise_is_the_sources_with_the_dependent_columns_merged():
    """R has full column rank d = 4 and R Rᵀ = Fhat7 Sigma² Fhat7ᵀ up to the rounding of the two merged norms."""
    R = np.asarray(compose_experiment("benchmarks/bas7d_sreachtools")["model"]["R"], float)
    assert R.shape == (7, 4) and np.linalg.matrix_rank(R) == 4
    src = np.asarray(FHAT7) * np.asarray(SIGMA7)                # Fhat7 · diag(Sigma)
    assert np.linalg.matrix_rank(src) == 4                       # 6 columns, rank 4: refused by the coupling as is
    Rq, Sq = _q(R), _q(src)
    for i in range(7):
        for j in range(7):
            ours = sum(Rq[i][k] * Rq[j][k] for k in range(4))
            theirs = sum(Sq[i][k] * Sq[j][k] for k in range(6))
            assert abs(ours - theirs) <= Fraction(1, 10 ** 15) * max(theirs, Fraction(1, 10 ** 300)), (i, j)
    assert not R[6].any()                                        # x7 has no noise


def test_bas7d_shift_is_an_equilibrium_and_the_property_is_shifted_exactly():
    cfg = compose_experiment("benchmarks/bas7d_sreachtools")
    model = cfg["model"]
    Aq, Bq, xq = _q(model["A"]), _q(model["B"]), [Fraction(v) for v in X_STAR]
    for i in range(7):
        c_exact = sum(Aq[i][j] * xq[j] for j in range(7)) + Bq[i][0] * Fraction(U_STAR) - xq[i]
        assert abs(c_exact) <= Fraction(6, 10 ** 17)                         # x* is an equilibrium of u*
        assert abs(Fraction(model["c"][i]) - c_exact) <= abs(c_exact) * Fraction(2, 2 ** 53)   # c rounds it
    assert model["U"]["lo"] == [15.0 - U_STAR] and model["U"]["hi"] == [22.0 - U_STAR]
    lo, hi = [float(t) for t in cfg["spec"]["labels"]["safe"].strip("[]").split(",")]
    assert Fraction(lo) == Fraction(19.5) - xq[0] and Fraction(hi) == Fraction(20.5) - xq[0]
    x0 = [Fraction(v) for v in cfg["initial"]["x0"]]
    assert all(abs(x0[i] + xq[i] - 20) <= Fraction(1, 10 ** 15) for i in range(7))   # SReachTools' slice point


def test_bas7d_reduction_meets_remark_4_1_and_gives_independent_abstract_noise():
    
    cfg = compose_experiment("benchmarks/bas7d_sreachtools")
    game = game_from_config(cfg["model"])
    red = reduction_from_config(game, cfg["reduction"])
    assert max(red.residuals[k] for k in ("im AP", "A", "c")) <= 1e-12
    np.testing.assert_array_equal(red.P[:, 0], np.eye(7)[0])             # zone 1's noise direction is in im P
    cov = red.game_r.R @ red.game_r.R.T
    assert np.all(np.diag(cov) > 0) and not (cov - np.diag(np.diag(cov))).any()


def test_measured_notes_name_their_measurement_and_a_note_without_a_run_is_a_row(tmp_path):
    notes = load_notes()
    assert notes and all(n["measured_by"] for n in notes)
    rows = attach_notes([], [{"benchmark": "b", "variant": "v", "note": "x", "measured_by": "y"}])
    assert len(rows) == 1 and rows[0]["verdict"] == "not run" and rows[0]["tool"] == "repro"
    bad = tmp_path / "notes.yaml"
    bad.write_text(yaml.safe_dump({"notes": [{"benchmark": "b", "variant": "v", "note": "x"}]}))
    with pytest.raises(ConfigError):
        load_notes(bad)


def test_patrol_robot_move_box_lies_in_the_true_move_set():
    """Every corner of B·box (convex, inside the convex forward sector) is a move 10 u1 (cos u2, sin u2)."""
    model = compose_experiment("benchmarks/patrol_robot_disturbance")["model"]
    B = np.asarray(model["B"], float)
    lo, hi = model["U"]["lo"], model["U"]["hi"]
    for s in (lo[0], hi[0]):
        for t in (lo[1], hi[1]):
            v = B @ np.array([s, t])
            u1, u2 = np.hypot(*v) / 10.0, math.atan2(v[1], v[0])
            assert 0 < u1 <= 1 and -1 <= u2 <= 1
            np.testing.assert_allclose(10 * u1 * np.array([math.cos(u2), math.sin(u2)]), v, atol=1e-12)


def test_interval_iteration_brackets_and_lower_iterates_are_the_finite_horizon_values():
    from repro.core.synthesis import synthesize
    ab = tiny_quadrotor()
    spec = reach_avoid_spec(horizon=1)
    it = interval_iteration(ab, spec, 0.05, 0.0, threshold=1e-9, max_steps=40)
    assert np.all(it.lower <= it.upper + 1e-15) and it.gap >= 0
    finite = synthesize(ab, reach_avoid_spec(horizon=it.steps), 0.05, 0.0)
    np.testing.assert_allclose(it.lower, finite.V, atol=1e-13)
    more = interval_iteration(ab, spec, 0.05, 0.0, threshold=1e-9, max_steps=it.steps + 5)
    assert np.all(more.lower >= it.lower - 1e-15)        # nondecreasing
    assert np.all(more.upper <= it.upper + 1e-15)        # nonincreasing


def test_unbounded_violation_with_delta_is_refused():
    ab = tiny_quadrotor()
    with pytest.raises(ConfigError) as err:
        interval_iteration(ab, reach_avoid_spec(horizon=1, problem="violation"), 0.05, 0.01)
    assert err.value.key == "relation.delta"


def test_horizon_inf_for_a_safety_property_is_refused():
    cfg = compose_experiment("benchmarks/anaesthesia_fully_automated", FAST + ["spec.horizon=inf"])
    with pytest.raises(ConfigError) as err:
        resolve_horizon(cfg)
    assert err.value.key == "spec.horizon"
    assert is_unbounded("inf") and is_unbounded(float("inf")) and not is_unbounded(10)


def test_published_rows_all_have_a_source_and_a_row_without_is_refused(tmp_path):
    rows = load_published()
    assert rows and all(r["source"] for r in rows)
    assert len({r["benchmark"] for r in rows} | {"package_delivery", "anaesthesia"}) >= 6
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"rows": [{"benchmark": "x", "variant": "y", "tool": "z", "bound": 0.5}]}))
    with pytest.raises(ConfigError):
        load_published(bad)


def test_report_has_the_columns_our_rows_and_the_published_ones(tmp_path):
    records = {"bas4d_arch19": {"results": None, "error": "refused for the test", "experiment": "x", "wall_s": 1.0,
                                "run_dir": None}}
    paths = build_benchmarks_report(records, tmp_path, total_s=1.0)
    with open(paths["csv"]) as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0].keys()) == COLUMNS
    ours = [r for r in rows if r["tool"] == "repro" and r["verdict"] != "not run"]
    assert len(ours) == 1 and ours[0]["verdict"] == "no certificate"
    noted = [r for r in rows if r["verdict"] == "not run"]       # the notes of variants not in these records
    assert noted and all("(measured: " in r["note"] for r in noted)
    assert all(r["source"] for r in rows)
    assert "Where we fall short" in paths["md"].read_text()


def test_a_row_falls_short_on_a_missing_or_zero_bound_a_lower_bound_or_a_slower_time():
    ours = {"tool": "repro", "bound": 0.99}
    assert not falls_short({**ours, "verdict": "bound ≥ best published 0.9999; time < fastest published 5 s"})
    assert falls_short({**ours, "verdict": "bound < best published 0.9999; time < fastest published 5 s"})
    assert falls_short({**ours, "verdict": "bound ≥ best published 0.9; time ≥ fastest published 5 s"})
    assert falls_short({**ours, "bound": 0.0, "verdict": "no published bound"})
    assert falls_short({"tool": "repro", "bound": None, "verdict": "no certificate"})
    assert not falls_short({"tool": "SReachTools", "bound": None, "verdict": None})


def test_a_missing_published_file_is_refused_before_any_benchmark_runs(tmp_path, monkeypatch):
    """It was refused only after all ten child runs had finished (issue 34)."""
    import repro.tasks.runner as runner
    from repro.errors import ConfigError
    from repro.framework.build import compose_run

    ran = []
    monkeypatch.setattr(runner, "run_suite", lambda *a, **k: ran.append(1) or {})
    cfg = compose_run("benchmarks", ["tracking=none", f"report.published={tmp_path / 'missing.yaml'}",
                                     f"report.dir={tmp_path}"])
    with pytest.raises(ConfigError, match="do not exist") as err:
        runner.run_benchmarks(cfg, tmp_path)
    assert err.value.key == "report.published" and ran == []
