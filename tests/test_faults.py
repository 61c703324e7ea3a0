"""Nothing lost, nothing half-written, nothing planted runs (issue 11): cache entries are data
only and checked, run outputs form one set committed by a manifest, budgets refuse before work."""

from __future__ import annotations

import errno
import io
import json
import os
import pickle
import stat
import zipfile

import numpy as np
import pytest

from repro.core.resources import Budget, ResourceError, Sizes, check_memory, estimate_gib
from repro.core.synthesis import SynthesisResult
from repro.errors import ReproError
from repro.framework.cache import cached
from repro.framework.io import (
    EntryAuthError,
    EntryError,
    OutputError,
    RunOutput,
    entry_tag,
    key_id,
    load_entry,
    manifest_ok,
    read_run,
    save_entry,
)
from repro.tasks.runner import run as run_experiment

FAST = ["experiment=counterexample_assumption_5_2", "validation.n_runs=200", "validation.latency_steps=0",
        "tracking=none", "spec.horizon=5"]


def tiny_result(**kw) -> SynthesisResult:
    base = dict(problem="satisfaction", V=np.array([[0.25, 0.5]]), V_phi=np.zeros(1),
                policy=np.zeros((2, 1, 2), np.int16), adversary=np.zeros((2, 1, 2, 1), np.int8),
                epsilon=0.1, delta=0.0, operator="sound")
    return SynthesisResult(**{**base, **kw})


# ------------------------------------------------------------------------------------- cache
SECRET = bytes(range(32))                                   # the cache's key in these tests (never a real one)


def test_entry_round_trip_without_pickle(tmp_path):
    res = tiny_result(meta={"live_states": ["q0"], "dropped_mass_bound": 0.0})
    save_entry(tmp_path / "e", res, secret=SECRET)
    back = load_entry(tmp_path / "e", "SynthesisResult", secret=SECRET)
    np.testing.assert_array_equal(back.V, res.V)
    np.testing.assert_array_equal(back.adversary, res.adversary)
    assert back.operator == "sound" and back.meta == res.meta
    with pytest.raises(EntryError, match="expected Relation"):
        load_entry(tmp_path / "e", "Relation", secret=SECRET)      # a valid entry of the wrong type


def test_a_pickle_in_the_cache_never_runs(tmp_path):
    """An .npz holding a pickled object array, with a matching checksum: refused, not unpickled —
    as tampered without the key, and as undecodable even when tagged with the key."""
    marker = tmp_path / "planted"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    save_entry(tmp_path / "e", tiny_result(), secret=SECRET)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        with zf.open("V.npy", "w") as fh:
            np.lib.format.write_array(fh, np.array([Payload()], dtype=object), allow_pickle=True)
    data = buf.getvalue()
    (tmp_path / "e.npz").write_bytes(data)
    meta = json.loads((tmp_path / "e.json").read_text())
    import hashlib
    meta["npz_sha256"] = hashlib.sha256(data).hexdigest()     # a forger recomputes every checksum
    (tmp_path / "e.json").write_text(json.dumps(meta))
    with pytest.raises(EntryAuthError, match="tampered"):      # but not the tag: refused before parsing
        load_entry(tmp_path / "e", "SynthesisResult", secret=SECRET)
    meta["hmac"] = entry_tag(SECRET, None, "SynthesisResult", data, meta["meta"])   # one who holds the key
    (tmp_path / "e.json").write_text(json.dumps(meta))
    with pytest.raises(EntryError, match="undecodable"):
        load_entry(tmp_path / "e", "SynthesisResult", secret=SECRET)
    assert not marker.exists()
    # and a pickle file named like an entry is just bytes that fail the checksum
    (tmp_path / "f.npz").write_bytes(pickle.dumps(tiny_result()))
    forged = {"type": "SynthesisResult", "key": None, "npz_sha256": "0" * 64, "meta": {}, "key_id": key_id(SECRET)}
    (tmp_path / "f.json").write_text(json.dumps({**forged, "hmac": "0" * 64}))
    with pytest.raises(EntryError, match="checksum"):
        load_entry(tmp_path / "f", "SynthesisResult", secret=SECRET)


def test_corrupt_or_wrong_type_entries_are_set_aside_and_recomputed(tmp_path):
    cfg = {"dir": str(tmp_path)}
    calls = []

    def compute():
        calls.append(1)
        return tiny_result()

    value, hit = cached("synthesis", "k", compute, cfg, kind="SynthesisResult")
    assert not hit and len(calls) == 1
    value, hit = cached("synthesis", "k", compute, cfg, kind="SynthesisResult")
    assert hit and len(calls) == 1
    npz = tmp_path / "synthesis" / "k.npz"
    npz.write_bytes(npz.read_bytes()[:-8] + b"\0" * 8)
    with pytest.warns(RuntimeWarning, match="set aside"):
        value, hit = cached("synthesis", "k", compute, cfg, kind="SynthesisResult")
    assert not hit and len(calls) == 2 and list((tmp_path / "synthesis").glob("k.npz.corrupt-*"))
    # a valid entry of another type at the key: set aside too, never used as the wrong type
    with pytest.warns(RuntimeWarning, match="expected Relation"):
        rel, hit = cached("synthesis", "k", _relation, cfg, kind="Relation")
    assert not hit and type(rel).__name__ == "Relation"
    assert type(cached("synthesis", "k", _relation, cfg, kind="Relation")[0]).__name__ == "Relation"


def _relation():
    from repro.relation import Relation
    return Relation(M=np.eye(1), K=np.zeros((1, 1)), L=None, epsilon=0.5, delta=0.0)


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions")
def test_read_only_cache_runs_without_caching(tmp_path):
    (tmp_path / "ro").mkdir()
    os.chmod(tmp_path / "ro", stat.S_IRUSR | stat.S_IXUSR)
    try:
        with pytest.warns(RuntimeWarning, match="not writable"):
            value, hit = cached("synthesis", "k", tiny_result, {"dir": str(tmp_path / "ro")},
                                kind="SynthesisResult")
        assert not hit and value.V.shape == (1, 2)
    finally:
        os.chmod(tmp_path / "ro", stat.S_IRWXU)


def test_unwritable_cache_directory_runs_without_caching(tmp_path):
    """A cache "directory" that is a regular file: a warning, the run goes on (also as root)."""
    (tmp_path / "file").write_text("not a directory")
    with pytest.warns(RuntimeWarning, match="not writable"):
        value, hit = cached("synthesis", "k", tiny_result, {"dir": str(tmp_path / "file")},
                            kind="SynthesisResult")
    assert not hit and value.V.shape == (1, 2)


def test_full_disk_under_the_cache_warns_about_the_cache(tmp_path, monkeypatch):
    """A full disk while storing an entry: a warning naming the entry (not the run's outputs)."""
    import repro.framework.io as rio

    def full(fd, *a, **k):
        os.close(fd)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(rio.os, "fdopen", full)
    with pytest.warns(RuntimeWarning, match="cannot store the cache entry") as rec:
        value, hit = cached("synthesis", "k", tiny_result, {"dir": str(tmp_path / "c")}, kind="SynthesisResult")
    assert not hit and value.V.shape == (1, 2)
    message = str(rec[0].message)
    assert "No space left" in message and "hydra.run.dir" not in message and "manifest" not in message
    assert not list((tmp_path / "c" / "synthesis").glob("*.tmp"))


# ----------------------------------------------------------------------------- run outputs
def test_outputs_form_one_set_with_a_manifest(compose_config, tmp_path):
    res = run_experiment(compose_config(FAST), tmp_path)
    assert manifest_ok(tmp_path) and read_run(tmp_path)["guarantee"] == res["guarantee"]
    files = json.loads((tmp_path / "manifest.json").read_text())["files"]
    assert {"results.json", "values.npz", "policy.npz", "trajectories.png"} <= set(files)
    # a second run into the same directory that fails between two writes leaves no valid set
    (tmp_path / "values.npz").write_bytes(b"half")
    assert not manifest_ok(tmp_path) and read_run(tmp_path) is None


def test_full_disk_is_an_exit_2_error_and_leaves_no_set_that_looks_complete(compose_config, tmp_path,
                                                                           monkeypatch):
    run_experiment(compose_config(FAST + ["spec.horizon=8"]), tmp_path)       # an older complete set (H = 8)
    assert read_run(tmp_path)["sizes"]["horizon"] == 8
    import repro.framework.io as rio
    real = rio.os.fdopen

    def full(fd, *a, **k):
        fh = real(fd, *a, **k)
        if "policy.npz" in str(os.readlink(f"/proc/self/fd/{fd}")):
            fh.close()
            raise OSError(errno.ENOSPC, "No space left on device")
        return fh

    monkeypatch.setattr(rio.os, "fdopen", full)
    with pytest.raises(OutputError, match="disk is full") as err:
        run_experiment(compose_config(FAST), tmp_path)
    assert isinstance(err.value, ReproError) and err.value.key == "hydra.run.dir"
    assert not (tmp_path / "manifest.json").exists() and read_run(tmp_path) is None
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]      # no temporary left over


def test_run_output_commits_only_on_success(tmp_path):
    with pytest.raises(RuntimeError):
        with RunOutput(tmp_path) as out:
            out.write("a.json", b"{}")
            raise RuntimeError("killed between two writes")
    assert (tmp_path / "a.json").exists() and not manifest_ok(tmp_path)


# --------------------------------------------------------------------------------- budgets
def test_memory_estimate_refuses_before_allocating():
    big = Sizes(cells=3200 * 2200, inputs=13, adversary_inputs=12, state_dim=2, dfa_states=6, live_states=4,
                horizon=40, band_widths=(19, 19))
    with pytest.raises(ResourceError, match="GiB") as err:
        check_memory(big, Budget(max_memory_gib=8.0, max_mc_steps=1e10))
    assert err.value.key == "resources.max_memory_gib" and "abstraction.eta" in err.value.fix
    paper = Sizes(cells=7500, inputs=13, adversary_inputs=12, state_dim=2, dfa_states=3, live_states=1,
                  horizon=100, band_widths=(19, 19))
    est = estimate_gib(paper)
    assert est["total"] < 1.0 and check_memory(paper, Budget(8.0, 1e10)) == est


@pytest.mark.parametrize("override,key", [("abstraction.eta=[0.0005,0.0005]", "resources.max_memory_gib"),
                                          ("spec.horizon=100000000", "resources.max_memory_gib"),
                                          ("validation.n_runs=1000000000000", "validation.n_runs"),
                                          ("resources.max_memory_gib=0.0001", "resources.max_memory_gib")])
def test_budgets_are_checked_before_any_work(compose_config, override, key):
    with pytest.raises(ReproError) as err:
        run_experiment(compose_config(["experiment=quadrotor_psi3", "tracking=none", override]))
    assert err.value.key == key


# ------------------------------------------------------------------------- issue 22: second pass
def test_a_held_cache_lock_times_out_naming_its_holder(tmp_path, monkeypatch):
    """A cache entry's lock held by another process made a run wait for ever with no message: it
    waits ``REPRO_LOCK_TIMEOUT`` seconds, warns naming the holder and computes without the cache."""
    import time

    from repro.framework.locks import file_lock

    monkeypatch.setenv("REPRO_LOCK_TIMEOUT", "0.2")
    stem = tmp_path / "synthesis" / "k"
    calls = []
    with file_lock(stem.with_suffix(".lock")):
        t0 = time.monotonic()
        with pytest.warns(RuntimeWarning, match=rf"the cache entry .*k: gave up after 0.2 s .*held by pid={os.getpid()}"):
            value, hit = cached("synthesis", "k", lambda: calls.append(1) or tiny_result(), {"dir": str(tmp_path)},
                                kind="SynthesisResult")
        assert time.monotonic() - t0 < 10
    assert not hit and calls == [1] and value.V.shape == (1, 2)
    assert not (tmp_path / "synthesis" / "k.npz").exists()      # not stored without the lock


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_outputs_follow_the_users_umask(tmp_path, umask):
    """results.json, values.npz, ... were 0600 (the temporary file's mode) while the PNGs were 0644."""
    from repro.framework.io import write_atomic

    old = os.umask(umask)
    try:
        with RunOutput(tmp_path / "run") as out:
            for name in ("results.json", "values.npz", "policy.npz", "dfa.dot"):
                out.write(name, b"{}")
            out.save_figure("trajectories.png", lambda p: p.write_bytes(b"png"))
        write_atomic(tmp_path / "cache.json", b"{}")
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in [*(tmp_path / "run").iterdir(), tmp_path / "cache.json"]}
    assert set(modes) == {"results.json", "values.npz", "policy.npz", "dfa.dot", "trajectories.png", "manifest.json",
                          "cache.json"}
    assert set(modes.values()) == {0o666 & ~umask}, modes


def test_report_files_are_written_atomically(tmp_path, monkeypatch):
    """A second report that fails half-way (``ulimit -f``: EFBIG) left the previous dfa.png truncated;
    now every earlier file keeps its bytes and the error names the file (exit 2 from the CLI)."""
    import matplotlib.figure

    from repro.framework.build import spec_from_config
    from repro.report.paper import build_report
    from repro.spec.dfa_ops import dfa_record

    spec = spec_from_config(dict(name="reach_avoid", problem="satisfaction", horizon=5, formula="safe U goal",
                                 atoms={"goal": "[-0.3, 0.3]", "safe": "[-0.8, 0.8]"}))
    records = {"small": {"results": {"spec": spec.name, "dfa": dfa_record(spec)}, "run_dir": None}}
    build_report(records, tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert tmp_path / "figures" / "small_dfa.png" in before
    real = matplotlib.figure.Figure.savefig

    def half_written(self, fname, *a, **k):
        real(self, fname, *a, **k)
        with open(fname, "r+b") as fh:
            fh.truncate(100)
        raise OSError(errno.EFBIG, "File too large")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half_written)
    with pytest.raises(OutputError, match="small_dfa.png: File too large") as err:
        build_report(records, tmp_path)
    assert err.value.key == "report.dir" and "Fix:" in err.value.describe()
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


class _Future:
    def __init__(self, fn, args, kw, fault):
        self.fn, self.args, self.kw, self.fault = fn, args, kw, fault

    def result(self):
        if self.fault is not None:
            raise self.fault
        return self.fn(*self.args, **self.kw)


class _FlakyCluster:
    """A dask.distributed client stand-in whose futures fail as a dying cluster's do."""

    def __init__(self, faults, workers=2):
        self.faults, self.workers, self.chunks = list(faults), workers, []

    def scatter(self, obj, broadcast=False):
        return obj

    def submit(self, fn, *args, pure=True, **kw):
        self.chunks.append(list(args[3]))
        return _Future(fn, args, kw, self.faults.pop(0) if self.faults else None)

    def scheduler_info(self):
        return {"workers": {f"tcp://w{i}": {} for i in range(self.workers)}}


@pytest.fixture(scope="module")
def counterexample_mc():
    from repro.core.synthesis import synthesize
    from repro.framework.testing import counterexample

    game, red, rel, ab, spec = counterexample(horizon=5)
    res = synthesize(ab, spec, rel.epsilon, rel.delta, operator="paper")
    args = (game, ab, spec, rel, res, red, [0.0])
    kw = dict(n_runs=4000, block_size=500, chunk_size=1000, latency_steps=0, seed=3)
    from repro.core.validation import monte_carlo
    return args, kw, monte_carlo(*args, executor="serial", **kw)


def test_dask_chunks_lost_to_the_cluster_are_retried(counterexample_mc):
    """A worker killed (KilledWorker) or the scheduler's connection lost (a cancelled future) during
    the Monte Carlo ended in a traceback: the lost chunks are named and rerun on the remaining
    workers, with the same result as a serial run."""
    from types import SimpleNamespace

    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    from repro.core.validation import monte_carlo

    args, kw, serial = counterexample_mc
    faults = [None, KilledWorker("chunk-1", SimpleNamespace(address="tcp://w1"), 3),
              FutureCancelledError("chunk-2", "scheduler-connection-lost"), None]
    client = _FlakyCluster(faults)
    with pytest.warns(RuntimeWarning, match=r"lost 2 of 4 Monte Carlo chunks \(#1 \(blocks 2–3\), #2 \(blocks 4–5\); "
                                            r"KilledWorker.*retrying them on the 2 remaining worker"):
        mc = monte_carlo(*args, executor="dask", client=client, **kw)
    assert client.chunks == [[0, 1], [2, 3], [4, 5], [6, 7], [2, 3], [4, 5]]
    assert mc.outcome_digest == serial.outcome_digest and mc.hits == serial.hits


def test_dask_cluster_gone_is_a_clear_error_and_a_chunk_bug_is_not_retried(counterexample_mc):
    from distributed.client import FutureCancelledError

    from repro.core.validation import monte_carlo
    from repro.errors import ExecutorError

    args, kw, _ = counterexample_mc
    gone = _FlakyCluster([FutureCancelledError(f"c{i}", "scheduler-connection-lost") for i in range(4)], workers=0)
    with pytest.raises(ExecutorError) as err:
        monte_carlo(*args, executor="dask", client=gone, **kw)
    text = err.value.describe()
    assert "lost 4 of 4 Monte Carlo chunks (#0 (blocks 0–1), #1" in text and "no worker remains" in text
    assert "no result is written" in text and "Fix:" in text and isinstance(err.value, ReproError)
    always = _FlakyCluster([OSError("Stream is closed")] * 12)
    with pytest.raises(ExecutorError, match="still lost after 2 retries"), pytest.warns(RuntimeWarning, match="retrying"):
        monte_carlo(*args, executor="dask", client=always, **kw)
    assert len(always.chunks) == 12                               # 4 chunks, then 2 rounds of 4
    buggy = _FlakyCluster([ValueError("a bug in the chunk")])
    with pytest.raises(ValueError, match="a bug in the chunk"):
        monte_carlo(*args, executor="dask", client=buggy, **kw)
    assert len(buggy.chunks) == 4                                 # not retried


#: Python API arguments of the wrong type (issue 22): case → (call on (problem, solution), argument named)
API_ARGS = {
    "Problem(relation={...})": (lambda p, s: __import__("repro").Problem(game=p.game, spec=p.spec, abstraction=p.abstraction,
                                                                         relation={"M": [[1.0]]}), "relation"),
    "Problem(game='quadrotor')": (lambda p, s: __import__("repro").Problem(game="quadrotor", spec=p.spec,
                                                                           abstraction=p.abstraction, relation=p.relation),
                                  "game"),
    "Problem(spec='psi3')": (lambda p, s: __import__("repro").Problem(game=p.game, spec="psi3", abstraction=p.abstraction,
                                                                      relation=p.relation), "spec"),
    "simulate(seed=-1)": (lambda p, s: s.simulate(seed=-1, n_runs=10), "validation.seed"),
    "simulate(seed='a')": (lambda p, s: s.simulate(seed="a", n_runs=10), "validation.seed"),
    "simulate(n_runs=0)": (lambda p, s: s.simulate(n_runs=0), "validation.n_runs"),
    "simulate(n_runs=2.5)": (lambda p, s: s.simulate(n_runs=2.5), "validation.n_runs"),
    "guarantee_at('abc')": (lambda p, s: s.guarantee_at("abc"), "initial.x0"),
    "guarantee_at([nan])": (lambda p, s: s.guarantee_at([float("nan")]), "initial.x0"),
    "guarantee_at of the wrong dimension": (lambda p, s: s.guarantee_at([0.0, 1.0]), "initial.x0"),
    "simulate(x0=[nan])": (lambda p, s: s.simulate(x0=[float("nan")], n_runs=10), "initial.x0"),
}


@pytest.fixture(scope="module")
def small_solution(tmp_path_factory):
    import repro

    problem = repro.Problem.from_experiment("counterexample_assumption_5_2", ["spec.horizon=3"],
                                            cache_dir=tmp_path_factory.mktemp("api-cache"))
    return problem, problem.solve()


@pytest.mark.parametrize("case", sorted(API_ARGS))
def test_api_arguments_of_the_wrong_type(case, small_solution):
    call, key = API_ARGS[case]
    with pytest.raises(ReproError) as err:
        call(*small_solution)
    assert err.value.key == key and "Fix:" in err.value.describe()
    name = case.split("(")[1].split("=")[0] if "=" in case else "x0"
    assert name in err.value.message, err.value.describe()
