"""Formula specs through the command line: the README's worked example and exit 2 on a bad formula."""

import json
import subprocess
import sys

import pytest


def run_cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "repro", *args, "tracking=none"], cwd=cwd, capture_output=True,
                          text=True, timeout=600)


def test_worked_example_prints_the_dfa_and_the_guarantee(tmp_path):
    out = tmp_path / "run"
    proc = run_cli(["experiment=quadrotor_psi3", "spec=reach_avoid", "validation.enabled=false",
                    f"hydra.run.dir={out}"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert ("DFA: 4 states, 3 letters (minimal), F = good prefixes, from the formula 'safe U (goal & X goal)'"
            in proc.stdout)
    assert "P_f ≥" in proc.stdout
    res = json.loads((out / "results.json").read_text())
    assert res["spec"] == "reach_avoid" and res["sizes"]["dfa_states"] == 4 and res["sizes"]["dfa_letters"] == 3
    assert res["dfa"]["formula"] == "safe U (goal & X goal)"
    assert res["dfa"]["letters"] == {"{goal,safe}": ["[-0.4, 0.4]"], "{safe}": ["[-0.8, -0.4)", "(0.4, 0.8]"],
                                     "{}": ["(-inf, -0.8)", "(0.8, inf)"]}
    assert 0.0 < res["guarantee"] <= 1.0
    assert (out / "dfa.dot").read_text().startswith('digraph "reach_avoid"')


@pytest.mark.parametrize("override,key,message", [
    ("spec.formula='safe U )goal'", "spec.formula", "at column 8"),
    ("spec.formula='goal & !safe'", "spec.formula", "is unsatisfiable"),
    ("spec.atoms.goal='[0.4, -0.4]'", "spec.atoms.goal", "is empty"),
])
def test_bad_formula_exits_2_with_the_key(override, key, message, tmp_path):
    proc = run_cli(["experiment=quadrotor_psi3", "spec=reach_avoid", override, "validation.enabled=false",
                    f"hydra.run.dir={tmp_path / 'bad'}"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert f"[{key}]" in proc.stderr and message in proc.stderr and "Traceback" not in proc.stderr


def test_report_draws_each_dfa(tmp_path):
    from repro.framework.build import spec_from_config
    from repro.report.paper import build_report
    from repro.spec.dfa_ops import dfa_record

    small = spec_from_config(dict(name="reach_avoid", problem="satisfaction", horizon=5, formula="safe U goal",
                                  atoms={"goal": "[-0.3, 0.3]", "safe": "[-0.8, 0.8]"}))
    large = spec_from_config(dict(name="big", problem="satisfaction", horizon=5, formula="F[40,40] goal",
                                  atoms={"goal": "[-0.3, 0.3]"}))
    records = {name: {"results": {"spec": s.name, "dfa": dfa_record(s)}, "run_dir": None}
               for name, s in (("small", small), ("large", large))}
    paths = build_report(records, tmp_path)
    md = paths["md"].read_text()
    assert "## Specifications: the DFAs" in md and "from the formula `safe U goal`" in md
    assert (tmp_path / "figures" / "small_dfa.png").stat().st_size > 1000
    assert (tmp_path / "figures" / "small_dfa.dot").read_text().count("->") == 1 + 5   # start arrow + 5 edges
    assert not (tmp_path / "figures" / "large_dfa.png").exists() and "Too many states" in md
