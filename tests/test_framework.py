"""The framework: configs compose and validate, user YAML experiments, sweeps, MLflow, reports."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from repro.errors import ConfigError
from repro.framework.build import abstraction_from_config, game_from_config, reduction_from_config
from repro.framework.config import validate
from repro.spec.automata import Spec

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "src" / "repro" / "conf"
EXPERIMENTS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))
SYNTHESIS = ["quadrotor_psi1", "quadrotor_psi2", "quadrotor_psi3", "running_example_psi"]


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_composes_validates_and_instantiates(name, compose_config):
    cfg = compose_config([f"experiment={name}"])
    validate(cfg)
    if (cfg.get("task") or "synthesis") != "synthesis":
        return
    game = game_from_config(cfg.model)
    red = reduction_from_config(game, cfg.reduction)
    spec = Spec.from_config(cfg.spec, output_dim=game.q)
    ab = abstraction_from_config(red.game_r, cfg.abstraction)
    assert ab.grid.size > 0 and spec.horizon > 0 and game.s == np.size(cfg.initial.x0)
    assert spec.labelling.q == game.q


@pytest.mark.parametrize("override,key", [
    ("+model.foo=1", "model.foo"),
    ("+bar=1", "bar"),
])
def test_schema_refuses_unknown_keys(override, key, compose_config):
    cfg = compose_config(["experiment=quadrotor_psi1", override])
    with pytest.raises(ConfigError) as err:
        validate(cfg)
    assert err.value.key == key


def test_wrong_nonlinearity_is_refused_by_the_model(compose_config):
    """A float is a valid string for OmegaConf, so the schema lets it through; the model refuses it."""
    cfg = compose_config(["experiment=quadrotor_psi1", "model.nonlinearity=1.5"])
    validate(cfg)
    with pytest.raises(ConfigError) as err:
        game_from_config(cfg.model)
    assert err.value.key == "model.nonlinearity" and "unknown nonlinearity '1.5'" in str(err.value)
    assert game_from_config(compose_config(["experiment=quadrotor_psi1"]).model).nonlinearity == "zero"


def claim_rows(md: str) -> dict[str, dict[str, str]]:
    """The rows of the report's claim tables (header ``| id | what | … | status |``), by id."""
    rows, header = {}, None
    for line in md.splitlines():
        if not line.startswith("|"):
            header = None
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if cells and cells[0] == "id":
            header = cells
        elif header and not set(line) <= set("|-") and len(cells) == len(header):
            rows[cells[0]] = dict(zip(header[1:], cells[1:]))
    return rows


def cli(args, cwd, env):
    return subprocess.run([sys.executable, "-m", "repro", *args], cwd=cwd, capture_output=True,
                          text=True, env=env, timeout=900)


def test_user_experiment_in_own_folder(tmp_path):
    """The README's worked example: a new model and spec written in YAML only."""
    env = dict(os.environ)
    proc = cli(["--config-dir", str(ROOT / "examples" / "user_config"), "experiment=lane_keeping",
                "tracking=none", "spec.horizon=5", "validation.n_runs=2000", f"hydra.run.dir={tmp_path / 'run'}"],
               tmp_path, env)
    assert proc.returncode == 0, proc.stderr
    res = json.loads((tmp_path / "run" / "results.json").read_text())
    assert res["experiment"] == "lane_keeping" and res["relation"]["source"] == "sdp"
    assert res["relation"]["verification"]["valid"] is True
    assert res["empirical"]["ci_high"] >= res["guarantee"]


def test_sweep_tracking_and_report(tmp_path):
    """A miniature sweep of every synthesis experiment, tracked in sqlite, then the report."""
    import mlflow

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri)
    proc = cli(["-m", f"experiment={','.join(SYNTHESIS)}", "spec.horizon=2", "validation.n_runs=500",
                "executor.backend=serial",   # no process pool inside each sweep job (nested pools on 2 cores)
                "validation.latency_steps=10", f"hydra.sweep.dir={tmp_path / 'sweep'}"], tmp_path, env)
    assert proc.returncode == 0, proc.stderr
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(experiment_names=["repro"])
    parents = runs[runs["tags.mlflow.parentRunId"].isna()]
    children = runs[runs["tags.mlflow.parentRunId"].notna()]
    assert len(parents) == 1 and len(children) == len(SYNTHESIS)
    assert set(children["tags.repro.experiment"]) == set(SYNTHESIS)
    assert (children["status"] == "FINISHED").all()
    assert children["metrics.P_f"].between(0, 1).all() and "params.spec.horizon" in children
    client = mlflow.tracking.MlflowClient()
    names = {a.path for a in client.list_artifacts(children.iloc[0]["run_id"])}
    assert {"results.json", "values.npz", "policy.npz", ".hydra"} <= names
    # a refused run is tracked as FAILED with its message
    bad = cli(["experiment=quadrotor_psi3", "initial.x0=[9.0,9.0]", "validation.n_runs=10",
               f"hydra.run.dir={tmp_path / 'bad'}"], tmp_path, env)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    runs = mlflow.search_runs(experiment_names=["repro"])
    failed = runs[runs["status"] == "FAILED"]
    assert len(failed) == 1 and "initial" in failed.iloc[0]["tags.error"]
    # the report reads the tracked runs back
    rep = subprocess.run([sys.executable, "-m", "repro.report", "--out", str(tmp_path / "reports"),
                          "--claims", str(ROOT / "src" / "repro" / "data" / "claims.yaml")],
                         cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert rep.returncode == 0, rep.stderr
    md = (tmp_path / "reports" / "paper_reproduction.md").read_text()
    assert "## Table 2" in md
    rows = claim_rows(md)
    # state counts do not depend on the horizon: they reproduce; H = 2 guarantees do not
    for exp, name, states in (("quadrotor_psi1", "ψ1", 3501), ("quadrotor_psi2", "ψ2", 7501),
                              ("quadrotor_psi3", "ψ3", 4401), ("running_example_psi", "ψ", 101)):
        key = "T2.psi.states" if name == "ψ" else f"T2.psi{name[-1]}.states"
        assert rows[key] == {"what": f"\\|X̂\\| for {name}", "experiment": exp, "paper": str(states),
                             "reproduced": str(states), "check": "approx ± 0", "status": "pass"}, rows[key]
    psi3 = children[children["tags.repro.experiment"] == "quadrotor_psi3"].iloc[0]
    # "P_f for ψ3 (%)": the row holds percentages (issue 26), the check reads the fraction
    from repro.report.html import percent_value
    assert rows["T4.psi3.Pf"]["reproduced"] == percent_value(psi3["metrics.P_f"]) and rows["T4.psi3.Pf"]["paper"] == "98.750"
    assert psi3["metrics.P_f"] < 0.9875 - 0.001 and rows["T4.psi3.Pf"]["status"] == "FAIL"
    assert rows["T5.psi1.eta1"]["status"] == "not run"           # compare_grid_bound was not swept
    counts = {k: sum(r["status"] == k for r in rows.values()) for k in ("pass", "FAIL", "not run")}
    assert f"**{counts['pass']} claims pass, {counts['FAIL']} fail, {counts['not run']} not run**" in md
    assert "- **T4.psi3.Pf**" in md                              # listed among the disagreements
    assert (tmp_path / "reports" / "paper_reproduction.html").exists()
    assert (tmp_path / "reports" / "figures" / "quadrotor_psi1_values.png").exists()


def test_paper_task_in_miniature(compose_config, tmp_path, monkeypatch):
    """experiment=paper: sub-experiments as child runs, then the report (miniature)."""
    import mlflow

    from repro.tasks.runner import run as run_experiment

    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    cfg = compose_config(["experiment=paper", "experiments=[quadrotor_psi3,compare_haesaert]",
                          'overrides=["validation.n_runs=300","spec.horizon=3","validation.latency_steps=10"]',
                          f"report.dir={tmp_path / 'reports'}"])
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("repro")
    with mlflow.start_run(run_name="paper"):
        res = run_experiment(cfg, tmp_path / "run")
    assert res["experiments"] == ["quadrotor_psi3", "compare_haesaert"]
    md = (tmp_path / "reports" / "paper_reproduction.md").read_text()
    assert "Figure 9" in md and "quadrotor_psi3" in md
    assert (tmp_path / "run" / "compare_haesaert" / "comparison.csv").exists()
    runs = mlflow.search_runs(experiment_names=["repro"])
    assert runs["tags.mlflow.parentRunId"].notna().sum() == 2
