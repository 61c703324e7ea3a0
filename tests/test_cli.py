"""The command line: results.json and values.npz as documented, clear errors, wheel install."""

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from repro.framework.build import abstraction_from_config, box_from_config, game_from_config

ROOT = Path(__file__).resolve().parents[1]
RESULT_KEYS = {"experiment", "problem", "x0", "x0_hat", "q0_bar", "epsilon", "delta", "value",
               "guarantee", "guarantee_best", "sizes", "memory_gib", "timings_s", "relation"}


def run_cli(args, cwd, python=sys.executable, env=None):
    return subprocess.run([python, "-m", "repro", *args], cwd=cwd, capture_output=True, text=True,
                          env=env, timeout=600)


def check_outputs(run_dir: Path):
    res = json.loads((run_dir / "results.json").read_text())
    assert RESULT_KEYS <= set(res)
    assert set(res["sizes"]) >= {"states", "inputs", "adversary_inputs", "dfa_states", "horizon"}
    assert set(res["memory_gib"]) >= {"dense_kernel", "policy", "peak_rss"}
    assert set(res["relation"]) >= {"M", "K", "L", "epsilon", "delta", "kappa"}
    assert res["guarantee"] == pytest.approx(res["value"])            # ψ3 is a satisfaction problem
    vals = np.load(run_dir / "values.npz")
    assert vals["V"].shape == (6, 80, 55) and vals["V_phi"].shape == (6,)
    assert vals["Q"].tolist() == ["q0", "q1", "q2", "q3", "q4", "q5"]
    np.testing.assert_allclose(vals["centers_0"][[0, -1]], [-0.79, 0.79])
    np.testing.assert_allclose(vals["centers_1"][[0, -1]], [-0.54, 0.54])
    # V at the abstract initial state is the reported value (axis i = coordinate i, cells increasing)
    idx = tuple(int(np.argmin(np.abs(vals[f"centers_{i}"] - res["x0_hat"][i]))) for i in range(2))
    q = vals["Q"].tolist().index(res["q0_bar"])
    assert vals["V"][(q, *idx)] == res["value"]
    # F (q4) is worth 1, the trap q5 (F unreachable) 0, everywhere and at φ
    assert np.all(vals["V"][4] == 1.0) and vals["V_phi"][4] == 1.0
    assert np.all(vals["V"][5] == 0.0) and vals["V_phi"][5] == 0.0
    assert np.all((vals["V"] >= 0) & (vals["V"] <= 1)) and np.any((vals["V"] > 0.01) & (vals["V"] < 0.99))
    return res


def test_main_command_writes_the_contract(tmp_path):
    out = tmp_path / "run"
    proc = run_cli(["experiment=quadrotor_psi3", "spec.horizon=3", "validation.n_runs=2000", f"hydra.run.dir={out}"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "P_f ≥" in proc.stdout
    res = check_outputs(out)
    assert res["experiment"] == "quadrotor_psi3" and res["q0_bar"] == "q0"
    # the written V is the synthesis of the composed problem, axes as documented
    from hydra import compose, initialize_config_module

    from repro.core.synthesis import synthesize
    from repro.spec.automata import Spec
    with initialize_config_module("repro.conf", version_base="1.3"):
        cfg = compose("config", overrides=["experiment=quadrotor_psi3", "spec.horizon=3"])
    ab = abstraction_from_config(game_from_config(cfg.model), cfg.abstraction,
                                 box_from_config(cfg.abstraction.u_prime))
    syn = synthesize(ab, Spec.from_config(cfg.spec), res["epsilon"], res["delta"], progress=False)
    vals = np.load(out / "values.npz")
    np.testing.assert_allclose(vals["V"], syn.V.reshape(vals["V"].shape), atol=1e-15, rtol=0)
    emp = res["empirical"]
    assert set(emp) >= {"p", "ci_low", "ci_high", "n_runs", "adversary", "breaches_per_step",
                        "input_faults", "step_latency_ms"}
    assert emp["n_runs"] == 2000 and emp["ci_low"] <= emp["p"] <= emp["ci_high"]
    assert (out / "trajectories.png").stat().st_size > 0


def test_user_error_exits_2_without_traceback(tmp_path):
    proc = run_cli(["experiment=quadrotor_psi3", "initial.x0=[5.0,5.0]", "initial.x0_hat=null",
                    f"hydra.run.dir={tmp_path / 'bad'}"], cwd=tmp_path)
    assert proc.returncode == 2
    assert "initial.x0" in proc.stderr and "Traceback" not in proc.stderr


def test_built_wheel_runs_from_a_fresh_venv(tmp_path):
    """The wheel carries the configs; run it from a venv outside the source tree."""
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-w", str(wheels), str(ROOT)], check=True, capture_output=True, timeout=600)
    wheel = next(wheels.glob("repro-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--target", site, str(wheel)],
                   check=True, capture_output=True, timeout=600)
    # dependencies come from the test environment; repro itself only from the wheel
    env = dict(os.environ, PYTHONPATH=sysconfig.get_paths()["purelib"])
    where = subprocess.run([str(py), "-c", "import repro; print(repro.__file__)"], env=env,
                           cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    assert where.startswith(site), where
    out = tmp_path / "wheel_run"
    proc = run_cli(["experiment=quadrotor_psi3", "spec.horizon=3", "validation.n_runs=2000", f"hydra.run.dir={out}"],
                   cwd=tmp_path, python=str(py), env=env)
    assert proc.returncode == 0, proc.stderr
    check_outputs(out)


@pytest.mark.parametrize("code,status,stderr", [(None, 0, ""), (3, 3, ""), ("refused: why", 1, "refused: why\n")])
def test_leaving_without_teardown_keeps_status_output_and_atexit(tmp_path, code, status, stderr):
    """``python -m repro`` ends with os._exit after the run (issue 25: the interpreter's teardown took
    ~1 s): the exit status and message of ``sys.exit``, buffered stdout and the atexit callbacks
    (log files, MLflow's run end) are as with an ordinary exit."""
    marker = tmp_path / "atexit.txt"
    script = f"""
import atexit, sys
import repro.__main__ as cli
atexit.register(lambda: open({str(marker)!r}, "w").write("ran"))
CODE = {code!r}
def fake_main():
    sys.stdout.write("buffered, no newline")
    if CODE is not None:
        sys.exit(CODE)
cli.main = fake_main
cli.run_and_leave()
print("not reached")
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert (proc.returncode, proc.stdout, proc.stderr) == (status, "buffered, no newline", stderr)
    assert marker.read_text() == "ran"


@pytest.mark.parametrize("overrides", [["experiment=quadrotor_psi3"],
                                       ["experiment=quadrotor_psi3", "hydra.mode=MULTIRUN"],
                                       ["experiment=quadrotor_psi1", "hydra.mode=RUN"]])
def test_precheck_mode_is_hydras_and_saves_its_composition(monkeypatch, overrides):
    """Issue 25: Hydra composes the whole config once only to read ``hydra.mode``; the command line
    answers it from the pre-check's composition of the same overrides, and that answer is the one
    Hydra's own ``get_mode`` gives.  Other overrides still go to Hydra's ``get_mode``."""
    from hydra import initialize_config_module
    from hydra._internal.hydra import Hydra
    from hydra.core.global_hydra import GlobalHydra

    from repro import __main__ as cli

    original = Hydra.get_mode
    monkeypatch.setattr(Hydra, "get_mode", original)                 # restored after the test
    with initialize_config_module("repro.conf", version_base="1.3"):
        hydras = original(GlobalHydra.instance().hydra, "config", list(overrides))
    try:
        precheck_mode = cli._mode_of(cli._compose(list(overrides), []))
    finally:
        GlobalHydra.instance().clear()
    assert precheck_mode == hydras

    monkeypatch.setattr(cli, "_PRECHECKED_MODE", (list(overrides), precheck_mode))
    cli.reuse_precheck_mode()
    cli.reuse_precheck_mode()                                        # patched once, not wrapped twice

    class NoComposition:
        def compose_config(self, **kwargs):
            raise AssertionError("composed again")

    assert Hydra.get_mode(NoComposition(), "config", list(overrides)) == hydras
    asked = []

    class Composes:
        def compose_config(self, **kwargs):
            asked.append(kwargs["overrides"])
            raise RuntimeError("no config here")                       # get_mode answers None

    assert Hydra.get_mode(Composes(), "config", ["experiment=quadrotor_psi1"]) is None
    assert Hydra.get_mode(Composes(), "other", list(overrides)) is None
    assert asked == [["experiment=quadrotor_psi1"], list(overrides)]
