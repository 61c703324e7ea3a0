"""Issue 25: MLflow driven from a helper process (``tracking.background``, the default).

The helper must leave the store exactly as the in-process tracker does (params, metrics, tags,
artifacts, nesting), tag the run with the owner's pid (so that the stale-run reaper judges the
right process), end the run KILLED when its owner dies without closing it, and, when the helper
itself dies, turn tracking off with a :class:`TrackingWarning` while the run goes on."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest

IGNORED_TAGS = {"mlflow.source.name", "mlflow.source.type", "mlflow.user", "mlflow.runName",
                "mlflow.source.git.commit", "mlflow.parentRunId"}


@pytest.fixture
def client(store):
    """A client of the module's store (``store``, ``shared_store``: tests/conftest.py)."""
    import mlflow

    yield mlflow.tracking.MlflowClient(store)


def _cfg(name: str, background: bool = True) -> dict:
    return {"name": name, "delta": 0.01, "grid": {"eta": [0.5, 0.5]},
            "tracking": {"enabled": True, "experiment": "repro", "background": background}}


def _run_dir(path):
    path.mkdir(parents=True, exist_ok=True)
    (path / "results.json").write_text('{"guarantee": 0.5}')
    (path / "figures").mkdir(exist_ok=True)
    (path / "figures" / "plot.txt").write_text("x")
    return path


def _record(client, run_id):
    run = client.get_run(run_id)
    arts = sorted(a.path for a in client.list_artifacts(run_id)) + \
        sorted(a.path for a in client.list_artifacts(run_id, "figures"))
    tags = {k: v for k, v in run.data.tags.items() if k not in IGNORED_TAGS and k != "repro.experiment"
            and k != "repro.run_dir"}
    return run.info.status, run.data.params, run.data.metrics, tags, arts


def test_background_run_is_the_in_process_run(client, tmp_path):
    """The same run, logged either way: status, params, metrics, tags (the owner's pid) and files."""
    import mlflow

    from repro.framework.tracking import Tracker

    records = {}
    for background in (True, False):
        out = _run_dir(tmp_path / str(background))
        with Tracker(_cfg(f"same-{background}", background), out) as tracker:
            if background:
                assert tracker._remote is not None and _active_run() is None
            else:
                assert tracker._remote is None and mlflow.active_run().info.run_id == tracker.run_id
            tracker.log_results({"guarantee": 0.5, "epsilon": 0.1, "environment": {"python": "3.11"}})
        records[background] = _record(client, tracker.run_id)
    helper, here = records[True], records[False]
    params = dict(helper[1])
    assert params.pop("tracking.background") == "True" and dict(here[1]).pop("tracking.background") == "False"
    assert helper[0] == here[0] == "FINISHED"
    assert helper[2] == here[2] and helper[2]["guarantee"] == 0.5
    assert helper[3] == here[3] and helper[3]["repro.pid"] == str(os.getpid())
    assert helper[4] == here[4] == ["figures", "results.json", "figures/plot.txt"]


def _active_run():
    """This process's MLflow active run (a background tracker opens none here)."""
    mlflow = sys.modules.get("mlflow")
    return None if mlflow is None else mlflow.active_run()


def test_nested_runs_in_the_helper_are_parent_and_child(client, tmp_path):
    from repro.framework.tracking import Tracker

    with Tracker(_cfg("outer"), tmp_path) as outer:
        with Tracker(_cfg("inner"), tmp_path / "inner", nested=True) as inner:
            pass
    assert client.get_run(inner.run_id).data.tags["mlflow.parentRunId"] == outer.run_id
    assert client.get_run(outer.run_id).info.status == client.get_run(inner.run_id).info.status == "FINISHED"


def test_helper_death_turns_tracking_off_and_the_run_goes_on(client, tmp_path):
    from repro.framework.tracking import Tracker, TrackingWarning

    with pytest.warns(TrackingWarning, match="tracking helper process .* ended with exit code -9") as rec:
        with Tracker(_cfg("helper-killed"), _run_dir(tmp_path)) as tracker:
            assert tracker.run_id is not None
            proc = tracker._remote.session.proc
            proc.kill()
            proc.wait()
            tracker.log_results({"guarantee": 0.5})
            assert not tracker.enabled
    assert len(rec) == 1 and "Traceback" not in str(rec[0].message)


def test_owner_killed_leaves_a_killed_run(client, shared_store, tmp_path):
    """SIGKILL of the run's process: the helper sees its stdin close and ends the run KILLED."""
    uri, root = shared_store
    script = textwrap.dedent(f"""
        import pathlib, sys, time
        from repro.framework.tracking import Tracker
        t = Tracker({_cfg("owner-killed")!r}, pathlib.Path({str(tmp_path)!r}))
        t.__enter__()
        print(t.run_id, flush=True)
        time.sleep(600)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=root,
                            env=dict(os.environ, MLFLOW_TRACKING_URI=uri))
    try:
        run_id = proc.stdout.readline().strip()
        assert client.get_run(run_id).info.status == "RUNNING"
    finally:
        proc.kill()
        proc.wait()
    deadline = time.monotonic() + 120
    while client.get_run(run_id).info.status == "RUNNING" and time.monotonic() < deadline:
        time.sleep(0.2)
    run = client.get_run(run_id)
    assert run.info.status == "KILLED"
    assert f"its process {proc.pid}" in run.data.tags["error"] and run.data.tags["repro.pid"] == str(proc.pid)


def test_disabled_tracking_starts_no_helper(tmp_path, monkeypatch):
    from repro.framework import tracking_process
    from repro.framework.tracking import Tracker

    monkeypatch.setattr(tracking_process, "_Session", None)       # starting one would fail

    cfg = _cfg("off")
    cfg["tracking"]["enabled"] = False
    with Tracker(cfg, tmp_path) as tracker:
        tracker.log_results({"guarantee": 0.5})
    assert tracker._remote is None and tracker.run_id is None


def test_prestarted_helper_takes_the_run_and_discard_spares_an_open_run(client, tmp_path):
    """The command line starts the helper before composing; the run then uses that helper, and
    ``discard`` (a refused or untracked run) stops it only while it holds no run."""
    from repro.framework import tracking_process
    from repro.framework.tracking import Tracker

    tracking_process.discard()
    tracking_process.prestart()
    session = tracking_process._SESSION
    assert session is not None and session.proc.poll() is None
    with Tracker(_cfg("prestarted"), _run_dir(tmp_path)) as tracker:
        assert tracker._remote.session is session
        tracking_process.discard()                         # holds a run: left alone
        assert session.proc.poll() is None
        tracker.log_results({"guarantee": 0.5})
    assert client.get_run(tracker.run_id).info.status == "FINISHED"
    tracking_process.discard()
    assert session.proc.poll() is not None and tracking_process._SESSION is None


@pytest.mark.parametrize(("argv", "started"), [
    (["experiment=quadrotor_psi3"], True),
    (["experiment=quadrotor_psi3", "tracking=none"], False),
    (["experiment=quadrotor_psi3", "tracking.enabled=false"], False),
    (["experiment=quadrotor_psi3", "tracking.background=false"], False),
    (["experiment=quadrotor_psi3", "--cfg", "job"], False),
    (["--multirun", "experiment=quadrotor_psi3,quadrotor_psi1"], False),
])
def test_command_line_prestarts_the_helper_only_for_a_tracked_single_run(monkeypatch, argv, started):
    from repro import __main__ as cli
    from repro.framework import tracking_process

    calls = []
    monkeypatch.setattr(tracking_process, "prestart", lambda: calls.append(True))
    cli._prestart_tracking(argv)
    assert bool(calls) is started


@pytest.mark.parametrize(("tracking", "kept"), [
    ({"enabled": True, "background": True}, True),
    ({"enabled": True}, True),
    ({"enabled": True, "background": False}, False),
    ({"enabled": False, "background": True}, False),
    (None, False),
])
def test_composed_config_decides_whether_the_prestarted_helper_stays(monkeypatch, tracking, kept):
    from repro import __main__ as cli
    from repro.framework import tracking_process

    calls = []
    monkeypatch.setattr(tracking_process, "discard", lambda: calls.append(True))
    cli._keep_helper_if_tracked({"tracking": tracking} if tracking is not None else {})
    assert (not calls) is kept


def test_one_helper_serves_the_runs_of_a_process_and_leaves_at_exit(client, tmp_path):
    """A sweep's worker runs many jobs: they share one helper (MLflow imported once), each run is
    in the store when its ``with`` block returns, and the exit hook closes the helper cleanly."""
    from repro.framework import tracking_process
    from repro.framework.tracking import Tracker

    tracking_process.discard()
    pids, ids = [], []
    for i in range(3):
        with Tracker(_cfg(f"serial-{i}"), _run_dir(tmp_path / str(i))) as tracker:
            tracker.log_results({"guarantee": 0.5, "epsilon": 0.1})
            pids.append(tracker._remote.session.proc.pid)
        ids.append(tracker.run_id)
        assert client.get_run(tracker.run_id).info.status == "FINISHED"
        assert client.get_run(tracker.run_id).data.metrics["guarantee"] == 0.5
    assert len(set(pids)) == 1 and len(set(ids)) == 3
    proc = tracking_process._SESSION.proc
    assert proc.poll() is None                                     # idle, kept for the next run
    tracking_process.close_at_exit()
    assert proc.returncode == 0 and tracking_process._SESSION is None


def test_command_exits_without_waiting_on_an_idle_helper(shared_store, tmp_path):
    """A process that tracked a run and exits: the helper leaves with it (exit code 0), not
    later, and the run is FINISHED."""
    uri, root = shared_store
    script = textwrap.dedent(f"""
        import pathlib, sys
        from repro.framework.tracking import Tracker
        with Tracker({_cfg("exits")!r}, pathlib.Path({str(tmp_path)!r})) as t:
            pass
        print(t.run_id, t._remote.session.proc.pid, flush=True)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=root, timeout=300,
                         env=dict(os.environ, MLFLOW_TRACKING_URI=uri))
    assert out.returncode == 0, out.stderr
    run_id, pid = out.stdout.split()
    import mlflow

    assert mlflow.tracking.MlflowClient(uri).get_run(run_id).info.status == "FINISHED"
    with pytest.raises(ProcessLookupError):
        os.kill(int(pid), 0)                                       # gone with its owner (reaped at exit)


def test_sweep_jobs_track_in_their_own_process(tmp_path):
    """A sweep keeps the cores busy with its jobs: a job's tracker never starts a helper."""
    from repro.framework.tracking import Tracker

    assert Tracker(_cfg("single"), tmp_path).background
    assert not Tracker(_cfg("job"), tmp_path, sweep_dir=tmp_path).background
    assert not Tracker(_cfg("off", background=False), tmp_path).background
