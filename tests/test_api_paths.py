"""Issue 34: ``Problem.to_config`` stays in its folder and writes the experiment that runs, ``Problem(...)``
refuses bad ``eps_range``/``settings`` naming them, and ``export_controller`` refuses bad paths and x0
naming them, keeps the whole file name, derives a valid C prefix, and writes its files together."""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import repro
from repro.core.models import Box
from repro.errors import ReproError
from repro.export.controller import c_identifier
from repro.framework.config import compose_experiment

GRID = dict(grid=dict(region=([-1.5], [1.5]), eta=0.05), inputs=dict(step=0.1, u_prime=([-0.5], [0.5])),
            disturbances=dict(step=0.05))


def tour(game_name: str = "tour", spec_name: str = "reach", horizon: int = 6, a: float = 0.9):
    game = repro.Game(A=[[a]], B=[[1.0]], C=[[1.0]], D=[[1.0]], E=[0.0], F=[0.0], R=[[0.1]],
                      U=Box([-1.0], [1.0]), W=Box([-0.05], [0.05]), name=game_name)
    spec = repro.Spec.from_config({
        "name": spec_name, "problem": "satisfaction", "horizon": horizon, "states": ["q0", "done", "trap"],
        "initial": "q0", "accepting": ["done"],
        "labels": {"lane": ["[-1.4, -0.2)", "(0.2, 1.4]"], "goal": "[-0.2, 0.2]", "out": "else"},
        "transitions": {"q0": {"lane": "q0", "goal": "done", "out": "trap"}, "done": "done", "trap": "trap"}})
    return game, spec


def problem_of(*args, **kwargs) -> repro.Problem:
    game, spec = tour(*args, **kwargs)
    return repro.Problem(game, spec, **GRID, x0=[1.0], eps_range=(0.01, 0.5))


@pytest.fixture(scope="module")
def problem():
    return problem_of()


@pytest.fixture(scope="module")
def solution(problem):
    return problem.solve()


def listing(folder: Path) -> dict[str, bytes | None]:
    """Every entry under ``folder`` (a file's bytes, a folder's None), symlinks not followed."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder)] = None
        for f in files:
            p = Path(root) / f
            out[os.path.relpath(p, folder)] = b"<link>" if p.is_symlink() else p.read_bytes()
    return out


def enospc_after(monkeypatch, n_ok: int) -> None:
    """``os.write`` fails with ENOSPC after ``n_ok`` calls (a disk that fills part-way)."""
    real, calls = os.write, [0]

    def write(fd, data):
        calls[0] += 1
        if calls[0] > n_ok:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(os, "write", write)


# ----------------------------------------------------------------------------- Problem(...) arguments
@pytest.mark.parametrize("eps_range", [(0.01, 0.5, 1.0), "ab", (0.1,), None, 0.1, (True, 2.0), (0.5, 0.01),
                                       (0.0, 1.0), (0.01, float("nan")), ("0.01", "0.5")])
def test_a_bad_eps_range_is_refused_naming_it(eps_range):
    game, spec = tour()
    with pytest.raises(ReproError) as err:
        repro.Problem(game, spec, **GRID, eps_range=eps_range)
    assert err.value.key == "eps_range" and err.value.fix


@pytest.mark.parametrize("settings", [[1, 2], "ab", 3, (("synthesis", {}),)])
def test_bad_settings_are_refused_naming_them(settings):
    game, spec = tour()
    with pytest.raises(ReproError) as err:
        repro.Problem(game, spec, **GRID, settings=settings)
    assert err.value.key == "settings" and err.value.fix


def test_a_list_eps_range_and_no_settings_are_fine():
    game, spec = tour()
    p = repro.Problem(game, spec, **GRID, eps_range=[0.01, 0.5], settings=None)
    assert p.eps_range == (0.01, 0.5) and p.verified


# ----------------------------------------------------------------------------- to_config
@pytest.mark.parametrize("game_name,spec_name,key", [("../../precious", "reach", "model.name"),
                                                     ("tour", "../../precious", "spec.name"),
                                                     ("a/b", "reach", "model.name"),
                                                     ("tour", "r ch", "spec.name")])
def test_to_config_refuses_a_game_or_spec_name_that_is_no_file_name(tmp_path, game_name, spec_name, key):
    folder = tmp_path / "a" / "b" / "run"
    folder.mkdir(parents=True)
    p = problem_of(game_name, spec_name)
    with pytest.raises(ReproError) as err:
        p.to_config(folder)
    assert err.value.key == key and err.value.fix
    assert listing(tmp_path) == {"a": None, "a/b": None, "a/b/run": None}


@pytest.mark.parametrize("name", ["../../precious", "/tmp/precious", "a/b", "..", ".hidden", "x" * 201, "naïve", "",
                                  "a..b"])
def test_to_config_refuses_a_name_that_is_no_file_name(tmp_path, problem, name):
    folder = tmp_path / "a" / "run"
    folder.mkdir(parents=True)
    with pytest.raises(ReproError) as err:
        problem.to_config(folder, name=name)
    assert err.value.key == "name" and err.value.fix
    assert listing(tmp_path) == {"a": None, "a/run": None}


def test_to_config_does_not_write_through_a_symlink(tmp_path, problem):
    target = tmp_path / "precious.txt"
    target.write_text("precious")
    (tmp_path / "run" / "model").mkdir(parents=True)
    (tmp_path / "run" / "model" / "tour_reach.yaml").symlink_to(target)
    with pytest.raises(ReproError) as err:
        problem.to_config(tmp_path / "run")
    assert err.value.key == "to_config.folder" and "symlink" in str(err.value)
    assert target.read_text() == "precious"
    assert listing(tmp_path / "run") == {"model": None, "model/tour_reach.yaml": b"<link>"}


def test_to_config_does_not_write_through_a_symlinked_group_folder(tmp_path, problem):
    outside = tmp_path / "outside"
    outside.mkdir()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "spec").symlink_to(outside)
    with pytest.raises(ReproError) as err:
        problem.to_config(tmp_path / "run")
    assert err.value.key == "to_config.folder"
    assert listing(outside) == {} and listing(tmp_path / "run") == {"spec": None}


def test_to_config_does_not_replace_another_problems_files_unless_told(tmp_path, problem):
    exp = problem.to_config(tmp_path)
    before = listing(tmp_path)
    assert problem.to_config(tmp_path) == exp and listing(tmp_path) == before     # the same problem again: fine
    other = problem_of(horizon=4)
    with pytest.raises(ReproError) as err:
        other.to_config(tmp_path)
    assert err.value.key == "to_config.folder" and "overwrite=True" in err.value.fix
    assert listing(tmp_path) == before
    assert other.to_config(tmp_path, overwrite=True) == exp
    assert yaml.safe_load((tmp_path / "spec" / "tour_reach.yaml").read_text())["horizon"] == 4


def test_to_config_on_a_full_disk_writes_none_of_its_files(tmp_path, problem, monkeypatch):
    enospc_after(monkeypatch, 2)        # model/ and spec/ fit, the rest does not
    with pytest.raises(ReproError) as err:
        problem.to_config(tmp_path / "run")
    monkeypatch.undo()
    assert err.value.key == "to_config.folder" and "disk is full" in str(err.value)
    assert not [k for k, v in listing(tmp_path / "run").items() if v is not None]     # no file, no temporary


def test_to_config_refuses_a_name_the_package_uses(tmp_path, problem):
    for name in ("quadrotor_psi2", "quadrotor", "psi3", "benchmarks"):
        with pytest.raises(ReproError) as err:
            problem.to_config(tmp_path, name=name)
        assert err.value.key == "name" and f"api_{name}" in err.value.fix
    assert listing(tmp_path) == {}


def test_to_config_of_a_package_name_writes_the_experiment_that_runs(tmp_path):
    """The issue's case, small: a problem whose default name is a package experiment's (quadrotor_psi2)
    runs as written from the command line, not as the package's experiment."""
    p = problem_of("quadrotor", "psi2", horizon=5, a=0.8)
    g = p.solve().guarantee_at([1.0])
    exp = p.to_config(tmp_path)
    name = exp.stem
    assert name == "api_quadrotor_psi2" and exp == tmp_path / "experiment" / f"{name}.yaml"
    cfg = compose_experiment(name, [f"hydra.searchpath=[file://{tmp_path}]"])
    assert cfg["spec"]["horizon"] == 5 and cfg["name"] == name and cfg["model"]["A"] == [[0.8]]
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "repro", "--config-dir", str(tmp_path), f"experiment={name}",
                           "tracking=none", "validation.enabled=false", "cache.enabled=false",
                           f"hydra.run.dir={out}"], capture_output=True, text=True, timeout=600,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    assert res["experiment"] == name and res["guarantee"] == pytest.approx(g, abs=1e-12)


# ----------------------------------------------------------------------------- export_controller
@pytest.mark.parametrize("case", ["dot", "empty", "root", "folder", "trailing_slash", "parent_is_file", "long",
                                  "long_folder", "int", "bytes", "none"])
def test_export_refuses_a_path_that_is_no_file_stem_and_writes_nothing(tmp_path, solution, case, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    (work / "afile").write_text("x")
    monkeypatch.chdir(work)
    path = {"dot": ".", "empty": "", "root": "/", "folder": str(work), "trailing_slash": str(work / "sub") + "/",
            "parent_is_file": str(work / "afile" / "ctrl"), "long": str(work / ("c" * 300)), "int": 3,
            "bytes": b"ctrl", "none": None, "long_folder": str(work / ("d" * 300) / "ctrl")}[case]
    before = listing(tmp_path)
    with pytest.raises(ReproError) as err:
        solution.export_controller(path)
    assert err.value.key == "path" and err.value.fix
    assert listing(tmp_path) == before


def test_export_to_a_folder_that_cannot_be_written_is_refused(tmp_path, solution, monkeypatch):
    import tempfile

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)      # as a read-only folder does to a non-root user
    with pytest.raises(ReproError) as err:
        solution.export_controller(tmp_path / "ctrl")
    assert err.value.key == "path" and "Permission denied" in str(err.value)
    assert listing(tmp_path) == {}


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_export_to_a_read_only_folder_is_refused(tmp_path, solution):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(ReproError) as err:
            solution.export_controller(folder / "ctrl")
        assert err.value.key == "path"
    finally:
        folder.chmod(0o755)
    assert listing(folder) == {}


def test_export_keeps_the_whole_file_name(tmp_path, solution):
    one = solution.export_controller(tmp_path / "model.v1")
    two = solution.export_controller(tmp_path / "model.v2", x0=[0.5])
    assert one.files["tables"] == tmp_path / "model.v1.npz" and two.files["certificate"] == tmp_path / "model.v2.json"
    assert sorted(listing(tmp_path)) == sorted(f"model.v{i}.{s}" for i in (1, 2) for s in ("npz", "py", "json"))
    assert json.loads((tmp_path / "model.v1.json").read_text())["guarantee"]["x0"] == [1.0]
    assert json.loads((tmp_path / "model.v2.json").read_text())["guarantee"]["x0"] == [0.5]
    # a suffix of the export's own files is still dropped
    assert solution.export_controller(tmp_path / "ctrl.json").files["tables"] == tmp_path / "ctrl.npz"


@pytest.mark.parametrize("x0", ["abc", float("nan"), [float("nan")], [[1.0, 0.5]], [5.0], {"x": 1.0}, [1.0, 0.5]])
def test_export_refuses_a_bad_x0_naming_the_initial_state(tmp_path, solution, x0):
    with pytest.raises(ReproError) as err:
        solution.export_controller(tmp_path / "ctrl", x0=x0)
    assert err.value.key == "initial.x0" and err.value.fix
    assert listing(tmp_path) == {}


def test_a_full_disk_during_an_export_leaves_the_previous_export_whole(tmp_path, solution, monkeypatch):
    solution.export_controller(tmp_path / "ctrl", x0=[1.0])
    before = listing(tmp_path)
    enospc_after(monkeypatch, 1)        # the tables fit, the module and the certificate do not
    with pytest.raises(ReproError) as err:
        solution.export_controller(tmp_path / "ctrl", x0=[0.5])
    monkeypatch.undo()
    assert err.value.key == "path" and "disk is full" in str(err.value)
    assert listing(tmp_path) == before          # ctrl.npz and ctrl.json still certify the same x0, no temporaries
    with __import__("numpy").load(tmp_path / "ctrl.npz") as z:
        inner = json.loads(str(z["certificate"]))
    assert inner["guarantee"]["x0"] == json.loads((tmp_path / "ctrl.json").read_text())["guarantee"]["x0"] == [1.0]


C_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def test_a_non_ascii_name_gets_a_valid_distinct_c_prefix(tmp_path, solution):
    names = ["контроллер", "控制器控制器控制器控", "ĉontrol", "ctrl-é", "_hidden", "__x"]
    prefixes = [c_identifier(n) for n in names]
    assert all(C_IDENT.fullmatch(p) for p in prefixes), prefixes          # no leading underscore: not reserved
    assert len(set(prefixes)) == len(prefixes)
    assert c_identifier("абвгд") != c_identifier("еёжзи")              # same length: no clash at link time
    assert c_identifier("my-ctrl.v2") == "my_ctrl_v2" and c_identifier("9lives") == "c_9lives"
    out = solution.export_controller(tmp_path / "контроллер", format="c")
    header = out.files["header"].read_text()
    assert f"#define {prefixes[0].upper()}_H" in header and "______" not in header
