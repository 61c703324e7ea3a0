"""Miniature runs of the comparison experiments (Sections 6.3 and 6.4)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from repro.tasks.comparisons import (
    GRID_BOUND_COLUMNS,
    HAESAERT_COLUMNS,
    experiment_groups,
    run_compare_grid_bound,
    run_compare_haesaert,
)
from repro.tasks.runner import run as run_experiment


def read_csv(path):
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return rows, list(rows[0].keys()) if rows else []


def test_compare_haesaert_miniature(compose_config, tmp_path):
    cfg = compose_config(["experiment=compare_haesaert", "comparison.x_tilde.n=11", "spec.horizon=25"])
    res = run_experiment(cfg, tmp_path)            # dispatched through the pipeline's task table
    rows, cols = read_csv(tmp_path / "comparison.csv")
    assert cols[:4] == ["x_tilde", "ours", "haesaert", "sound"] and set(HAESAERT_COLUMNS) <= set(cols)
    assert len(rows) == 11
    x = np.array([float(r["x_tilde"]) for r in rows])
    np.testing.assert_allclose(x, np.linspace(-5, 5, 11))
    np.testing.assert_allclose([float(r["y0"]) for r in rows], 0.1 * (10 + x))
    ours = np.array([float(r["ours"]) for r in rows])
    hs = np.array([float(r["haesaert"]) for r in rows])
    assert np.all(np.isfinite(ours)) and np.all(np.isfinite(hs))
    assert np.all(ours >= hs) and np.all((0 <= hs) & (ours <= 1))
    assert all(r["q0_bar"] == "q0" for r in rows)                 # y0 ∈ [0.5, 1.5] is labelled p1
    assert res["ours_ge_haesaert_everywhere"] and res["min_gap_all_states"] >= -1e-12
    # the sound operator max(0, ΣVT̂ − δ) is Haesaert's operator up to the start state (here equal),
    # strictly below the paper's (1 − δ)ΣVT̂, which needs Assumption 5.2
    sound = np.array([float(r["sound"]) for r in rows])
    # … apart from the rounding charge the sound operator takes each step (≤ 1e-10 over this horizon)
    assert np.all(hs - sound >= -1e-12) and np.all(hs - sound <= 1e-9)
    assert np.all(sound < ours - 0.01)
    assert rec_relation_repaired(tmp_path)
    assert res["gap"]["min"] == pytest.approx((ours - hs).min())
    assert res["gap"]["min"] <= res["gap"]["mean"] <= res["gap"]["max"]
    assert (tmp_path / "comparison.png").stat().st_size > 0
    rec = json.loads((tmp_path / "results.json").read_text())
    assert rec["horizon"] == 25 and rec["relation"]["source"] == "paper_comparison"
    assert any("gap" in line for line in res["summary"])


def rec_relation_repaired(run_dir) -> bool:
    """The printed comparison relation (M indefinite) is repaired with a shift t·I, then verifies."""
    rec = json.loads((run_dir / "results.json").read_text())
    rep = rec["relation"]["repair"]
    ver = rec["relation"]["verification"]
    return (not rep["printed_valid"] and "M_positive_definite" in rep["printed_failed"]
            and 5.8e-5 < rep["M_shift"] < 1e-3 and rep["M_scale"] == 1.0 and ver["valid"]
            and rep["epsilon"] == rep["epsilon_printed"] == 0.2466)


def test_compare_haesaert_sdp_relation(compose_config):
    cfg = compose_config(["experiment=compare_haesaert", "relation=sdp", "comparison.x_tilde.n=3",
                          "spec.horizon=10", "relation.n_kappa=6", "relation.n_refine=2"])
    res = run_compare_haesaert(cfg, None)
    assert res["relation"]["source"] != "paper_comparison" and res["delta"] == pytest.approx(0.1)
    ours = np.array([r["ours"] for r in res["rows"]])
    hs = np.array([r["haesaert"] for r in res["rows"]])
    ok = np.isfinite(ours)
    assert ok.any() and np.all(ours[ok] >= hs[ok])


def test_experiment_groups_reads_paper_settings():
    run = experiment_groups("quadrotor_psi2")
    assert run.spec.name == "psi2" and run.abstraction.region["lo"] == [-1.0, -0.75]
    assert run.relation.epsilon == 0.2911 and run.initial.x0_hat == [0.59, 0.10]


def test_compare_grid_bound_miniature(compose_config, tmp_path):
    cfg = compose_config(["experiment=compare_grid_bound", "comparison.horizon=4", "validation.n_runs=300",
                          "validation.latency_steps=0", "validation.block_size=100",
                          "executor.backend=serial"])
    res = run_compare_grid_bound(cfg, tmp_path)
    rows, cols = read_csv(tmp_path / "comparison.csv")
    assert cols == list(GRID_BOUND_COLUMNS)
    assert [r["property"] for r in rows] == ["psi1", "psi2", "psi3"]
    for r in rows:
        assert float(r["e"]) > 1 and float(r["e_global"]) > float(r["e"])
        assert float(r["eta_required_1"]) > 0 and float(r["memory_gib_required"]) > 0
    for r in rows[:2]:
        p_hat, lo, hi = float(r["p_hat"]), float(r["grid_lower"]), float(r["grid_upper"])
        assert 0 <= p_hat <= 1 and (lo, hi) == (0.0, 1.0)           # e > 1: the interval is vacuous
        assert 0 <= float(r["ours"]) <= p_hat + 1e-12             # the DP (ε = δ = 0) dominates ours
        assert 0 <= float(r["p_emp_grid"]) <= 1 and 0 <= float(r["p_emp_ours"]) <= 1
    assert all(math.isnan(float(rows[2][k])) for k in ("p_hat", "grid_lower", "grid_upper", "ours",
                                                       "p_emp_grid", "p_emp_ours"))
    # e is linear in the horizon: the H = 4 rows are the paper's e scaled by 4 / H
    e_paper = {"psi1": (3.586e4, 1200), "psi2": (4.356e3, 100), "psi3": (1.345e3, 40)}
    for r in rows:
        e, H = e_paper[r["property"]]
        assert float(r["e"]) == pytest.approx(e * 4 / H, rel=1e-3)
    assert res["rows"][0]["mc_ours"]["n_runs"] == 300
    assert json.loads((tmp_path / "results.json").read_text())["task"] == "compare_grid_bound"


def test_cli_compare_haesaert(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "repro", "experiment=compare_haesaert", "spec.horizon=5",
                           "comparison.x_tilde.n=3", "tracking.enabled=false", f"hydra.run.dir={out}"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "gap ours − Haesaert" in proc.stdout
    assert (out / "comparison.csv").exists() and (out / "comparison.png").exists()
