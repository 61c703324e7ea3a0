"""Issue 26, part 2: the refined controller leaves the tool (npz + numpy-only module, C99) and keeps its certificate.

Each export is checked against ``RefinedController.step`` on 10 000 steps of random closed-loop
trajectories, bit for bit: inputs, cells of x̂ (φ included), DFA states, the relation test and
the initial cell.  The cases are two coarse canonical systems: the running example (3-D, sin,
reduced to 1-D: P, G, Q and the coupling through R̂_r) and the quadrotor ψ3 (2-D grid, linear).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import venv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import repro
from repro.core.controller import RefinedController
from repro.errors import ConfigError, RelationError
from repro.export.controller import c_double, c_identifier
from repro.framework.io import json_default

N_STEPS = 10_000
CASES = {"running_example": ("running_example_psi", ["spec.horizon=8"]),
         "quadrotor": ("quadrotor_psi3", ["spec.horizon=5"])}


_BUILT: dict[str, tuple] = {}


def build_case(key: str) -> tuple:
    """(key, problem, solution, reference run) of a case, built once per test session."""
    if key not in _BUILT:
        name, overrides = CASES[key]
        problem = repro.Problem.from_experiment(name, overrides=["tracking=none", *overrides])
        solution = problem.solve()
        _BUILT[key] = key, problem, solution, reference_run(problem, solution, seed=len(key))
    return _BUILT[key]


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    return build_case(request.param)


def reference_run(problem, solution, seed: int) -> dict[str, np.ndarray]:
    """10 000 steps of closed-loop trajectories of RefinedController.step, with every input and output kept.

    A third of the trajectories get 4× the noise (they leave the grid: the φ fallback), every
    tenth starts at φ (cell −1); x0 is spread around the experiment's x0.
    """
    game = problem.game
    ctrl = RefinedController(game, problem.abstraction, problem.spec, problem.relation, solution.result,
                             problem.reduction)
    H = ctrl.horizon
    n_traj = N_STEPS // H
    rng = np.random.default_rng(seed)
    spread = 0.05 * (problem.abstraction.grid.box.hi - problem.abstraction.grid.box.lo).max()
    cells0, x0s = np.empty(n_traj, np.int64), np.empty((n_traj, game.s))
    xs, ws = np.empty((n_traj, H, game.s)), np.zeros((n_traj, H, game.p))
    us, cells, qs = np.empty((n_traj, H, game.m)), np.empty((n_traj, H), np.int64), np.empty((n_traj, H), np.int64)
    related = np.empty((n_traj, H), bool)
    initial = np.empty(n_traj, np.int64)
    for t in range(n_traj):
        x = np.asarray(problem.x0, float) + spread * rng.standard_normal(game.s)
        u = np.zeros(game.m)
        initial[t] = ctrl.initial_cell(x)
        cells0[t] = -1 if t % 10 == 0 else initial[t]
        x0s[t] = x
        ctrl.reset(x, int(cells0[t]))
        w = None
        for k in range(H):
            if k > 0:
                w = rng.uniform(game.W.lo, game.W.hi)
                x = game.step(x, u, w, (4.0 if t % 3 == 0 else 1.0) * rng.standard_normal(game.d))
                ws[t, k] = w
            u = ctrl.step(x, w)
            xs[t, k], us[t, k] = x, u
            cells[t, k], qs[t, k] = ctrl.memory["cell"], ctrl.memory["q"]
            related[t, k] = ctrl.related(x, int(cells[t, k]))
    return dict(cells0=cells0, x0=x0s, x=xs, w=ws, u=us, cell=cells, q=qs, related=related, initial=initial)


def assert_bits_equal(a, b):
    a, b = np.ascontiguousarray(a, float), np.ascontiguousarray(b, float)
    assert a.shape == b.shape
    np.testing.assert_array_equal(a.view(np.uint64), b.view(np.uint64))


def test_reference_runs_cover_every_branch(case):
    """The 10 000 steps visit φ (fallback), cells, several DFA states and inputs: the comparisons below bite."""
    _, problem, _, ref = case
    assert ref["u"].shape[0] * ref["u"].shape[1] >= N_STEPS - problem.spec.horizon
    assert (ref["cell"] < 0).mean() > 0.05 and (ref["cell"] >= 0).mean() > 0.3
    assert len(np.unique(ref["q"])) >= 2 and len(np.unique(ref["u"].round(12))) > 20
    assert ref["related"].any() and not ref["related"].all()


def load_module(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_runtime(ctrl, ref) -> dict[str, np.ndarray]:
    """Replay the reference trajectories through an ExportedController."""
    out = {k: np.empty_like(ref[k]) for k in ("u", "cell", "q", "related", "initial")}
    for t in range(ref["x"].shape[0]):
        out["initial"][t] = ctrl.initial_cell(ref["x0"][t])
        ctrl.reset(ref["x0"][t], int(ref["cells0"][t]))
        for k in range(ref["x"].shape[1]):
            x = ref["x"][t, k]
            out["u"][t, k] = ctrl.step(x, ref["w"][t, k] if k else None)
            out["cell"][t, k], out["q"][t, k] = ctrl.memory["cell"], ctrl.memory["q"]
            out["related"][t, k] = ctrl.related(x, int(out["cell"][t, k]))
    return out


def test_npz_module_matches_step_bit_for_bit(case, tmp_path):
    name, problem, solution, ref = case
    export = solution.export_controller(tmp_path / "ctrl", format="npz")
    assert set(export.files) == {"tables", "module", "certificate"}
    module = load_module(export.files["module"])
    ctrl = module.ExportedController()                       # the .npz beside the module
    got = run_runtime(ctrl, ref)
    assert_bits_equal(got["u"], ref["u"])
    for key in ("cell", "q", "related", "initial"):
        np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
    ctrl.reset(ref["x0"][0])
    for k in range(ctrl.horizon):
        ctrl.step(ref["x"][0, k], ref["w"][0, k] if k else None)
    with pytest.raises(IndexError):
        ctrl.step(ref["x"][0, 0], ref["w"][0, 1])


def test_certificate_carries_what_the_guarantee_depends_on(case, tmp_path):
    _, problem, solution, _ = case
    export = solution.export_controller(tmp_path / "ctrl.npz")          # a suffix is dropped
    cert = json.loads((tmp_path / "ctrl.json").read_text())
    assert cert == json.loads(json.dumps(export.certificate, default=json_default))
    rel = problem.relation
    assert cert["verified"] is True and cert["relation"]["verification"]["valid"] is True
    assert cert["epsilon"] == rel.epsilon and cert["delta"] == rel.delta
    np.testing.assert_array_equal(cert["relation"]["M"], rel.M)
    np.testing.assert_array_equal(cert["relation"]["K"], rel.K)
    assert cert["guarantee"]["x0"] == list(problem.x0)
    assert cert["guarantee"]["guarantee"] == solution.guarantee_at(problem.x0)
    assert cert["grid"]["shape"] == list(problem.abstraction.grid.shape)
    assert cert["spec"]["horizon"] == problem.spec.horizon and cert["spec"]["dfa"]["states"] == list(problem.spec.dfa.states)
    with np.load(tmp_path / "ctrl.npz", allow_pickle=False) as z:       # plain arrays only
        assert json.loads(str(z["certificate"])) == cert
        np.testing.assert_array_equal(z["policy"], solution.policy)


DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "ctrl.h"

/* in: per trajectory cell0, x0[S], then (w[P], x[S]) for k = 1..n-1; out: per step u[M], cell, q, rc, related */
int main(int argc, char **argv)
{
    FILE *in, *out;
    long t, k, n_traj, n_steps;
    ctrl_state st;
    double x[CTRL_S], w[CTRL_P], u[CTRL_M], cell0, rec[CTRL_M + 4], ic;
    int j, rc;
    if (argc == 2) {
        fputs(ctrl_certificate(), stdout);
        return 0;
    }
    if (ctrl_check_tables() != CTRL_OK)     /* the tables are the certified ones (their SHA-256) */
        return 6;
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    n_traj = atol(argv[3]);
    n_steps = atol(argv[4]);
    if (!in || !out)
        return 3;
    for (t = 0; t < n_traj; ++t) {
        if (fread(&cell0, sizeof(double), 1, in) != 1 || fread(x, sizeof(double), CTRL_S, in) != CTRL_S)
            return 4;
        ic = (double)ctrl_initial_cell(x);
        fwrite(&ic, sizeof(double), 1, out);
        ctrl_reset(&st, x, (int64_t)cell0);
        for (k = 0; k < n_steps; ++k) {
            if (k > 0 && (fread(w, sizeof(double), CTRL_P, in) != CTRL_P
                          || fread(x, sizeof(double), CTRL_S, in) != CTRL_S))
                return 4;
            rc = ctrl_step(&st, x, k > 0 ? w : NULL, u);
            for (j = 0; j < CTRL_M; ++j)
                rec[j] = u[j];
            rec[CTRL_M] = (double)st.cell;
            rec[CTRL_M + 1] = (double)st.q;
            rec[CTRL_M + 2] = (double)rc;
            rec[CTRL_M + 3] = (double)ctrl_related(x, st.cell);
            fwrite(rec, sizeof(double), CTRL_M + 4, out);
        }
        if (ctrl_step(&st, x, w, u) != CTRL_PAST_HORIZON)
            return 5;
    }
    fclose(out);
    return 0;
}
"""

#: The flags of the issue, plus -O2 (as a build would), -Wextra -pedantic (stricter) and
#: -ffp-contract=off (a*b + c rounded twice, as numba computes it: no fused multiply-add).
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-ffp-contract=off"]


def c_compiler() -> str:
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        if os.environ.get("CI"):
            pytest.fail("CI: no C compiler (cc) on this machine; .ci/run installs gcc")
        pytest.skip("no C compiler (cc, gcc or clang) on this machine: the C export cannot be compiled here")
    return cc


def test_c_export_compiles_and_matches_step_bit_for_bit(case, tmp_path):
    name, problem, solution, ref = case
    cc = c_compiler()
    export = solution.export_controller(tmp_path / "ctrl", format="c")
    assert set(export.files) == {"source", "header", "certificate"}
    src = export.files["source"].read_text()
    assert "malloc" not in src and "static const double plant_A[" in src and src.count("\nint ctrl_step(") == 1
    # the flags alone
    proc = subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-c", "ctrl.c", "-o", "plain.o"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    (tmp_path / "driver.c").write_text(DRIVER)
    proc = subprocess.run([cc, *CFLAGS, "ctrl.c", "driver.c", "-o", "driver", "-lm"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    n_traj, H = ref["x"].shape[:2]
    stream = []
    for t in range(n_traj):
        stream += [[float(ref["cells0"][t])], ref["x0"][t]]
        for k in range(1, H):
            stream += [ref["w"][t, k], ref["x"][t, k]]
    np.concatenate(stream).astype("<f8").tofile(tmp_path / "in.bin")
    proc = subprocess.run(["./driver", "in.bin", "out.bin", str(n_traj), str(H)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    m = problem.game.m
    raw = np.fromfile(tmp_path / "out.bin", "<f8").reshape(n_traj, 1 + H * (m + 4))
    np.testing.assert_array_equal(raw[:, 0].astype(np.int64), ref["initial"])
    rec = raw[:, 1:].reshape(n_traj, H, m + 4)
    assert_bits_equal(rec[..., :m], ref["u"])
    np.testing.assert_array_equal(rec[..., m].astype(np.int64), ref["cell"])
    np.testing.assert_array_equal(rec[..., m + 1].astype(np.int64), ref["q"])
    np.testing.assert_array_equal(rec[..., m + 3].astype(bool), ref["related"])
    U = problem.game.U
    fault = np.any((ref["u"] < U.lo - 1e-9) | (ref["u"] > U.hi + 1e-9), axis=-1)
    np.testing.assert_array_equal(rec[..., m + 2], fault.astype(float))
    # the certificate, from the compiled program
    cert = subprocess.run(["./driver", "cert"], cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    assert json.loads(cert) == json.loads(export.files["certificate"].read_text())


def test_python_module_runs_with_numpy_alone_in_a_fresh_venv(tmp_path):
    """A new virtual environment holding numpy only (linked in from this one: offline) runs the exported module."""
    name, problem, solution, ref = build_case("running_example")
    export = solution.export_controller(tmp_path / "out" / "ctrl", format="npz")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False, system_site_packages=False, symlinks=True).create(env_dir)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(python), "-I", "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               capture_output=True, text=True, check=True).stdout.strip())
    numpy_home = Path(np.__file__).resolve().parent.parent
    for entry in sorted(numpy_home.glob("numpy*")):          # numpy, numpy.libs, numpy-<v>.dist-info
        (site / entry.name).symlink_to(entry, target_is_directory=entry.is_dir())
    n = 40
    np.savez(tmp_path / "ref.npz", **{k: v[:n] for k, v in ref.items()})
    script = tmp_path / "replay.py"
    script.write_text(REPLAY)
    proc = subprocess.run([str(python), "-I", "-B", str(script), str(export.files["module"]), str(tmp_path)],
                          capture_output=True, text=True, timeout=120, env={"PATH": os.environ.get("PATH", "")})
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"importable": ["numpy"], "guarantee": export.certificate["guarantee"]["guarantee"]}
    with np.load(tmp_path / "got.npz") as got:
        assert_bits_equal(got["u"], ref["u"][:n])
        np.testing.assert_array_equal(got["cell"], ref["cell"][:n])
    # and the module's command line prints the certificate
    proc = subprocess.run([str(python), "-I", "-B", str(export.files["module"])], capture_output=True, text=True,
                          timeout=60, env={"PATH": os.environ.get("PATH", "")})
    assert proc.returncode == 0 and json.loads(proc.stdout)["epsilon"] == problem.relation.epsilon


REPLAY = r"""
import importlib.util, json, sys
from pathlib import Path

import numpy as np

importable = [m for m in ("numpy", "repro", "numba", "scipy", "pandas") if importlib.util.find_spec(m)]
spec = importlib.util.spec_from_file_location("ctrl", sys.argv[1])
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
ctrl = mod.ExportedController()
work = Path(sys.argv[2])
with np.load(work / "ref.npz") as ref:
    ref = dict(ref)
u, cell = np.empty_like(ref["u"]), np.empty_like(ref["cell"])
for t in range(ref["x"].shape[0]):
    ctrl.reset(ref["x0"][t], int(ref["cells0"][t]))
    for k in range(ref["x"].shape[1]):
        u[t, k] = ctrl.step(ref["x"][t, k], ref["w"][t, k] if k else None)
        cell[t, k] = ctrl.memory["cell"]
np.savez(work / "got.npz", u=u, cell=cell)
print(json.dumps({"importable": importable, "guarantee": ctrl.certificate["guarantee"]["guarantee"]}))
"""


# ----------------------------------------------------------------------------- refusals
def test_an_unverified_relation_is_not_exported(tmp_path):
    from repro.framework.testing import counterexample

    game, reduction, relation, abstraction, spec = counterexample(horizon=5)
    with pytest.warns(UserWarning):
        problem = repro.Problem(game=game, spec=spec, abstraction=abstraction, reduction=reduction,
                                relation=replace(relation, epsilon=0.2, verification=None), x0=np.zeros(1),
                                allow_unverified=True)
    assert not problem.verified
    solution = problem.solve()
    for fmt in ("npz", "c"):
        with pytest.raises(RelationError, match=r"\[relation\].*does not verify.*Fix:"):
            solution.export_controller(tmp_path / "ctrl", format=fmt)
    assert not list(tmp_path.iterdir())


def test_bad_format_and_missing_x0_are_refused(tmp_path):
    from repro.framework.testing import counterexample

    game, reduction, relation, abstraction, spec = counterexample(horizon=5)
    solution = repro.Problem(game=game, spec=spec, abstraction=abstraction, reduction=reduction,
                             relation=relation).solve()
    with pytest.raises(ConfigError, match=r"\[format\].*'xml'.*Fix: use one of \['npz', 'c'\]"):
        solution.export_controller(tmp_path / "ctrl", format="xml")
    with pytest.raises(ConfigError, match=r"\[initial.x0\].*Fix: pass x0"):
        solution.export_controller(tmp_path / "ctrl")
    export = solution.export_controller(tmp_path / "ctrl", x0=[0.0])
    assert export.certificate["guarantee"]["x0"] == [0.0]


def test_c_literals_are_exact():
    for v in (0.1, -0.0, 1e-300, 5e-324, 2.0 ** 60, -3.25):
        assert float.fromhex(c_double(v)) == v and np.signbit(float.fromhex(c_double(v))) == np.signbit(v)
    assert c_double(float("inf")) == "INFINITY" and c_double(-float("inf")) == "(-INFINITY)"
    assert c_identifier("my-ctrl.v2") == "my_ctrl_v2" and c_identifier("9lives") == "c_9lives"
