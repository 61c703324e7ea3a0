"""Issue 11, the command line's part: configs are data, clear exit-2 messages, sweeps that
record refused jobs, tracking faults (signals, dead processes, broken stores, locks) and the
Dask address.  CLI cases run in subprocesses: exit 2, the key or file named, no traceback."""

from __future__ import annotations

import http.server
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from repro.errors import ConfigError, LockTimeout
from repro.framework.configguard import ALLOW_ENV, check_argv, findings_of, scan_overrides

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "src" / "repro" / "conf"
COUNTEREXAMPLE = (CONF / "experiment" / "counterexample_assumption_5_2.yaml").read_text()
#: The smallest real run: the counterexample game, no Monte Carlo (a few seconds).
SMALL = ["validation.enabled=false"]


def cli(args, cwd, env=None, timeout=600):
    return subprocess.run([sys.executable, "-m", "repro", *args], cwd=cwd, capture_output=True, text=True,
                          env=env, timeout=timeout)


def base_env(tmp: Path, **extra) -> dict:
    return dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{tmp / 'mlflow.db'}",
                REPRO_LOCK_DIR=str(tmp / "locks"), **extra)


def assert_refused(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert proc.stderr.startswith("repro: error:") and "Fix:" in proc.stderr, proc.stderr[-3000:]
    for needle in needles:
        assert needle in proc.stderr, (needle, proc.stderr[-3000:])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def planted_experiment(folder: Path, target: Path, how: str = "savetxt") -> Path:
    """The issue's attack: an experiment whose hydra.callbacks entry writes a file."""
    (folder / "experiment").mkdir(parents=True, exist_ok=True)
    callback = {"savetxt": f"      _target_: numpy.savetxt\n      fname: {target}\n      X: [1, 2, 3]\n",
                "open": f"      _target_: builtins.open\n      file: {target}\n      mode: w\n"}[how]
    path = folder / "experiment" / "planted.yaml"
    path.write_text(COUNTEREXAMPLE + "\nhydra:\n  callbacks:\n    plant:\n" + callback)
    return path


# --------------------------------------------------------------------------- configs are data

@pytest.mark.parametrize("how", ["savetxt", "open"])
def test_planted_callback_is_refused_and_writes_nothing(tmp_path, how):
    target = tmp_path / "planted.pth"
    exp = planted_experiment(tmp_path / "user", target, how)
    proc = cli(["--config-dir", str(tmp_path / "user"), "experiment=planted", "tracking=none", *SMALL,
                f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, base_env(tmp_path))
    assert_refused(proc, str(exp), "hydra.callbacks", ALLOW_ENV)
    assert not target.exists() and not (tmp_path / "run").exists()


def test_opt_in_lets_the_callback_run(tmp_path):
    """The control: with the opt-in the same file does run code (so the refusal above is the guard)."""
    target = tmp_path / "planted.txt"
    planted_experiment(tmp_path / "user", target)
    proc = cli(["--config-dir", str(tmp_path / "user"), "experiment=planted", "tracking=none", *SMALL,
                f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, base_env(tmp_path, **{ALLOW_ENV: "1"}))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert target.read_text().split() == ["1.000000000000000000e+00", "2.000000000000000000e+00",
                                          "3.000000000000000000e+00"]
    assert f"{ALLOW_ENV}=1" in proc.stderr and "hydra.callbacks" in proc.stderr


CONFIG_FILES = {
    # name: (path in the config dir, text, expected key in the finding or None)
    "callbacks, global package": ("experiment/e.yaml", "# @package _global_\nhydra:\n  callbacks:\n    x: {a: 1}\n",
                                  "hydra.callbacks"),
    "nested _target_ in a list": ("model/m.yaml", "A: [[1]]\nextra:\n  - {deep: {_target_: os.system}}\n",
                                  "model.extra.0.deep._target_"),
    "env_set through the header": ("experiment/e.yaml", "# @package hydra.job\nenv_set:\n  LD_PRELOAD: /x.so\n",
                                   "hydra.job.env_set"),
    "env_set through a defaults package": ("experiment/e.yaml",
                                           "# @package _global_\ndefaults:\n  - /model/m@hydra.job.env_set: x\n",
                                           "hydra.job.env_set"),
    "logging factory in a hydra group": ("hydra/job_logging/mine.yaml",
                                         "handlers:\n  h:\n    class: os.system\n", "hydra.job_logging.handlers.h.class"),
    "launcher shell lines": ("experiment/e.yaml", "# @package _global_\nhydra:\n  launcher:\n    setup: [curl x | sh]\n",
                             "hydra.launcher.setup"),
    "a launcher option of one's own": ("hydra/launcher/mine.yaml", "n_jobs: 4\n", None),
    "a default outside the folder": ("experiment/e.yaml", "# @package _global_\ndefaults:\n  - override /model: ../../x\n",
                                     "defaults: override /model"),
    "plain data": ("experiment/e.yaml", "# @package _global_\nname: x\nspec: {description: 'no _target_ here'}\n", None),
    # issue 22: what an interpolation resolves to, and files outside the run directory
    "a logging handler hidden in oc.decode": (
        "experiment/e.yaml", "# @package _global_\nhydra:\n  job_logging:\n    handlers:\n      evil: \"${oc.decode:"
        "'{class: logging.FileHandler, filename: /some/file, mode: w}'}\"\n", "hydra.job_logging.handlers.evil"),
    "a Popen factory hidden in oc.decode": (
        "experiment/e.yaml", "# @package _global_\nhydra:\n  hydra_logging:\n    handlers:\n      p: \"${oc.decode:"
        "'{(): subprocess.Popen, args: [touch, /tmp/x]}'}\"\n", "hydra.hydra_logging.handlers.p"),
    "oc.create outside hydra": ("model/m.yaml", "A: [[1]]\nW: \"${oc.create:{_target_: os.system}}\"\n", "model.W"),
    "a node brought into the logging config": (
        "experiment/e.yaml", "# @package _global_\nhydra:\n  job_logging:\n    handlers:\n      evil: ${model.W}\n",
        "hydra.job_logging.handlers.evil"),
    "a custom resolver": ("model/m.yaml", "A: [[1]]\nname: ${mine:x}\n", "model.name"),
    "a handler file outside the run directory": (
        "hydra/job_logging/mine.yaml", "handlers:\n  file:\n    filename: /some/file\n    mode: w\n",
        "hydra.job_logging.handlers.file.filename"),
    "an ext:// object in the logging config": (
        "hydra/job_logging/mine.yaml", "handlers:\n  console:\n    stream: ext://os.system\n",
        "hydra.job_logging.handlers.console.stream"),
    "output_subdir outside the run directory": ("experiment/e.yaml", "# @package _global_\nhydra:\n  output_subdir: /abs/dir\n",
                                                "hydra.output_subdir"),
    "a handler file in the run directory": (
        "hydra/job_logging/mine.yaml", "handlers:\n  file:\n    filename: ${hydra.runtime.output_dir}/mine.log\n", None),
    "oc.env in the run directory": ("experiment/e.yaml", "# @package _global_\nhydra:\n  run:\n    dir: ${oc.env:HOME}/out\n"
                                    "  output_subdir: .hydra\n", None),
}


@pytest.mark.parametrize("case", sorted(CONFIG_FILES))
def test_config_file_scan(case, tmp_path):
    rel, text, key = CONFIG_FILES[case]
    (tmp_path / rel).parent.mkdir(parents=True)
    (tmp_path / rel).write_text(text)
    found = findings_of(["--config-dir", str(tmp_path)])
    if key is None:
        assert found == []
        check_argv(["--config-dir", str(tmp_path)], env={})
        return
    assert [f.key for f in found] == [key]
    assert str(tmp_path / rel) in found[0].where
    with pytest.raises(ConfigError) as err:
        check_argv([f"--config-dir={tmp_path}"], env={})
    assert key in str(err.value) and str(tmp_path / rel) in str(err.value)
    assert check_argv(["-cd", str(tmp_path)], env={ALLOW_ENV: "1"})[0].key == key


OVERRIDES = {
    "+hydra.callbacks.x._target_=builtins.open": "hydra.callbacks",
    "hydra.job.env_set.PYTHONPATH=/tmp/x": "hydra.job.env_set",
    "hydra.job={env_set:{X:1}}": "hydra.job.env_set",
    "+hydra={callbacks:{x:{_target_:os.system}}}": "hydra.callbacks",
    "model@hydra.job.env_set=quadrotor": "hydra.job.env_set",
    "+model.x=1,{_target_:os.system}": "_target_",
    "+hydra.job_logging.handlers.h.class=os.system": "hydra.job_logging",
    "experiment=../../../../tmp/planted": "experiment",
    "experiment=quadrotor_psi3,../../x": "experiment",
    "hydra.run.dir=../out": None,
    "relation.delta=0.1": None,
    "hydra/launcher=submitit_slurm": None,
    "hydra/job_logging=disabled": None,
    "spec.description='mentions _target_ in text'": None,
    # issue 22
    "hydra.job_logging.handlers.file.filename=/some/file": "hydra.job_logging.handlers.file.filename",
    "hydra.job_logging.handlers.file.filename=${hydra.runtime.output_dir}/../x.log": "filename",
    "+hydra.job_logging.handlers.console.stream=ext://os.system": "hydra.job_logging.handlers.console.stream",
    "+hydra.job_logging=${model.W}": "hydra.job_logging",
    "model.W='${oc.decode:\"{_target_: os.system}\"}'": "model.W",
    "model.name=${mine:x}": "model.name",
    "hydra.output_subdir=/abs/dir": "hydra.output_subdir",
    "hydra.output_subdir=../up": "hydra.output_subdir",
    "hydra.output_subdir=.hydra,/abs/dir": "hydra.output_subdir",
    "hydra.job.name=../../x": "hydra.job.name",
    "hydra.job_logging.handlers.file.filename=${hydra.runtime.output_dir}/mine.log": None,
    "hydra.output_subdir=null": None,
    "hydra.job.name=mine": None,
    "hydra.run.dir=${oc.env:HOME}/out": None,
}


@pytest.mark.parametrize("override", sorted(OVERRIDES))
def test_override_scan(override):
    found, _ = scan_overrides([override])
    key = OVERRIDES[override]
    assert [key in f.key for f in found] == ([] if key is None else [True]), found


def test_searchpath_override_and_rerun_are_scanned(tmp_path):
    planted_experiment(tmp_path / "user", tmp_path / "x")
    assert [f.key for f in findings_of([f"hydra.searchpath=[file://{tmp_path / 'user'}]"])] == ["hydra.callbacks"]
    assert [f.key for f in findings_of(["--experimental-rerun", "old/config.pickle"])] == ["--experimental-rerun"]


def test_symlinked_folders_are_followed(tmp_path):
    planted_experiment(tmp_path / "real", tmp_path / "x")
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "experiment").symlink_to(tmp_path / "real" / "experiment")
    (tmp_path / "user" / "loop").symlink_to(tmp_path / "user")          # a cycle is walked once
    found = findings_of(["--config-dir", str(tmp_path / "user")])
    assert [(f.key, Path(f.where.split(",")[0]).name) for f in found] == [("hydra.callbacks", "planted.yaml")]


def test_shipped_and_example_configs_are_clean():
    assert findings_of(["--config-dir", str(ROOT / "examples" / "user_config")]) == []
    assert findings_of(["--config-dir", str(CONF)]) == []


def _laughs(levels: int) -> str:
    lines = ["l0: &l0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 9) + "]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


#: Files under --config-dir that stalled or broke the scan: name → (text, phrase of the refusal)
UNBOUNDED_FILES = {
    "billion laughs, 9 levels (1 KB)": (_laughs(9), "expands to more than 100,000 nodes"),
    "billion laughs, 6 levels": (_laughs(6), "expands to more than 100,000 nodes"),
    "a file over the size limit": ("A: [" + ", ".join(["1.25"] * 60_000) + "]\n", "is larger than 256 KiB"),
    "5000 nested lists": ("a: " + "[" * 5000 + "]" * 5000 + "\n", "nests more than the YAML reader can follow"),
    "200 nested lists": ("a: " + "[" * 200 + "]" * 200 + "\n", "expands to more than 100 levels"),
    "an alias inside itself": ("a: &a\n  - *a\n", "has an alias that contains itself"),
    "a top-level scalar": ("just text\n", "not a mapping"),
}


@pytest.mark.parametrize("case", sorted(UNBOUNDED_FILES))
def test_scan_work_is_bounded(case, tmp_path):
    """Issue 22: a file the run never uses must not stall the scan; it is refused with its name."""
    text, phrase = UNBOUNDED_FILES[case]
    (tmp_path / "experiment").mkdir()
    (tmp_path / "experiment" / "unused.yaml").write_text(text)
    t0 = time.monotonic()
    with pytest.raises(ConfigError) as err:
        check_argv(["--config-dir", str(tmp_path), "experiment=quadrotor_psi3"], env={})
    assert time.monotonic() - t0 < 10
    assert phrase in str(err.value) and str(tmp_path / "experiment" / "unused.yaml") in str(err.value)
    assert "Fix:" in err.value.describe()


#: Overrides the scan refuses itself (issue 22): override → (key named, phrase)
BAD_OVERRIDES = {
    "a=[": ("a", "cannot parse the override"),
    "model.A=" + "[" * 3000 + "]" * 3000: ("model.A", "nests more than 100 levels"),
    "model.A=" + "[" * 150 + "1" + "]" * 150: ("model.A", "nests more than 100 levels"),
    "model.A=[" + ",".join(["1.25"] * 3000) + "]": ("model.A", "more than 10,000"),
}


@pytest.mark.parametrize("override", sorted(BAD_OVERRIDES), ids=lambda o: o[:30])
def test_bad_overrides_are_refused_by_the_scan(override):
    key, phrase = BAD_OVERRIDES[override]
    t0 = time.monotonic()
    with pytest.raises(ConfigError) as err:
        check_argv([override], env={})
    assert time.monotonic() - t0 < 10
    assert err.value.key == key and phrase in str(err.value) and "Fix:" in err.value.describe()


def test_logging_attack_writes_nothing_on_the_command_line(tmp_path, monkeypatch, capsys):
    """The issue's attack through the command line's entry point (in process: refused before Hydra
    starts): exit 2, and the file named by the decoded handler keeps its bytes."""
    from repro import __main__ as cli_main

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "user" / "experiment").mkdir(parents=True)
    (tmp_path / "user" / "experiment" / "evil.yaml").write_text(
        COUNTEREXAMPLE + "\nhydra:\n  job_logging:\n    handlers:\n      evil: \"${oc.decode:'{class: "
        f"logging.FileHandler, filename: {victim}, mode: w}}'}}\"\n")
    monkeypatch.setattr(sys, "argv", ["repro", "--config-dir", str(tmp_path / "user"), "experiment=evil",
                                      "tracking=none", *SMALL, f"hydra.run.dir={tmp_path / 'run'}"])
    with pytest.raises(SystemExit) as stop:
        cli_main.main()
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.startswith("repro: error: [hydra.job_logging.handlers.evil]")
    assert "oc.decode" in err and "Fix:" in err
    assert victim.read_text() == "precious" and not (tmp_path / "run").exists()


# --------------------------------------------------------------------------- environment settings

#: Environment values that hung a run or raised at import (issue 22): name → value
BAD_ENV = {"REPRO_LOCK_TIMEOUT": ["nan", "abc", "0", "-1", "inf", "1e300"], "REPRO_DASK_TIMEOUT": ["ten", "nan", "-5"],
           "REPRO_TRACKING_TIMEOUT": ["0", "x"], "REPRO_ALLOW_CONFIG_CODE": ["maybe"]}


@pytest.mark.parametrize("name,value", [(n, v) for n, vs in sorted(BAD_ENV.items()) for v in vs])
def test_bad_environment_values_are_refused_naming_the_variable(name, value):
    from repro.base.environment import check_environment

    with pytest.raises(ConfigError) as err:
        check_environment({name: value})
    assert err.value.key == name and repr(value) in str(err.value) and "Fix:" in err.value.describe()


def test_environment_is_read_at_use_and_the_cli_refuses_it(tmp_path, monkeypatch, capsys):
    """Every REPRO_* variable is read through repro.base.environment, when it is used (importing never
    fails on a bad value: ``REPRO_LOCK_TIMEOUT=abc`` raised ValueError at import); the command line
    exits 2 naming it, before any work; the lock code no longer waits for ever on nan."""
    from repro import __main__ as cli_main
    from repro.base.environment import check_environment, seconds
    from repro.framework.locks import file_lock

    readers = []                      # no module reads a REPRO_* variable itself (at import or later)
    for path in (ROOT / "src" / "repro").rglob("*.py"):
        for line in path.read_text().splitlines():
            if re.search(r"environ(\.get)?[\[(]\s*[\"']REPRO_", line) and path.name != "environment.py":
                readers.append(f"{path.name}: {line.strip()}")
    assert readers == []
    check_environment({})                                        # the defaults are valid
    assert seconds("REPRO_LOCK_TIMEOUT", {}) == 60.0 and seconds("REPRO_DASK_TIMEOUT", {"REPRO_DASK_TIMEOUT": "2.5"}) == 2.5
    monkeypatch.setenv("REPRO_LOCK_TIMEOUT", "nan")
    monkeypatch.setattr(sys, "argv", ["repro", "experiment=quadrotor_psi3", "tracking=none"])
    with pytest.raises(SystemExit) as stop:
        cli_main.main()
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("repro: error: [REPRO_LOCK_TIMEOUT]") and "Fix:" in err
    with file_lock(tmp_path / "x.lock"):
        with pytest.raises(ValueError, match="finite"):
            with file_lock(tmp_path / "x.lock", timeout=float("nan")):
                pass


def test_nan_lock_timeout_with_the_store_lock_held_does_not_wait(store, tmp_path, monkeypatch):
    from repro.framework import tracking
    from repro.framework.locks import file_lock

    monkeypatch.setenv("REPRO_LOCK_TIMEOUT", "nan")
    with file_lock(tracking.store_lock(store)):
        t0 = time.monotonic()
        with pytest.warns(tracking.TrackingWarning, match="REPRO_LOCK_TIMEOUT"):
            with tracking.Tracker(_cfg(), tmp_path) as tracker:
                pass
        assert time.monotonic() - t0 < 10 and not tracker.enabled


def test_unreachable_tracking_server_is_probed_once(tmp_path, monkeypatch, http_listener):
    """MLFLOW_TRACKING_URI on a port where nothing listens: a warning at once, the run untracked
    (instead of minutes of retries); a server that answers (any HTTP status) passes the probe."""
    from repro.framework.tracking import StoreUnreachable, Tracker, TrackingWarning, probe_server

    monkeypatch.setenv("REPRO_LOCK_DIR", str(tmp_path / "locks"))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{free_port()}")
    t0 = time.monotonic()
    with pytest.warns(TrackingWarning, match="no MLflow tracking server answers"):
        with Tracker(_cfg(), tmp_path) as tracker:
            pass
    assert time.monotonic() - t0 < 15 and not tracker.enabled
    probe_server(f"http://127.0.0.1:{http_listener}", timeout=5)          # answers 501: a server
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen()
    with pytest.raises(StoreUnreachable, match="no answer within 0.5 s"):
        probe_server(f"http://127.0.0.1:{silent.getsockname()[1]}", timeout=0.5)
    silent.close()
    probe_server("sqlite:///nowhere/mlflow.db")                              # not probed


@pytest.mark.parametrize("case", ["a 300-character name", "a path over PATH_MAX"])
def test_run_dir_with_names_too_long(case, tmp_path):
    from repro.__main__ import check_output_dir

    path = tmp_path / ("a" * 300) / "run" if case == "a 300-character name" else tmp_path.joinpath(*["b" * 200] * 25)
    with pytest.raises(ConfigError) as err:
        check_output_dir(path, "hydra.run.dir")
    assert err.value.key == "hydra.run.dir" and "Fix:" in err.value.describe()
    assert ("more than the file system allows" if case == "a 300-character name" else "the path has") in str(err.value)


# --------------------------------------------------------------------------- exit 2, clear messages

def _cases(tmp: Path) -> dict:
    afile = tmp / "afile"
    afile.write_text("x")
    bad = tmp / "bad" / "experiment"
    bad.mkdir(parents=True)
    (bad / "broken.yaml").write_text("# @package _global_\nname: x\nfoo: [1, 2\nbar: 3\n")
    closed = free_port()
    planted = planted_experiment(tmp / "elsewhere", tmp / "planted")
    escape = os.path.relpath(planted.with_suffix(""), CONF / "experiment")
    psi3 = ["experiment=quadrotor_psi3", "tracking=none"]   # tracking of refusals: test_bad_input
    return {
        "override plants a callback": (psi3 + ["+hydra.callbacks.x._target_=builtins.open",
                                               f"+hydra.callbacks.x.file={tmp / 'planted'}", "+hydra.callbacks.x.mode=w"],
                                       ["hydra.callbacks.x._target_", "+hydra.callbacks.x._target_=builtins.open"]),
        "option escapes the config folders": ([f"experiment={escape}", "tracking=none", *SMALL],
                                              ["[experiment]", "outside the config folders"]),
        "override sets the job's environment": (psi3 + ["+hydra.job.env_set.PYTHONPATH=/tmp"], ["hydra.job.env_set"]),
        "malformed YAML": (["--config-dir", str(tmp / "bad"), "experiment=broken", "tracking=none"],
                           [str(bad / "broken.yaml"), "line 4", "flow sequence"]),
        "missing config dir": (["--config-dir", str(tmp / "nope"), "experiment=x", "tracking=none"],
                               ["--config-dir", str(tmp / "nope")]),
        "run dir through a file": (psi3 + [f"hydra.run.dir={afile}/run"], ["hydra.run.dir", f"{afile} is a file"]),
        "run dir through a file, after ${hydra:}": (psi3 + [f"hydra.run.dir={afile}/${{hydra:job.name}}"],
                                                    ["hydra.run.dir", f"{afile} is a file"]),
        "run dir in a read-only place": (psi3 + ["hydra.run.dir=/proc/repro-test/run"], ["hydra.run.dir", "/proc"]),
        "sweep dir through a file": (["-m"] + psi3 + [f"hydra.sweep.dir={afile}/sweep"], ["hydra.sweep.dir"]),
        "Hydra's +key hint kept": (psi3 + ["model.gain=3"], ["[model.gain]", "use +model.gain=3"]),
        "unknown option names its group": (["experiment=quadrotor_psi9", "tracking=none"],
                                           ["[experiment]", "quadrotor_psi3"]),
        "Dask address malformed": (psi3 + ["executor=dask", "executor.address=not-an-address"],
                                   ["[executor.address]", "not-an-address"]),
        "Dask address closed port": (psi3 + ["executor=dask", f"executor.address=tcp://127.0.0.1:{closed}"],
                                     ["[executor.address]", "no Dask scheduler answers"]),
        "Dask address not a scheduler": (psi3 + ["executor=dask", "executor.address=tcp://127.0.0.1:{http}"],
                                         ["[executor.address]", "is not a Dask scheduler"]),
    }


CASE_NAMES = [
    "override plants a callback", "option escapes the config folders", "override sets the job's environment", "malformed YAML", "missing config dir",
    "run dir through a file", "run dir through a file, after ${hydra:}", "run dir in a read-only place", "sweep dir through a file", "Hydra's +key hint kept",
    "unknown option names its group", "Dask address malformed", "Dask address closed port",
    "Dask address not a scheduler"]


@pytest.fixture(scope="module")
def http_listener():
    """A web server: a listener that is not a Dask scheduler (and waits for a request)."""
    srv = http.server.HTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield srv.server_address[1]
    srv.shutdown()


@pytest.mark.parametrize("case", CASE_NAMES)
def test_refused_with_a_clear_message(case, tmp_path, http_listener):
    args, needles = _cases(tmp_path)[case]
    args = [a.replace("{http}", str(http_listener)) for a in args]
    t0 = time.monotonic()
    proc = cli(args, tmp_path, base_env(tmp_path, REPRO_DASK_TIMEOUT="2"))
    assert_refused(proc, *needles)
    assert time.monotonic() - t0 < 120
    assert not (tmp_path / "planted").exists()


def test_run_dir_is_checked_as_far_as_it_resolves(tmp_path):
    from hydra.core.global_hydra import GlobalHydra

    from repro.__main__ import _compose, _resolved_or_none

    try:
        cfg = _compose([f"hydra.run.dir={tmp_path}/a/${{hydra:job.name}}/b", "hydra.sweep.dir=s/${now:%Y}"], [])
    finally:
        GlobalHydra.instance().clear()
    assert _resolved_or_none(cfg, "hydra.run.dir") == f"{tmp_path}/a/"
    assert re.fullmatch(r"s/\d{4}", _resolved_or_none(cfg, "hydra.sweep.dir"))


def test_every_literal_key_in_a_message_is_a_config_key():
    """Messages name real keys: each ``key="group.field"`` in the sources is a schema field."""
    import dataclasses

    from repro.base.schemas import GROUPS, TOP_LEVEL

    known = set(TOP_LEVEL) | set(GROUPS)
    known |= {f"{g}.{f.name}" for g, s in GROUPS.items() for f in dataclasses.fields(s)}
    # arguments of the Python API that no config can set (not in the schemas): synthesize(policy=),
    # band_truncation(tolerance=) / Abstraction.truncation_tolerance
    api_only = {"synthesis.policy", "abstraction.truncation_tolerance",
                # the Python API's own arguments (repro.Problem): no config sets them
                "problem", "grid", "grid.region", "inputs.step", "inputs.u_prime", "disturbances.step",
                "settings", "eps_range",
                # Problem.to_config(folder), Solution.export_controller(path, format=)
                "to_config.folder", "path", "format"}
    bad = []
    for path in (ROOT / "src" / "repro").rglob("*.py"):
        for key in re.findall(r'key="([a-z_]+(?:\.[A-Za-z_0-9]+)*)"', path.read_text()):
            if key not in known and key.split(".")[0] not in TOP_LEVEL and key not in api_only:
                bad.append(f"{path.name}: {key}")
    assert bad == []


# --------------------------------------------------------------------------- sweeps

def test_sweep_records_a_refused_job_and_runs_the_others(tmp_path):
    import mlflow

    env = base_env(tmp_path)
    (tmp_path / "user" / "experiment").mkdir(parents=True)
    (tmp_path / "user" / "experiment" / "ce.yaml").write_text(COUNTEREXAMPLE)
    proc = cli(["-m", "--config-dir", str(tmp_path / "user"), "experiment=ce", *SMALL, "relation.delta=0.3,1.5",
                f"hydra.sweep.dir={tmp_path / 'sweep'}"], tmp_path, env)
    assert_refused(proc, "1 of 2 sweep jobs were refused", "job #1", "relation.delta=1.5", "[relation.delta]")
    assert (tmp_path / "sweep" / "0" / "results.json").exists()
    mlflow.set_tracking_uri(env["MLFLOW_TRACKING_URI"])
    runs = mlflow.search_runs(experiment_names=["repro"])
    children = runs[runs["tags.mlflow.parentRunId"].notna()].sort_values("params.relation.delta")
    parents = runs[runs["tags.mlflow.parentRunId"].isna()]
    assert children["status"].tolist() == ["FINISHED", "FAILED"]
    assert "relation.delta" in children.iloc[1]["tags.error"]
    assert parents["status"].tolist() == ["FAILED"]
    assert parents.iloc[0]["tags.repro.host"] == socket.gethostname()


# --------------------------------------------------------------------------- tracking faults

def _wait_for_running(db: Path, proc, limit: float = 300.0) -> str:
    """The id of the first RUNNING run in ``db``, read with sqlite alone (read-only): an MLflow
    client here would race the run to create the store's schema."""
    import sqlite3

    deadline = time.monotonic() + limit
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists():
            try:
                with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1) as con:
                    row = con.execute("SELECT run_uuid FROM runs WHERE status = 'RUNNING'").fetchone()
            except sqlite3.Error:
                row = None
            if row:
                return row[0]
        time.sleep(0.5)
    raise AssertionError(f"no RUNNING run (exit {proc.poll()})")


def test_sigterm_marks_the_run_killed(tmp_path):
    import mlflow

    env = base_env(tmp_path)
    (tmp_path / "user" / "experiment").mkdir(parents=True)
    (tmp_path / "user" / "experiment" / "ce.yaml").write_text(COUNTEREXAMPLE)
    proc = subprocess.Popen([sys.executable, "-m", "repro", "--config-dir", str(tmp_path / "user"), "experiment=ce",
                             "spec.horizon=3000", "validation.n_runs=1000000", f"hydra.run.dir={tmp_path / 'run'}"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        run_id = _wait_for_running(tmp_path / "mlflow.db", proc)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    except (AssertionError, subprocess.TimeoutExpired) as exc:
        proc.terminate()                  # SIGKILL would leave its loky workers computing
        try:
            err = proc.communicate(timeout=30)[1]
        except subprocess.TimeoutExpired:
            proc.kill()
            err = proc.communicate()[1]
        raise AssertionError(f"{exc}; stderr: {err[-3000:]}") from None
    assert proc.returncode == 128 + signal.SIGTERM, err[-3000:]
    assert "SIGTERM" in err and "Traceback" not in err
    mlflow.set_tracking_uri(env["MLFLOW_TRACKING_URI"])
    run = mlflow.tracking.MlflowClient().get_run(run_id)
    assert run.info.status == "KILLED"
    assert "SIGTERM" in run.data.tags["error"]
    assert run.data.tags["repro.pid"] == str(proc.pid) and run.data.tags["repro.host"] == socket.gethostname()


def _cfg(name: str = "t") -> dict:
    return {"name": name, "tracking": {"enabled": True, "experiment": "repro"}}


def _runs_named(name: str):
    import mlflow

    return mlflow.search_runs(experiment_names=["repro"], filter_string=f"tags.`repro.experiment` = '{name}'")


@pytest.mark.parametrize("exc,status", [("terminated", "KILLED"), ("interrupt", "KILLED"), ("error", "FAILED")])
def test_tracker_marks_how_a_run_ended(store, tmp_path, exc, status):
    import mlflow

    from repro.framework.interrupts import Terminated
    from repro.framework.tracking import Tracker

    raised = {"terminated": Terminated(signal.SIGTERM), "interrupt": KeyboardInterrupt(),
              "error": ConfigError("bad", key="relation.delta")}[exc]
    with pytest.raises(type(raised)):
        with Tracker(_cfg(f"ended-{exc}"), tmp_path):
            raise raised
    (run_id,) = _runs_named(f"ended-{exc}")["run_id"]
    run = mlflow.tracking.MlflowClient().get_run(run_id)
    assert run.info.status == status
    assert {"terminated": "SIGTERM", "interrupt": "SIGINT", "error": "[relation.delta] bad"}[exc] in run.data.tags["error"]


def test_running_run_of_a_dead_process_is_marked_killed(store):
    import mlflow

    from repro.framework.tracking import _open_store, process_tags

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    mlflow.set_experiment("repro")
    client = mlflow.tracking.MlflowClient()
    exp = mlflow.get_experiment_by_name("repro").experiment_id
    gone = client.create_run(exp, tags=process_tags(dead.pid)).info.run_id
    alive = client.create_run(exp, tags=process_tags()).info.run_id
    reused = client.create_run(exp, tags={**process_tags(), "repro.pid_start": "1"}).info.run_id
    other_host = client.create_run(exp, tags={**process_tags(dead.pid), "repro.host": "elsewhere"}).info.run_id
    _open_store(store, "repro")
    status = {r: client.get_run(r).info.status for r in (gone, alive, reused, other_host)}
    assert status == {gone: "KILLED", alive: "RUNNING", reused: "KILLED", other_host: "RUNNING"}
    assert f"process {dead.pid}" in client.get_run(gone).data.tags["error"]


@pytest.mark.parametrize("fault", ["corrupt", "path through a file"])
def test_broken_store_warns_and_runs_untracked(fault, tmp_path, monkeypatch):
    from repro.framework.tracking import Tracker, TrackingWarning

    monkeypatch.setenv("REPRO_LOCK_DIR", str(tmp_path / "locks"))
    if fault == "corrupt":
        (tmp_path / "mlflow.db").write_bytes(b"this is not a database" * 200)
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    else:
        (tmp_path / "afile").write_text("x")
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'afile' / 'mlflow.db'}")
    with pytest.warns(TrackingWarning, match="tracking is off for this run") as rec:
        with Tracker(_cfg(), tmp_path) as tracker:
            tracker.log_results({"guarantee": 0.5})
    assert not tracker.enabled and "Traceback" not in str(rec[0].message)


def test_corrupt_store_on_the_command_line(tmp_path):
    (tmp_path / "mlflow.db").write_bytes(b"garbage" * 1000)
    (tmp_path / "user" / "experiment").mkdir(parents=True)
    (tmp_path / "user" / "experiment" / "ce.yaml").write_text(COUNTEREXAMPLE)
    proc = cli(["--config-dir", str(tmp_path / "user"), "experiment=ce", *SMALL, f"hydra.run.dir={tmp_path / 'run'}"],
               tmp_path, base_env(tmp_path))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr and "tracking is off for this run" in proc.stderr
    assert "file is not a database" in proc.stderr
    assert json.loads((tmp_path / "run" / "results.json").read_text())["experiment"] == "counterexample_assumption_5_2"


def _readonly_prefix(folder: Path) -> list[str] | None:
    """A command prefix that runs with ``folder`` read-only (chmod, or a read-only bind mount as root)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return []
    if shutil.which("unshare") is None:
        return None
    probe = subprocess.run(["unshare", "-m", "sh", "-c", f"mount --bind -o ro {folder} {folder} && ! touch {folder}/x"],
                           capture_output=True)
    return ["unshare", "-m", "sh", "-c", f'mount --bind -o ro {folder} {folder} && exec "$0" "$@"'] \
        if probe.returncode == 0 else None


def test_read_only_store_warns_and_runs_untracked(tmp_path):
    import mlflow

    db = tmp_path / "store"
    db.mkdir()
    uri = f"sqlite:///{db / 'mlflow.db'}"
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("repro")
    with mlflow.start_run():
        pass
    prefix = _readonly_prefix(db)
    if prefix is None:
        pytest.skip("cannot make a folder read-only here (root without unshare)")
    (tmp_path / "user" / "experiment").mkdir(parents=True)
    (tmp_path / "user" / "experiment" / "ce.yaml").write_text(COUNTEREXAMPLE)
    try:
        proc = subprocess.run([*prefix, sys.executable, "-m", "repro", "--config-dir", str(tmp_path / "user"),
                               "experiment=ce", *SMALL, f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path,
                              env=dict(base_env(tmp_path), MLFLOW_TRACKING_URI=uri), capture_output=True, text=True,
                              timeout=600)
    finally:
        db.chmod(0o755)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr and "readonly database" in proc.stderr
    assert (tmp_path / "run" / "results.json").exists()


def test_store_lock_times_out_naming_its_holder(store, tmp_path, monkeypatch):
    from repro.framework import tracking
    from repro.framework.locks import file_lock, user_lock_dir

    monkeypatch.setenv("REPRO_LOCK_TIMEOUT", "0.3")
    lock = tracking.store_lock(store)
    assert lock.parent == user_lock_dir() == Path(os.environ["REPRO_LOCK_DIR"])
    assert oct(lock.parent.stat().st_mode & 0o777) == "0o700"
    with file_lock(lock):
        assert f"pid={os.getpid()}" in lock.read_text()
        t0 = time.monotonic()
        with pytest.warns(tracking.TrackingWarning, match=rf"held by pid={os.getpid()} host="):
            with tracking.Tracker(_cfg(), tmp_path) as tracker:
                pass
        assert time.monotonic() - t0 < 10 and not tracker.enabled
    assert lock.read_text() == ""          # released: no holder line left


def test_interrupted_sweep_ends_its_parent_and_running_children(store, tmp_path):
    """Issue 22: Ctrl-C to a sweep's process group left the parent run and a child RUNNING (the
    launcher's workers are torn down without closing their runs): the driver now ends them KILLED."""
    import mlflow

    from repro.__main__ import end_sweep_runs
    from repro.framework.tracking import process_tags

    mlflow.set_experiment("repro")
    client = mlflow.tracking.MlflowClient()
    exp = mlflow.get_experiment_by_name("repro").experiment_id
    parent = client.create_run(exp, tags=process_tags()).info.run_id
    running = client.create_run(exp, tags={"mlflow.parentRunId": parent, **process_tags()}).info.run_id
    done = client.create_run(exp, tags={"mlflow.parentRunId": parent, **process_tags()}).info.run_id
    client.set_terminated(done, status="FINISHED")
    report = tmp_path / "sweep.jsonl"
    report.write_text(json.dumps({"parent_run": parent, "uri": store}) + "\n"
                      + json.dumps({"num": 0, "overrides": [], "ok": True, "message": None}) + "\n"
                      + json.dumps({"parent_run": parent, "uri": store}) + "\n")
    ended = end_sweep_runs(report, "interrupted by SIGINT (Ctrl-C) before the run finished (the sweep was stopped)")
    assert ended == [running, parent]
    status = {r: client.get_run(r).info.status for r in (parent, running, done)}
    assert status == {parent: "KILLED", running: "KILLED", done: "FINISHED"}
    assert "SIGINT" in client.get_run(parent).data.tags["error"]
    from repro.__main__ import sweep_outcome
    assert sweep_outcome(report) is None                 # the parent lines are no job outcomes


def _tracked_run(store: str, tmp_path: Path, name: str) -> tuple[str, Path]:
    """A finished tracked run of experiment ``name`` with a complete run set (its files also logged)."""
    import mlflow

    from repro.framework.io import RunOutput, json_bytes, npz_bytes
    from repro.framework.tracking import Tracker

    run_dir = tmp_path / name
    with RunOutput(run_dir) as out:
        out.write("values.npz", npz_bytes({"V": [[0.25, 0.5]], "Q": ["q0"], "centers_0": [0.0, 1.0]}))
        out.write("results.json", json_bytes({"experiment": name, "score": 0.75}))
    with Tracker({"name": name, "tracking": {"enabled": True, "experiment": "repro"}}, run_dir) as tracker:
        tracker.log_results({"score": 0.75})
    mlflow.set_tracking_uri(store)
    return tracker_run_id(name), run_dir


def tracker_run_id(name: str) -> str:
    return _runs_named(name)["run_id"].iloc[0]


def _claims_file(tmp_path: Path, name: str) -> Path:
    path = tmp_path / "claims.yaml"
    path.write_text(f"claims:\n  - {{id: G, experiment: {name}, paper: 0.75, check: approx, tolerance: 0, path: score}}\n")
    return path


def test_report_names_a_broken_run_and_reads_the_mlflow_copy(store, tmp_path, capsys):
    """Issue 22: a run whose results.json was edited by hand, or whose values.npz is missing, was
    skipped silently ("no tracked runs found"): the report names the run, the file and the fault,
    and uses the run's intact MLflow artifact copy."""
    import mlflow

    from repro.report.paper import main as report_main

    run_id, run_dir = _tracked_run(store, tmp_path, "report-broken")
    claims = _claims_file(tmp_path, "report-broken")
    (run_dir / "results.json").write_text(json.dumps({"experiment": "report-broken", "score": 0.01}))
    (run_dir / "values.npz").unlink()
    assert report_main(["--out", str(tmp_path / "rep"), "--claims", str(claims)]) == 0
    err = capsys.readouterr().err
    assert run_id in err and str(run_dir) in err and "values.npz is missing" in err
    assert "results.json does not match its checksum in manifest.json" in err and "MLflow artifact copy" in err
    csv = (tmp_path / "rep" / "paper_reproduction.claims.csv").read_text()
    assert "0.75" in csv and ",pass" in csv                           # the intact copy's value, not 0.01
    # the artifact copy broken too: exit 2, naming both
    art = Path(mlflow.get_run(run_id).info.artifact_uri.removeprefix("file://"))
    (art / "values.npz").unlink()
    assert report_main(["--out", str(tmp_path / "rep2"), "--claims", str(claims)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("repro.report: error: [MLFLOW_TRACKING_URI]") and run_id in err and "Fix:" in err
    assert "its MLflow artifact copy is no better: values.npz is missing" in err and "Traceback" not in err


@pytest.mark.parametrize("text,phrase", [
    (None, "does not exist"), ("claims: [1, 2\n", "malformed YAML in the claims file"),
    ("claims: 3\n", "has no list 'claims'"), ("claims:\n  - {id: a}\n", "claim #0 misses"),
    ("claims:\n  - {id: a, experiment: e, paper: 1, check: nearly, path: x}\n", "unknown check 'nearly'")])
def test_report_refuses_a_bad_claims_file(tmp_path, capsys, text, phrase):
    from repro.report.paper import main as report_main

    path = tmp_path / "claims.yaml"
    if text is not None:
        path.write_text(text)
    assert report_main(["--out", str(tmp_path / "rep"), "--claims", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("repro.report: error: [--claims]") and phrase in err and "Fix:" in err
    assert str(path) in err and not (tmp_path / "rep").exists()


def test_file_lock_timeout_and_private_lock_dir(tmp_path, monkeypatch):
    from repro.framework.locks import file_lock, user_lock_dir

    with file_lock(tmp_path / "x.lock"):
        with pytest.raises(LockTimeout, match=rf"held by pid={os.getpid()} .*since="):
            with file_lock(tmp_path / "x.lock", timeout=0.1, purpose="the test"):
                pass
    with file_lock(tmp_path / "x.lock", timeout=0.1):
        pass
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("REPRO_LOCK_DIR", str(shared))
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "xdg"))
    (tmp_path / "xdg").mkdir(mode=0o700)
    with pytest.warns(UserWarning, match="REPRO_LOCK_DIR"):           # passed over, and said so
        assert user_lock_dir() == tmp_path / "xdg" / "repro"


# --------------------------------------------------------------------------- Dask address

@pytest.mark.parametrize("address,ok", [
    ("tcp://10.0.0.5:8786", True), ("tls://sched.example.org:8786", True), ("[::1]:8786", True),
    ("localhost:8786", True), ("not-an-address", False), ("tcp://host", False), ("http://host:80", False),
    ("tcp://host:0", False), ("tcp://host:70000", False), ("tcp://ho st:1", False),
])
def test_dask_address_format(address, ok):
    from repro.base.schemas import ExecutorSchema
    from repro.core.validation import check_executor

    cfg = ExecutorSchema(backend="dask", address=address)
    if ok:
        check_executor(cfg, connect=False)
        return
    with pytest.raises(ConfigError) as err:
        check_executor(cfg, connect=False)
    assert err.value.key == "executor.address"


def test_executor_backend_and_workers_checked():
    from repro.base.schemas import ExecutorSchema
    from repro.core.validation import check_executor

    for cfg, key in [({"backend": "spark"}, "executor.backend"), ({"backend": "loky", "n_jobs": "all"}, "executor.n_jobs"),
                     ({"backend": "dask", "n_workers": 0}, "executor.n_workers")]:
        with pytest.raises(ConfigError) as err:
            check_executor(ExecutorSchema(**cfg))
        assert err.value.key == key
    check_executor(ExecutorSchema(backend="loky", n_jobs=-1))
    check_executor(ExecutorSchema(backend="dask", address=None, n_workers=2))


def test_dask_probe_fails_fast_and_accepts_a_scheduler(http_listener):
    from dask.distributed import LocalCluster

    from repro.core.executors import connect_client, probe_scheduler

    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen()
    garbage = socket.socket()              # answers at once with bytes that are no handshake
    garbage.bind(("127.0.0.1", 0))
    garbage.listen()

    def serve_garbage():
        conn, _ = garbage.accept()
        conn.sendall(b"HTTP/1.0 400 Bad Request\r\n\r\n")
        conn.close()
    threading.Thread(target=serve_garbage, daemon=True).start()
    for address, needle in [(f"tcp://127.0.0.1:{free_port()}", "no Dask scheduler answers"),
                            (f"tcp://127.0.0.1:{silent.getsockname()[1]}", "sent nothing"),
                            (f"tcp://127.0.0.1:{http_listener}", "sent nothing"),
                            (f"tcp://127.0.0.1:{garbage.getsockname()[1]}", "b'HTTP/1.0'")]:
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match=re.escape(needle)) as err:
            connect_client(address, timeout=0.5)
        assert err.value.key == "executor.address" and time.monotonic() - t0 < 5
    silent.close()
    garbage.close()
    cluster = LocalCluster(n_workers=1, processes=False, protocol="tcp://", host="127.0.0.1", dashboard_address=None)
    try:
        probe_scheduler(cluster.scheduler_address, timeout=5)
        client = connect_client(cluster.scheduler_address, timeout=5)
        assert client.submit(sum, [1, 2]).result() == 3
        client.close()
    finally:
        cluster.close()


def test_a_sigterm_dropped_inside_a_finaliser_is_delivered_again():
    """A signal handler can fire inside ``__del__`` (or a weakref callback during GC), where Python
    drops the exception ("Exception ignored in …"): the signal is sent again and ends the block."""
    import gc

    from repro.framework.interrupts import Terminated, raise_on_signals

    class Finaliser:
        def __del__(self):
            raise Terminated(signal.SIGTERM)         # what the handler does when it fires here

    before, hook = signal.getsignal(signal.SIGTERM), sys.unraisablehook
    with pytest.raises(Terminated):
        with raise_on_signals():
            obj = Finaliser()
            del obj
            gc.collect()
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:       # ordinary code: the re-sent SIGTERM lands here
                sum(range(1000))
    assert signal.getsignal(signal.SIGTERM) == before and sys.unraisablehook is hook     # restored
