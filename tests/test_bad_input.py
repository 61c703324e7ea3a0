"""Every bad input through the command line: exit 2, a message naming the key, no traceback,
the MLflow run FAILED with that message, and nothing tracked or cached lost."""

import json
import os
import subprocess
import sys

import pytest

PSI3 = ["experiment=quadrotor_psi3", "spec.horizon=2", "validation.n_runs=200"]
#: case → (arguments, the key the message names in brackets, a phrase of the message)
BAD = {
    "non-total DFA": (PSI3 + ["~spec.transitions.q1"], "spec.transitions",
                      "the DFA is not total: no transition for [('q1', 'p1')"),
    "non-deterministic DFA": (PSI3 + ["spec.transitions.q0.p1=[q0,q1]"], "spec.transitions.q0.p1",
                              "goes to several states ['q0', 'q1']"),
    "overlapping labels": (PSI3 + ["spec.labels.p1='[-0.2, 0.2]'"], "spec.labels", "letters ['p1', 'p2'] overlap"),
    "labels leave outputs uncovered": (PSI3 + ["spec.labels.p4='(0.9, inf)'"], "spec.labels",
                                       "no letter labels the outputs (-inf, -0.8)"),
    "image conditions violated": (["experiment=running_example_psi", "validation.n_runs=200",
                                   "model.B=[[1.0,0,0],[0,0,0],[0,0,0]]"], "reduction.P",
                                  "image condition im AP ⊆ im P + im B of Remark 4.1 fails"),
    "unstabilisable pair": (PSI3 + ["relation=sdp", "abstraction.u_prime={lo:[-0.12],hi:[0.12]}",
                                    "model.B=[[0.0],[0.0]]"], "model.B", "is not stabilisable for b′ = 0"),
    "grid step does not divide region": (PSI3 + ["abstraction.eta=[0.03,0.02]"], "abstraction.eta",
                                         "step 0.03 does not divide the interval [-0.8, 0.8]"),
    "x0 outside the region": (PSI3 + ["initial.x0=[5.0,5.0]", "initial.x0_hat=null"], "initial.x0",
                              "lies outside the region of interest"),
    "x0 related to no abstract state": (PSI3 + ["initial.x0_hat=[0.5,0.3]"], "initial.x0_hat",
                                        "x0 is not related to the abstract state"),
    "infeasible relation search": (PSI3 + ["relation=sdp", "abstraction.u_prime={lo:[-0.24],hi:[0.24]}",
                                           "relation.eps_range=[0.01,0.02]"], "relation.eps_range",
                                   "Algorithm 1 found no κ ∈ grid and ε ∈ [0.01, 0.02]"),
    "relation does not verify and cannot be repaired": (PSI3 + ["relation.M=[[0.885,0.2747],[0.2747,0.196]]"],
                                                         "relation", "M_succeq_CtC (-0.275)"),
    "delta not a probability": (PSI3 + ["relation.delta=1.5"], "relation.delta",
                                "δ = 1.5 is not a probability in [0, 1)"),
    "M not symmetric": (PSI3 + ["relation.M=[[1.7699,0.5494],[0.5,0.392]]"], "relation.M",
                        "M is not symmetric (max |M − Mᵀ| = 0.0494)"),
    "kappa not below 1": (PSI3 + ["relation.kappa=1.5"], "relation.kappa", "κ = 1.5 is not in [0, 1)"),
    "R_w fails: eps_tilde below the covering radius": (PSI3 + ["abstraction.w.eta=[0.6]", "relation.eps_tilde=0"],
                                                        "relation", "R_w_covering (-0.3)"),
    "slope bounds do not hold": (["experiment=running_example_psi", "validation.n_runs=200",
                                  "model.slope_bounds=[0,0.5]"], "model.slope_bounds",
                                 "slope bounds [0, 0.5] do not hold for φ = sin"),
    "literal chi-square reading beyond its range": (["experiment=running_example_psi", "validation.n_runs=200",
                                                     "relation.chi2_reading=literal", "relation.delta=0.4"],
                                                    "relation.chi2_reading",
                                                    "the literal chi-square reading c = χ⁻¹_1(1−δ) = 0.7083 is below"),
    "unknown Bellman operator": (PSI3 + ["synthesis.operator=optimistic"], "synthesis.operator",
                                 "unknown Bellman operator 'optimistic'"),
    "unknown config key": (PSI3 + ["+model.gain=3"], "model.gain", "Key 'gain' not in 'ModelSchema'"),
    "wrong type": (PSI3 + ["validation.n_runs=many"], "validation.n_runs",
                   "Value 'many' of type 'str' could not be converted to Integer"),
    "unknown experiment": (["experiment=quadrotor_psi9"], "experiment", "Could not find 'experiment/quadrotor_psi9'"),
}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """One MLflow store and cache for the whole module, with one good run already in it."""
    root = tmp_path_factory.mktemp("bad")
    env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{root / 'mlflow.db'}",
               REPRO_CACHE_DIR=str(root / "cache"))
    good = subprocess.run([sys.executable, "-m", "repro", *PSI3, f"hydra.run.dir={root / 'good'}"],
                          cwd=root, env=env, capture_output=True, text=True, timeout=600)
    assert good.returncode == 0, good.stderr
    cache = {p: p.read_bytes() for p in (root / "cache").rglob("*.npz")}
    assert cache
    return root, env, cache


def run_in_process(args, root, env, monkeypatch, capsys) -> tuple[int, str]:
    """The console entry point (``repro …``) in this process: its exit status and stderr.

    A refusal happens before Hydra's app or in it; either way ``main`` exits through SystemExit,
    and the environment is read when it is used (``repro.base.environment``), so the module's store
    and cache apply.  One process for every case: seconds each instead of an interpreter start.
    """
    from repro.__main__ import main

    monkeypatch.chdir(root)
    for name in ("MLFLOW_TRACKING_URI", "REPRO_CACHE_DIR"):
        monkeypatch.setenv(name, env[name])
    monkeypatch.setattr(sys, "argv", ["repro", *args])
    capsys.readouterr()
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    return code, capsys.readouterr().err


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_refused_clearly(case, store, monkeypatch, capsys):
    root, env, _ = store
    args, key, phrase = BAD[case]
    code, err = run_in_process([*args, f"hydra.run.dir={root / case.replace(' ', '_').replace(':', '')}"], root, env,
                               monkeypatch, capsys)
    assert code == 2, (code, err[-2000:])
    assert "Traceback" not in err
    assert err.startswith(f"repro: error: [{key}] "), err
    assert phrase in err, err
    assert "Fix:" in err


def test_failures_tracked_and_nothing_lost(store):
    import mlflow

    root, env, cache = store
    mlflow.set_tracking_uri(env["MLFLOW_TRACKING_URI"])
    runs = mlflow.search_runs(experiment_names=["repro"])
    failed = runs[runs.status == "FAILED"]
    assert len(failed) >= len(BAD) - 1   # every refused run is tracked (order of tests aside)
    assert failed["tags.error"].str.contains("Fix:").all()
    finished = runs[runs.status == "FINISHED"]
    assert len(finished) == 1 and finished.iloc[0]["metrics.P_f"] >= 0
    for path, content in cache.items():
        assert path.read_bytes() == content


def test_corrupt_cache_entry_is_recomputed(store, tmp_path):
    """Eight changed bytes in a cache entry: set aside, recomputed, the same guarantee as before."""
    root, env, cache = store
    entry = next(p for p in cache if "synthesis" in str(p))
    data = bytearray(entry.read_bytes())
    data[len(data) // 2: len(data) // 2 + 8] = b"\xff" * 8
    entry.write_bytes(bytes(data))
    proc = subprocess.run([sys.executable, "-m", "repro", *PSI3, "tracking=none",
                           f"hydra.run.dir={tmp_path / 'again'}"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "set aside" in proc.stderr and "checksum" in proc.stderr
    assert list(entry.parent.glob(entry.name + ".corrupt-*"))
    assert entry.read_bytes() == cache[entry]                  # recomputed: the same bytes as the first run
    good = json.loads((root / "good" / "results.json").read_text())
    again = json.loads((tmp_path / "again" / "results.json").read_text())
    assert again["guarantee"] == good["guarantee"]


# ----------------------------------------------------------------------------- issue 22, in process
#: Cases refused before heavy work, run in process (a subprocess costs seconds each): case →
#: (overrides, the key named, a phrase of the message).  Each ended in a traceback or a message
#: without a "Fix:" part, or named another key, before issue 22.
RS = ["experiment=running_example_psi", "validation.n_runs=200", "tracking=none"]
FORMULA = ["experiment=quadrotor_psi3", "spec=reach_avoid", "spec.horizon=2", "tracking=none"]
IN_PROCESS = {
    "M_tilde = 0 (LinAlgError)": (PSI3 + ["relation.M_tilde=0"], "relation.M_tilde", "M̃ = 0 is not positive"),
    "M_tilde = -1 (LinAlgError)": (PSI3 + ["relation.M_tilde=-1"], "relation.M_tilde", "M̃ = -1 is not positive"),
    "M_tilde not symmetric": (PSI3 + ["relation.M_tilde=[[1,2],[3,4]]"], "relation.M_tilde", "shape (2, 2), expected (1, 1)"),
    "B = 1e308 names model.B, not reduction.P": (PSI3 + ["model.B=[[1e308],[0.49]]"], "model.B", "beyond ±1e+100"),
    "eta = 0": (PSI3 + ["abstraction.eta=[0,0.02]"], "abstraction.eta", "cell sizes must be positive"),
    "eta < 0": (PSI3 + ["abstraction.eta=-0.02"], "abstraction.eta", "cell sizes must be positive"),
    "H = 0": (PSI3 + ["spec.horizon=0"], "spec.horizon", "horizon must be at least 1"),
    "H = 0 of a formula spec": (FORMULA + ["spec.horizon=0"], "spec.horizon", "horizon must be at least 1"),
    "R = 1e15 I (numpy's _ArrayMemoryError)": (PSI3 + ["model.R=[[1e15,0],[0,1e15]]"], "model.R", "no kernel can hold"),
    "R = 1e20 I (OverflowError)": (PSI3 + ["model.R=[[1e20,0],[0,1e20]]"], "model.R", "no kernel can hold"),
    "R = 1e30 I (hung in the band truncation)": (PSI3 + ["model.R=[[1e30,0],[0,1e30]]"], "model.R",
                                                 "no kernel can hold"),
    "H = 2.5 (was truncated to 2)": (PSI3 + ["spec.horizon=2.5"], "spec.horizon", "a whole number of steps, got 2.5"),
    "H = true (was 1)": (PSI3 + ["spec.horizon=true"], "spec.horizon", "a whole number of steps, got True"),
    "H = 6.9 of a formula spec": (FORMULA + ["spec.horizon=6.9"], "spec.horizon", "a whole number of steps, got 6.9"),
    "NaN in A": (PSI3 + ["model.A=[[nan,0.05],[0,1]]"], "model.A", "A has non-finite entries (A[0, 0] = nan)"),
    "n_runs = 0": (PSI3 + ["validation.n_runs=0"], "validation.n_runs", "must be an integer ≥ 1"),
    "seed < 0": (PSI3 + ["validation.seed=-1"], "validation.seed", "must be an integer ≥ 0"),
    "chunk_size = 0": (PSI3 + ["validation.chunk_size=0"], "validation.chunk_size", "must be an integer ≥ 1"),
    "reversed slope bounds": (RS + ["model.slope_bounds=[1,0]"], "model.slope_bounds", "have b_lo > b_hi"),
    "reversed eps_range": (PSI3 + ["relation=sdp", "relation.eps_range=[2,0.01]"], "relation.eps_range",
                           "eps_range [2, 0.01] is reversed"),
    "n_workers = 0": (PSI3 + ["executor=dask", "executor.n_workers=0"], "executor.n_workers", "must be at least 1"),
    "LTLf: 600 nested X (RecursionError)": (FORMULA + ["spec.formula='safe U " + "X " * 600 + "goal'"], "spec.formula",
                                            "nests 602 operators deep, more than 100"),
    "LTLf: 5000 conjuncts (RecursionError)": (FORMULA + ["spec.formula='" + " & ".join(["safe"] * 5000) + " & F goal'"],
                                              "spec.formula", "nests 5001 operators deep"),
    "LTLf: a chain of <-> (exponential)": (FORMULA + ["spec.formula='(" + " <-> ".join(["safe"] * 14) + ") & F goal'"],
                                           "spec.formula", "negation normal form has"),
}


@pytest.mark.parametrize("case", sorted(IN_PROCESS))
def test_refused_in_process_with_key_and_fix(case, compose_config):
    from repro.errors import ReproError
    from repro.tasks.runner import run as run_experiment

    overrides, key, phrase = IN_PROCESS[case]
    with pytest.raises(ReproError) as err:
        run_experiment(compose_config(overrides), None)
    assert err.value.key == key, err.value.describe()
    assert phrase in err.value.message, err.value.describe()
    assert err.value.fix, err.value.describe()


def test_translation_work_is_bounded(monkeypatch):
    """Long X / N chains and bounds nested in G make automata with very many states: the translation
    stops after ``MAX_WORK`` operations with a message naming spec.formula (here a small budget)."""
    from repro.errors import SpecError
    from repro.spec import ltlf

    monkeypatch.setattr(ltlf, "MAX_WORK", 2000)
    with pytest.raises(SpecError, match="more than 2,000 decision-diagram operations") as err:
        ltlf.spec_from_formula({"horizon": 5, "atoms": {"safe": "[-1, 1]", "goal": "[-0.2, 0.2]"},
                                "formula": "safe U " + "X " * 20 + "goal"}, 1, "satisfaction")
    assert err.value.key == "spec.formula" and err.value.fix


def test_x0_on_the_closed_boundary_is_inside(compose_config, tmp_path):
    """initial.x0 on the region's corners was refused as "outside the region" (round-off in the
    projection), from the CLI and from guarantee_at: a point on the closed boundary is inside."""
    import repro
    from repro.tasks.runner import run as run_experiment

    overrides = ["experiment=quadrotor_psi3", "spec.horizon=2", "validation.enabled=false", "tracking=none",
                 "initial.x0_hat=null"]
    res = run_experiment(compose_config(overrides + ["initial.x0=[-0.8,-0.55]"]), None)
    assert res["x0"] == [-0.8, -0.55] and res["guarantee"] is not None
    assert res["x0_hat"] == pytest.approx([-0.79, -0.54])                     # the corner cell
    problem = repro.Problem.from_experiment("quadrotor_psi3", ["spec.horizon=2", "initial.x0_hat=null"],
                                            cache_dir=tmp_path / "cache")
    solution = problem.solve()
    assert solution.guarantee_at([-0.8, -0.55]) == res["guarantee"]
    assert solution.guarantee_at([0.8, 0.55]) is not None                    # the upper corner too
