"""Files that are either complete or absent: atomic writes, run-output sets with a manifest,
and cache entries that carry data only (arrays plus JSON, never pickles).

Run outputs
-----------
A run writes its files (``results.json``, ``values.npz``, ``policy.npz``, figures, CSVs)
through :class:`RunOutput`: each file goes to a temporary name in the run directory and is
renamed into place, and ``manifest.json`` — the SHA-256 of every file of the set — is
written last, after any old manifest was removed first.  A reader (:func:`read_run`, the
report, the tracker) trusts a set only when its manifest exists and every checksum matches,
so a failure between two writes (a full disk, a kill) leaves a set that is recognisably
incomplete, never one that looks complete but mixes two runs.

Cache entries
-------------
An entry is ``<key>.npz`` (arrays, read with ``allow_pickle=False``) and ``<key>.json``
(the type, the content key, the scalars, the SHA-256 of the ``.npz``, the id of the secret
key and an HMAC-SHA-256 tag), written in that order.  The tag (:func:`entry_tag`) is keyed
with the user's secret (:func:`repro.framework.cache.cache_secret`, never stored in the
cache) and covers everything :func:`load_entry` returns: the content key, the type, the
``.npz``'s bytes (every array's name, dtype, shape and data) and the metadata; it is checked
before any array is parsed.  Only the types registered in :data:`CODECS` can be stored;
decoding builds them from plain data, so nothing in a cache can run code.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import hmac
import io as _io
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from repro.errors import ReproError

MANIFEST = "manifest.json"


class OutputError(ReproError, OSError):
    """A run's outputs could not be written (full disk, no permission)."""


def json_default(obj: Any) -> Any:
    """JSON for numpy scalars and arrays."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj)}")


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _umask() -> int:
    """The process's umask, read without changing it (``/proc/self/status``), else by setting it back."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode of a new file under the user's umask (``0o666 & ~umask``, as ``open`` gives)."""
    return 0o666 & ~_umask()


def _temp_beside(path: Path, data: bytes) -> str:
    """``data`` written and synced to a new temporary file (created exclusively, mode :func:`file_mode`)
    in ``path``'s folder; returns its name.  The temporary file is removed if the write fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as fh:
            view = memoryview(data)
            while view:                            # unbuffered, to the descriptor: a short write is resumed
                view = view[os.write(fh.fileno(), view):]
            os.fsync(fh.fileno())
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return tmp


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory and a rename.

    The file gets the mode any new file of the user gets (``0o666`` less the umask), not the
    0600 of the temporary file.

    Raises
    ------
    OSError
        When the disk is full or the directory is not writable; the temporary file is removed.
        The callers say what was being written (:class:`RunOutput`: an :class:`OutputError`
        naming ``hydra.run.dir``; the cache: a warning).
    """
    path = Path(path)
    tmp = None
    try:
        tmp = _temp_beside(path, data)
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if exc.filename is None or str(exc.filename) == tmp or str(exc.filename).endswith(".tmp"):
            exc.filename = str(path)           # name the file being written, not its temporary
        raise


def write_files_atomic(files: Mapping[Path, bytes], key: str = "path", fix: str | None = None) -> None:
    """Write several files together: each to a temporary file in its own folder first, then all renamed.

    A full disk or a folder that cannot be written while the temporary files are written leaves none of
    the files changed (the temporary files are removed).  A symlink as a file's final path component is
    refused (nothing is written through it).

    Raises
    ------
    OutputError
        Naming ``key``, for a symlink, a path that is a folder, or a write that fails (full disk, no
        permission); nothing was written.
    """
    fix = fix or f"choose a writable {key} on a disk with free space"
    for path in files:
        if path.is_symlink():
            raise OutputError(f"{path} is a symlink (to {os.readlink(path)}); nothing is written through it, and "
                              "nothing was written", key=key, fix=f"remove the symlink {path}, or write elsewhere")
        if path.is_dir():
            raise OutputError(f"{path} is a folder; nothing was written", key=key, fix=fix)
    temps: list[tuple[str, Path]] = []
    path = next(iter(files), Path("."))
    try:
        try:
            for path, data in files.items():
                temps.append((_temp_beside(path, data), path))
            for tmp, path in temps:
                os.replace(tmp, path)
        except OSError as exc:
            what = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
            where = exc.filename if exc.filename and not str(exc.filename).endswith(".tmp") else path
            raise OutputError(f"cannot write {where}: {what}; none of {', '.join(p.name for p in files)} was "
                              "changed", key=key, fix=fix) from None
    finally:
        for tmp, _ in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def save_figure_atomic(path: Path, draw: Callable[[Path], None]) -> None:
    """Draw a figure to a fresh temporary name in the same folder (``draw(tmp)``), then rename it to ``path``.

    The temporary file is created exclusively (``mkstemp``): a file or link planted at a predictable
    temporary name is never written through.

    Raises
    ------
    OSError
        When drawing or renaming fails; the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    try:
        os.fchmod(fd, file_mode())             # the mode of any new file of the user, not mkstemp's 0600
    finally:
        os.close(fd)
    try:
        draw(Path(tmp))
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and (exc.filename is None or str(exc.filename) == tmp):
            exc.filename = str(path)
        raise


def _output_error(path: Path, exc: OSError) -> OutputError:
    what = "the disk is full" if exc.errno == errno.ENOSPC else f"{exc.strerror or exc}"
    return OutputError(f"cannot write {path}: {what}; nothing was half-written (files of this run "
                       "without a valid manifest.json are ignored by every reader)", key="hydra.run.dir",
                       fix="free disk space or choose a writable hydra.run.dir")


def npz_bytes(arrays: Mapping[str, np.ndarray], compressed: bool = False) -> bytes:
    """The bytes of an ``.npz`` file of plain (non-object) arrays."""
    for name, a in arrays.items():
        if np.asarray(a).dtype.kind == "O":
            raise TypeError(f"array {name!r} has dtype object; only plain arrays are stored")
    buf = _io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return buf.getvalue()


def json_bytes(record: Any) -> bytes:
    """Indented JSON (numpy scalars and arrays converted)."""
    return json.dumps(record, indent=2, default=json_default).encode()


# ----------------------------------------------------------------------------- run outputs
@dataclass
class RunOutput:
    """The files of one run, committed together by a manifest (a context manager).

    ``with RunOutput(out_dir) as out: out.write("results.json", data) ...`` removes an old
    manifest on entry and writes the new one on a clean exit only.
    """

    directory: Path
    files: dict[str, str] = field(default_factory=dict)

    def __enter__(self) -> "RunOutput":
        self.directory = Path(self.directory)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            with contextlib.suppress(FileNotFoundError):
                (self.directory / MANIFEST).unlink()
        except OSError as exc:
            raise _output_error(self.directory / MANIFEST, exc) from None
        return self

    def write(self, name: str, data: bytes) -> Path:
        """Write one file of the set atomically and record its checksum."""
        path = self.directory / name
        try:
            write_atomic(path, data)
        except OSError as exc:
            raise _output_error(path, exc) from None
        self.files[name] = hashlib.sha256(data).hexdigest()
        return path

    def add(self, name: str) -> None:
        """Record a file another writer (e.g. matplotlib) put into the directory."""
        self.files[name] = sha256_file(self.directory / name)

    def save_figure(self, name: str, draw: Callable[[Path], None]) -> None:
        """Draw a figure to a temporary name, then move it into place and record it."""
        final = self.directory / name
        try:
            save_figure_atomic(final, draw)
        except OSError as exc:
            raise _output_error(final, exc) from None
        self.add(name)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            path = self.directory / MANIFEST
            try:
                write_atomic(path, json_bytes({"files": self.files}))
            except OSError as exc:
                raise _output_error(path, exc) from None


def manifest_ok(directory: Path) -> bool:
    """True when ``directory`` holds a manifest whose every checksum matches."""
    return not manifest_problems(directory)


def manifest_problems(directory: Path) -> list[str]:
    """What is wrong with the run set in ``directory``, one phrase per fault (empty: complete).

    E.g. ``"values.npz is missing"``, ``"results.json does not match its checksum in
    manifest.json (edited or half-written)"``, ``"manifest.json is missing"``.
    """
    directory = Path(directory)
    try:
        files = json.loads((directory / MANIFEST).read_text())["files"]
        items = list(files.items())
    except FileNotFoundError:
        return [f"{MANIFEST} is missing (the run did not finish writing its files)"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        return [f"{MANIFEST} cannot be read ({type(exc).__name__})"]
    out = []
    for name, digest in items:
        try:
            actual = sha256_file(directory / name)
        except FileNotFoundError:
            out.append(f"{name} is missing")
            continue
        except OSError as exc:
            out.append(f"{name} cannot be read ({exc.strerror or exc})")
            continue
        if actual != digest:
            out.append(f"{name} does not match its checksum in {MANIFEST} (edited or half-written)")
    return out


def read_run(directory: Path) -> dict[str, Any] | None:
    """``results.json`` of a complete run set, else None."""
    if not manifest_ok(directory):
        return None
    try:
        return json.loads((Path(directory) / "results.json").read_text())
    except (OSError, ValueError):
        return None


# ----------------------------------------------------------------------------- cache entries
def _relation_codec():
    from repro.core.models import Box
    from repro.relation import Relation

    def encode(rel: Relation) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays = {"M": np.asarray(rel.M, float), "K": np.asarray(rel.K, float)}
        for name in ("L", "R_tilde", "R_r"):
            if getattr(rel, name) is not None:
                arrays[name] = np.asarray(getattr(rel, name), float)
        meta = {"epsilon": float(rel.epsilon), "delta": float(rel.delta),
                "kappa": None if rel.kappa is None else float(rel.kappa), "source": str(rel.source),
                "u_prime": None if rel.u_prime is None else {"lo": rel.u_prime.lo.tolist(),
                                                             "hi": rel.u_prime.hi.tolist()},
                "verification": _plain(rel.verification), "search": _plain(rel.search)}
        return arrays, meta

    def decode(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> Relation:
        up = meta.get("u_prime")
        return Relation(M=arrays["M"], K=arrays["K"], L=arrays.get("L"), epsilon=float(meta["epsilon"]),
                        delta=float(meta["delta"]), kappa=meta.get("kappa"), R_tilde=arrays.get("R_tilde"),
                        u_prime=None if up is None else Box(up["lo"], up["hi"]), source=str(meta["source"]),
                        verification=meta.get("verification"), R_r=arrays.get("R_r"), search=meta.get("search"))

    return Relation, encode, decode


def _synthesis_codec():
    from repro.core.synthesis import SynthesisResult

    def encode(res: SynthesisResult) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays = {"V": res.V, "V_phi": res.V_phi, "policy": res.policy}
        if res.adversary is not None:
            arrays["adversary"] = res.adversary
        meta = {"problem": res.problem, "epsilon": float(res.epsilon), "delta": float(res.delta),
                "operator": res.operator, "evaluated": bool(res.evaluated), "seconds": float(res.seconds),
                "meta": _plain(res.meta)}
        return arrays, meta

    def decode(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> SynthesisResult:
        return SynthesisResult(problem=str(meta["problem"]), V=arrays["V"], V_phi=arrays["V_phi"],
                               policy=arrays["policy"], adversary=arrays.get("adversary"),
                               epsilon=float(meta["epsilon"]), delta=float(meta["delta"]),
                               operator=str(meta["operator"]), evaluated=bool(meta["evaluated"]),
                               seconds=float(meta["seconds"]), meta=dict(meta.get("meta") or {}))

    return SynthesisResult, encode, decode


#: The types a cache entry may hold: name → factory of (type, encode, decode).
CODECS: dict[str, Callable[[], tuple[type, Callable, Callable]]] = {
    "Relation": _relation_codec, "SynthesisResult": _synthesis_codec}


def _plain(obj: Any) -> Any:
    """JSON-compatible copy of nested containers (numpy scalars/arrays converted, inf kept)."""
    if obj is None:
        return None
    return json.loads(json.dumps(obj, default=json_default))


class EntryError(ValueError):
    """A cache entry that is unreadable, fails its checksum or holds the wrong type."""


class EntryAuthError(EntryError):
    """A cache entry whose HMAC tag does not match its content (it may have been tampered with)."""


class EntryKeyMismatch(EntryError):
    """A cache entry tagged with another secret key (another user's, or one since replaced)."""


#: What an entry's tag means; part of every tag, so a tag of another format never verifies.
ENTRY_FORMAT = "repro cache entry, HMAC-SHA-256, format 2"


def _canonical(obj: Any) -> bytes:
    """The canonical JSON of ``obj`` (sorted keys, no spaces, numpy converted)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=json_default).encode()


def key_id(secret: bytes) -> str:
    """A public name of a secret key (HMAC of a constant, 64 bits): tells one key from another."""
    return hmac.new(secret, f"{ENTRY_FORMAT}: key id".encode(), hashlib.sha256).hexdigest()[:16]


def entry_tag(secret: bytes, key: str | None, kind: str, npz: bytes, meta: Any) -> str:
    """HMAC-SHA-256 under ``secret`` of an entry: its content key, type, ``.npz`` bytes and metadata.

    Each part is length-prefixed (8 bytes, big-endian), after :data:`ENTRY_FORMAT`, so no
    two different entries have the same message.  ``meta`` is taken as JSON reads it back
    (canonical JSON of the parsed metadata), which is what the decoder is given.
    """
    mac = hmac.new(secret, digestmod=hashlib.sha256)
    for part in (ENTRY_FORMAT.encode(), _canonical(key), kind.encode(), npz, _canonical(meta)):
        mac.update(len(part).to_bytes(8, "big"))
        mac.update(part)
    return mac.hexdigest()


def save_entry(stem: Path, value: Any, key: str | None = None, *, secret: bytes) -> None:
    """Write ``value`` (a type of :data:`CODECS`) as ``<stem>.npz`` then ``<stem>.json``.

    The JSON holds the type, the full ``key`` the entry is written under, the checksum of the
    arrays, the metadata, the :func:`key_id` of ``secret`` and the :func:`entry_tag` of all of
    these under ``secret``.
    """
    name = type(value).__name__
    if name not in CODECS:
        raise TypeError(f"no cache codec for {name}")
    _, encode, _ = CODECS[name]()
    arrays, meta = encode(value)
    data = npz_bytes(arrays)
    write_atomic(stem.with_suffix(".npz"), data)
    meta = json.loads(json.dumps(meta, default=json_default))          # as load_entry will read it
    record = {"type": name, "key": key, "npz_sha256": hashlib.sha256(data).hexdigest(), "meta": meta,
              "key_id": key_id(secret), "hmac": entry_tag(secret, key, name, data, meta)}
    write_atomic(stem.with_suffix(".json"), json.dumps(record, default=json_default).encode())


def load_entry(stem: Path, expected: str, key: str | None = None, *, secret: bytes) -> Any:
    """Read an entry written by :func:`save_entry` with the same ``secret``; ``FileNotFoundError`` when absent.

    Raises
    ------
    EntryKeyMismatch
        When the entry was tagged with another secret key (its :func:`key_id` differs).
    EntryAuthError
        When its HMAC tag does not match its content under ``secret``, or it has none (written
        by an older version): it may have been tampered with.
    EntryError
        When the JSON is unreadable, the type is not ``expected``, the entry was written under
        another key than ``key`` (an entry copied over another), the ``.npz`` does not match its
        checksum, or the arrays do not decode (no pickle is ever loaded).  The tag is checked
        before the arrays are parsed.
    """
    try:
        record = json.loads(stem.with_suffix(".json").read_text())
    except (FileNotFoundError, NotADirectoryError):
        raise FileNotFoundError(stem) from None
    except ValueError as exc:
        raise EntryError(f"unreadable metadata ({exc})") from None
    if not isinstance(record, dict) or record.get("type") != expected or expected not in CODECS:
        raise EntryError(f"holds {record.get('type') if isinstance(record, dict) else record!r}, "
                         f"expected {expected}")
    if key is not None and record.get("key") != key:
        raise EntryError(f"was written under another key ({str(record.get('key'))[:16]}…)")
    tag = record.get("hmac")
    if not isinstance(tag, str):
        raise EntryAuthError("has no authentication tag (written by an older version of repro, or edited)")
    ours = key_id(secret)
    if record.get("key_id") != ours:
        raise EntryKeyMismatch(f"was tagged with another secret key (key id {str(record.get('key_id'))[:16]}, "
                               f"this user's is {ours})")
    path = stem.with_suffix(".npz")
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != record.get("npz_sha256"):
        raise EntryError("the arrays do not match their checksum")
    if not hmac.compare_digest(tag.encode(), entry_tag(secret, record.get("key"), expected, data,
                                                       record.get("meta")).encode()):
        raise EntryAuthError("fails its authentication (its HMAC-SHA-256 tag does not match its content): "
                             "it may have been tampered with")
    try:
        with np.load(_io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        _, _, decode = CODECS[expected]()
        return decode(arrays, record.get("meta") or {})
    except Exception as exc:  # noqa: BLE001 - any undecodable entry is rejected, never trusted
        raise EntryError(f"undecodable ({type(exc).__name__}: {exc})") from None


def entry_files(stem: Path) -> Iterator[Path]:
    """The files of an entry that exist."""
    for suffix in (".npz", ".json"):
        p = stem.with_suffix(suffix)
        if p.exists():
            yield p
