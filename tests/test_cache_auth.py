"""A cache that cannot be forged into a certificate (issue 33, item 5).

The audit's case: a cache entry rewritten consistently — the values set to certainty, the arrays'
checksum and the entry's (unkeyed) digest recomputed — made the API certify 1.000 and the command
line print "P_f ≥ 100 %".  Entries are now tagged with HMAC-SHA-256 under a per-user secret key
outside the cache (:mod:`repro.framework.cache`): such an entry is a miss, set aside with a warning,
and the true value is recomputed.  The key file itself is refused when others could read it, when it
is not the user's, of the wrong size or inside the cache, and two processes creating it at once end
with one key.
"""

from __future__ import annotations

import errno
import hashlib
import json
import multiprocessing
import os
import re
import secrets
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import repro
from repro.base.environment import check_environment
from repro.errors import ConfigError
from repro.framework.cache import cache_secret, cached, content_key, default_key_file, key_file
from repro.framework.io import entry_tag, json_default, npz_bytes

ROOT = Path(__file__).resolve().parents[1]
#: A small problem with a guarantee strictly between 0 and 1 (0.0438 from its x0), solved in about a second.
SMALL = ["abstraction.eta=[0.016,0.022]", "tracking=none", "spec.horizon=12", "cache.enabled=true"]
#: The audit's command line, kept short (200 Monte Carlo runs, untracked).
LANE = ["--config-dir", str(ROOT / "examples" / "user_config"), "experiment=lane_keeping", "validation.n_runs=200",
        "tracking=none"]


def old_digest(record: dict) -> str:
    """The entry digest of the code before the HMAC (an unkeyed SHA-256 anyone can recompute)."""
    body = {k: record.get(k) for k in ("type", "key", "npz_sha256", "meta")}
    return hashlib.sha256(json.dumps(body, sort_keys=True, default=json_default).encode()).hexdigest()


def forge_certainty(entry: Path, tag_with: bytes | None = None) -> None:
    """Rewrite a synthesis entry consistently so that it certifies probability 1 everywhere.

    V becomes 1 (satisfaction) or 0 (violation); the arrays' checksum and the old digest are recomputed
    as the old code did; the tag is computed under ``tag_with`` (a forger's own key by default, as one
    who cannot read the user's key would have to), and the user's key id is kept.
    """
    rec = json.loads(entry.read_text())
    with np.load(entry.with_suffix(".npz"), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    certain = 1.0 if rec["meta"]["problem"] == "satisfaction" else 0.0
    arrays["V"] = np.full_like(arrays["V"], certain)
    data = npz_bytes(arrays)
    entry.with_suffix(".npz").write_bytes(data)
    rec["npz_sha256"] = hashlib.sha256(data).hexdigest()
    rec["digest"] = old_digest(rec)
    rec["hmac"] = entry_tag(tag_with if tag_with is not None else secrets.token_bytes(32), rec["key"], rec["type"],
                            data, rec["meta"])
    entry.write_text(json.dumps(rec))


def synthesis_entries(cache: Path) -> list[Path]:
    return sorted((cache / "synthesis").glob("*.json"))


@pytest.fixture
def own_key(tmp_path, monkeypatch):
    """A fresh key file for one test (``REPRO_CACHE_KEY``), not yet created."""
    path = tmp_path / "key" / "cache.key"
    monkeypatch.setenv("REPRO_CACHE_KEY", str(path))
    return path


# ------------------------------------------------------------------------- (a) the audit's case, API
def test_a_consistently_rewritten_entry_is_a_miss_through_the_api(tmp_path):
    """V set to 1, checksum and old digest recomputed, a well-formed tag under another key: set aside
    with a warning and recomputed, the true guarantee (0.0438, not 1.0)."""
    cache = tmp_path / "cache"
    problem = repro.Problem.from_experiment("quadrotor_psi3", SMALL, cache_dir=cache)
    first = problem.solve()
    truth = first.guarantee_at(problem.x0)
    assert 0.01 < truth < 0.1 and not first.cache_hits["synthesis"]
    assert problem.solve().cache_hits["synthesis"]                           # the entry is used when intact
    (entry,) = synthesis_entries(cache)
    forge_certainty(entry)
    with pytest.warns(RuntimeWarning, match=r"fails its authentication .* may have been tampered with") as rec:
        again = problem.solve()
    assert any(str(entry.with_suffix("")) in str(w.message) for w in rec)  # the warning names the entry
    assert not again.cache_hits["synthesis"]
    assert again.guarantee_at(problem.x0) == truth
    assert list(entry.parent.glob(f"{entry.name}.corrupt-*"))              # set aside, not deleted
    assert problem.solve().cache_hits["synthesis"]                           # the recomputed entry is used
    # the same rewrite tagged with the user's key (only whoever can read the key file can do this) is
    # served: the tag is all that stands between this forgery and a certificate of 1.0
    forge_certainty(entry, tag_with=cache_secret(cache))
    assert problem.solve().guarantee_at(problem.x0) == 1.0


# ------------------------------------------------------------------------- (b) copies, old entries
def _value(x: float):
    from repro.core.synthesis import SynthesisResult

    return SynthesisResult(problem="satisfaction", V=np.full((1, 2), x), V_phi=np.zeros(1),
                           policy=np.zeros((1, 1, 2), np.int16), adversary=None, epsilon=0.1, delta=0.0)


def _cached(key: str, x: float, cfg: dict, calls: list) -> tuple[float, bool]:
    value, hit = cached("synthesis", key, lambda: calls.append(x) or _value(x), cfg, kind="SynthesisResult")
    return float(value.V[0, 0]), hit


def test_an_entry_copied_under_another_key_is_a_miss(tmp_path):
    cfg, calls = {"dir": str(tmp_path)}, []
    ka, kb = content_key("a"), content_key("b")
    assert _cached(ka, 0.25, cfg, calls) == (0.25, False)
    assert _cached(kb, 0.75, cfg, calls) == (0.75, False)
    a, b = tmp_path / "synthesis" / ka, tmp_path / "synthesis" / kb
    for suffix in (".json", ".npz"):                                    # a's entry copied over b's
        b.with_suffix(suffix).write_bytes(a.with_suffix(suffix).read_bytes())
    with pytest.warns(RuntimeWarning, match="written under another key"):
        assert _cached(kb, 0.75, cfg, calls) == (0.75, False)
    # the copy with its recorded key rewritten too: the tag binds the content key
    for suffix in (".json", ".npz"):
        b.with_suffix(suffix).write_bytes(a.with_suffix(suffix).read_bytes())
    rec = json.loads(b.with_suffix(".json").read_text())
    rec["key"] = kb
    b.with_suffix(".json").write_text(json.dumps(rec))
    with pytest.warns(RuntimeWarning, match="may have been tampered with"):
        assert _cached(kb, 0.75, cfg, calls) == (0.75, False)
    assert _cached(kb, 0.75, cfg, calls) == (0.75, True) and _cached(ka, 0.25, cfg, calls) == (0.25, True)
    assert calls == [0.25, 0.75, 0.75, 0.75]


def test_an_entry_of_the_format_before_the_tag_is_a_miss(tmp_path):
    """An entry as the previous version wrote it (digest, no tag), at the current key: set aside, recomputed."""
    cfg, calls, key = {"dir": str(tmp_path)}, [], content_key("old")
    _cached(key, 0.5, cfg, calls)
    stem = tmp_path / "synthesis" / key
    rec = json.loads(stem.with_suffix(".json").read_text())
    old = {k: rec[k] for k in ("type", "key", "npz_sha256", "meta")}
    stem.with_suffix(".json").write_text(json.dumps({**old, "digest": old_digest(old)}))
    with pytest.warns(RuntimeWarning, match="no authentication tag"):
        assert _cached(key, 0.5, cfg, calls) == (0.5, False)
    assert calls == [0.5, 0.5]


def test_each_users_entries_are_misses_for_the_others(tmp_path, monkeypatch):
    """One cache folder, two users' keys: each recomputes (a warning names the other key), none is served
    the other's entry."""
    cfg, calls, key = {"dir": str(tmp_path / "shared")}, [], content_key("shared")
    alice, bob = tmp_path / "alice" / "cache.key", tmp_path / "bob" / "cache.key"
    monkeypatch.setenv("REPRO_CACHE_KEY", str(alice))
    assert _cached(key, 0.5, cfg, calls) == (0.5, False)
    assert _cached(key, 0.5, cfg, calls) == (0.5, True)
    monkeypatch.setenv("REPRO_CACHE_KEY", str(bob))
    with pytest.warns(RuntimeWarning, match="tagged with another secret key"):
        assert _cached(key, 0.5, cfg, calls) == (0.5, False)
    assert _cached(key, 0.5, cfg, calls) == (0.5, True)
    monkeypatch.setenv("REPRO_CACHE_KEY", str(alice))
    with pytest.warns(RuntimeWarning, match="tagged with another secret key"):
        assert _cached(key, 0.5, cfg, calls) == (0.5, False)
    assert len(calls) == 3 and alice.read_bytes() != bob.read_bytes()


# ------------------------------------------------------------------------- (c) the key file
def test_a_key_file_open_to_others_is_refused_and_nothing_is_read(tmp_path, own_key):
    """A 0644 key (that others could have read, and forged with): a warning naming the file and the fix,
    the problem solved without the cache — the true guarantee, though the cache holds a forgery tagged
    with that very key — and nothing written."""
    cache = tmp_path / "cache"
    problem = repro.Problem.from_experiment("quadrotor_psi3", SMALL, cache_dir=cache)
    truth = problem.solve().guarantee_at(problem.x0)
    (entry,) = synthesis_entries(cache)
    forge_certainty(entry, tag_with=own_key.read_bytes())          # a forger who could read the key
    os.chmod(own_key, 0o644)
    before = sorted(p.name for p in (cache / "synthesis").iterdir())
    refused = rf"{re.escape(str(own_key))} is open to group or others \(mode 0644\).*chmod 600"
    with pytest.warns(RuntimeWarning, match=refused):
        solution = problem.solve()
    assert solution.guarantee_at(problem.x0) == truth and not solution.cache_hits["synthesis"]
    assert sorted(p.name for p in (cache / "synthesis").iterdir()) == before   # nothing set aside or written
    os.chmod(own_key, 0o600)                                        # the user's own key again: it is served
    assert problem.solve().guarantee_at(problem.x0) == 1.0


def test_the_key_file_is_created_private_in_the_per_user_config_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("REPRO_CACHE_KEY")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    assert key_file() == default_key_file() == tmp_path / "config" / "repro" / "cache.key"
    key = cache_secret(tmp_path / "cache")
    path = key_file()
    assert len(key) == 32 and path.read_bytes() == key and cache_secret(tmp_path / "cache") == key
    assert path.stat().st_mode & 0o777 == 0o600 and path.parent.stat().st_mode & 0o777 == 0o700
    assert sorted(p.name for p in path.parent.iterdir()) == ["cache.key"]       # no temporary file left


def _not_mine(path: Path, monkeypatch) -> None:
    monkeypatch.setattr(os, "geteuid", lambda: os.stat(path).st_uid + 1)


@pytest.mark.parametrize("fault, needle", [
    ("short", "holds 31 bytes, not 32"),
    ("folder", "is not a regular file"),
    ("not mine", "belongs to uid"),
    ("group writable", r"open to group or others \(mode 0620\)"),
    ("inside the cache", "lies inside the cache folder"),
])
def test_an_unusable_key_file_means_a_warning_and_no_cache(tmp_path, own_key, monkeypatch, fault, needle):
    cache = tmp_path / "cache"
    cfg, calls, key = {"dir": str(cache)}, [], content_key(fault)
    cache_secret(cache)                                             # a good key, then spoilt
    if fault == "short":
        own_key.write_bytes(own_key.read_bytes()[:31])
    elif fault == "folder":
        own_key.unlink()
        own_key.mkdir()
    elif fault == "not mine":
        _not_mine(own_key, monkeypatch)
    elif fault == "group writable":
        os.chmod(own_key, 0o620)
    else:
        monkeypatch.setenv("REPRO_CACHE_KEY", str(cache / "synthesis" / "cache.key"))
    for _ in range(2):
        with pytest.warns(RuntimeWarning, match=rf"\[REPRO_CACHE_KEY\] the cache's key file .*{needle}.*Fix:"):
            assert _cached(key, 0.5, cfg, calls) == (0.5, False)
    assert len(calls) == 2 and not (cache / "synthesis" / f"{key}.json").exists()
    assert not (cache / "synthesis" / "cache.key").exists()        # never created inside the cache


@pytest.mark.parametrize("value", ["cache.key", "relative/cache.key", "/tmp/keys/", "/tmp/keys/.", "/tmp/.."])
def test_a_bad_repro_cache_key_is_refused_naming_it(value):
    with pytest.raises(ConfigError, match=r"REPRO_CACHE_KEY.*absolute path of a file") as info:
        check_environment({"REPRO_CACHE_KEY": value})
    assert info.value.key == "REPRO_CACHE_KEY" and info.value.fix


def test_the_cli_refuses_a_relative_repro_cache_key(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "repro", *LANE], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, REPRO_CACHE_KEY="cache.key"))
    assert proc.returncode == 2 and proc.stderr.startswith("repro: error: [REPRO_CACHE_KEY]"), proc.stderr[-2000:]
    assert not (tmp_path / "cache.key").exists()


# ------------------------------------------------------------------------- (d) one key for parallel jobs
def _create(path: str, barrier, out) -> None:
    os.environ["REPRO_CACHE_KEY"] = path
    barrier.wait()
    try:
        out.put(cache_secret().hex())
    except Exception as exc:  # noqa: BLE001 - reported to the test, which fails on it
        out.put(repr(exc))


def _no_hard_links(src, dst, **kw):
    raise OSError(errno.EPERM, "Operation not permitted", str(src))


@pytest.mark.parametrize("links", ["hard links", "no hard links (O_EXCL)"])
def test_processes_creating_the_key_at_once_end_with_one_key(tmp_path, monkeypatch, links):
    """Parallel sweep jobs that find no key all create one at once (a barrier): they end with the same key,
    the file's, and no temporary file is left; also where the file system has no hard links."""
    if links != "hard links":
        monkeypatch.setattr(os, "link", _no_hard_links)          # inherited by the forked processes
    ctx = multiprocessing.get_context("fork")
    n, rounds = 4, 12
    for r in range(rounds):
        path = tmp_path / f"round{r}" / "cache.key"
        barrier, out = ctx.Barrier(n), ctx.Queue()
        procs = [ctx.Process(target=_create, args=(str(path), barrier, out)) for _ in range(n)]
        for p in procs:
            p.start()
        keys = [out.get(timeout=60) for _ in range(n)]
        for p in procs:
            p.join(timeout=60)
            assert p.exitcode == 0
        assert set(keys) == {path.read_bytes().hex()}, (r, keys)
        assert sorted(p.name for p in path.parent.iterdir()) == ["cache.key"]


# ------------------------------------------------------------------------- (e) the audit's case, CLI
def test_a_forged_entry_does_not_change_what_the_command_line_certifies(tmp_path):
    env = dict(os.environ, REPRO_CACHE_DIR=str(tmp_path / "cache"), REPRO_LOCK_DIR=str(tmp_path / "locks"))

    def run(name: str) -> tuple[dict, str]:
        proc = subprocess.run([sys.executable, "-m", "repro", *LANE, f"hydra.run.dir={tmp_path / name}"],
                              cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads((tmp_path / name / "results.json").read_text()), proc.stdout + proc.stderr

    first, _ = run("first")
    assert 0.9 < first["guarantee"] < 0.99
    entries = synthesis_entries(tmp_path / "cache")
    assert entries
    for entry in entries:
        forge_certainty(entry)
    second, out = run("second")
    assert second["guarantee"] == first["guarantee"] and second["cache_hits"]["synthesis"] is False
    assert "may have been tampered with" in out and "P_f ≥ 100.000 %" not in out


def test_an_entry_of_other_code_is_a_miss(tmp_path, monkeypatch):
    """The content key carries the package's source digest: a value cached by other code of the same
    version number (an edit, another commit, the rounding bound before issue 33) is computed again."""
    from repro.relation import Relation

    def relation(eps: float) -> Relation:
        return Relation(M=[[1.0]], K=[[0.0]], L=None, epsilon=eps, delta=0.0, R_tilde=[[1.0]])

    cfg = {"enabled": True, "dir": str(tmp_path)}
    key = content_key("test-source", 1)
    cached("relation", key, lambda: relation(0.1), cfg, kind="Relation")
    assert cached("relation", key, lambda: relation(0.3), cfg, kind="Relation")[1]     # this code: a hit
    import repro.framework.cache as cache

    monkeypatch.setattr(cache, "package_digest", lambda: "0" * 64)
    other = content_key("test-source", 1)
    assert other != key
    value, hit = cached("relation", other, lambda: relation(0.2), cfg, kind="Relation")
    assert not hit and value.epsilon == 0.2
