"""A content-addressed cache for expensive stages (relation search, synthesis), authenticated
with a per-user secret key that lives outside the cache.

An entry's key is the SHA-256 of the canonical JSON of the content of everything the
stage reads (:func:`fingerprint` of its inputs), of the package version and of the package's
source (:func:`repro.base.numba_cache.package_digest`).  Entries are
data only — arrays in an ``.npz`` read with ``allow_pickle=False`` and JSON metadata with
the type and the checksum of the arrays (:mod:`repro.framework.io`) — written atomically under a
per-entry file lock, so parallel sweep jobs compute a stage once and never see a torn
file.  An entry that fails its checksum or its authentication, does not decode or holds another
type is set aside (renamed ``*.corrupt-<time>``), reported and recomputed; a cache directory that
cannot be written means a warning and a run without caching.  A job waits for the lock of an
entry another job is computing at most ``REPRO_LOCK_TIMEOUT`` seconds (60); then it warns,
naming the holder (pid, host, since when, command), and computes the stage without the cache.
The directory is ``cache.dir``, else ``$REPRO_CACHE_DIR``, else ``./.cache/repro``.

Authentication
--------------
A cached value is not derived again when it is read (only a cached relation is verified again,
by :mod:`repro.framework.stages`), so a checksum anyone can recompute would let whoever can write
the cache decide what the tool certifies.  Every entry therefore carries an HMAC-SHA-256 tag
(:func:`repro.framework.io.entry_tag`) under a 32-byte secret key over everything
:func:`~repro.framework.io.load_entry` returns: the entry's content key, its type, the ``.npz``'s
bytes (each array's name, dtype, shape and data) and the JSON metadata.  The tag is checked before
any array is parsed.  An entry whose tag does not match is set aside (``*.corrupt-<time>``) with a
warning that it may have been tampered with, and recomputed; an entry without a tag (written
before cache format :data:`VERSION` ``6``, whose keys differ anyway) likewise.

*The key file* is ``$REPRO_CACHE_KEY`` (an absolute path, parsed in :mod:`repro.base.environment`),
else :func:`default_key_file`: ``cache.key`` in the per-user config folder
(``platformdirs.user_config_dir("repro")``, ``~/.config/repro/cache.key`` on Linux).  It is
created on first use: :data:`KEY_BYTES` bytes of :func:`secrets.token_bytes` are written to a
temporary file of mode 0600 in the key's folder (created 0700 when missing) and hard-linked to
the key's name (``os.link``, which fails when the name exists); where the file system has no hard
links, the key is written with ``os.open(O_CREAT | O_EXCL)``.  Either way the first of several
parallel sweep jobs to create the key wins and the others read the winner's key, so they never
end with different keys, and no job ever sees a half-written key.  A key file is used only when it
is a regular file owned by this user, without any permission for group or others (0600 or 0400),
of exactly :data:`KEY_BYTES` bytes, and not inside the cache folder (whoever can write the cache
could write it there).  Otherwise, or when it cannot be created or read, a warning names the file
and the fix, and the stage runs without the cache (nothing read, nothing written): never a
crash, and never an entry trusted without its tag.

*What an attacker who can write the cache folder, but cannot read the key file, can do*: delete,
truncate or corrupt entries (they are recomputed: the run takes longer, its numbers do not
change), hold an entry's lock (a wait of ``REPRO_LOCK_TIMEOUT``, then the stage is computed without
the cache), fill the disk (the run goes on without storing), and replay an authentic entry of this
user's (an earlier one at the same place, or one copied from elsewhere) only under the content key it
was written for: the key is the hash of the stage's inputs and of the package's version and source,
so a replayed entry answers the very question it was computed for, by this very code.  They
cannot make the tool serve a value it did not compute: an entry edited, forged with every checksum
recomputed, copied under another content key, of another type or without a tag is a miss.  The
tag does not hide anything: entries are readable by whoever can read the cache.

*An attacker who can read the key file* — the same user, or root — can forge any entry; nothing
in the cache protects against them.  Keep the key private (never in a synced, shared or
version-controlled folder, never inside the cache).  Deleting the key makes every entry a miss
(recomputed and tagged under a new key).

*A cache shared between users* (one ``cache.dir`` for a group) is shared in name only: each user
has their own key, so each user's entries are misses for the others, recomputed and overwritten
(a warning says the entry was tagged with another key).  Give each user their own ``cache.dir``;
sharing one key file between users would let each forge what the others are certified.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import secrets
import stat
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping, TypeVar

from repro.base.environment import file, folder, seconds
from repro.base.numba_cache import package_digest
from repro.base.schemas import CacheSchema
from repro.errors import LockTimeout, ReproError
from repro.framework.io import EntryAuthError, EntryError, EntryKeyMismatch, entry_files, load_entry, save_entry
from repro.framework.locks import file_lock

T = TypeVar("T")
VERSION = "6"  # bump when a cached stage or the entries change meaning (5: exact cell centres; 6: HMAC tags)
#: The size of the cache's secret key, in bytes.
KEY_BYTES = 32
#: The key file's name in the per-user config folder (:func:`default_key_file`).
KEY_NAME = "cache.key"
#: Seconds a process that lost the race to create the key waits for the winner to write it (no hard links).
KEY_WRITE_WAIT = 2.0


class CacheKeyError(ReproError, OSError):
    """The cache's secret key file cannot be used: permissions, owner, size, place, or I/O.

    The cache turns it into a warning and runs the stage without the cache.
    """


def cache_dir(cfg: CacheSchema | Mapping | None = None) -> Path:
    """Where entries live: ``cache.dir``, else ``$REPRO_CACHE_DIR``, else ``./.cache/repro``."""
    where = cfg.dir if isinstance(cfg, CacheSchema) else (cfg or {}).get("dir")
    if where:
        return Path(where)
    env = folder("REPRO_CACHE_DIR")
    return env if env is not None else Path.cwd() / ".cache" / "repro"


def default_key_file() -> Path:
    """The key file when ``REPRO_CACHE_KEY`` is unset: ``cache.key`` in the per-user config folder."""
    import platformdirs

    return Path(platformdirs.user_config_dir("repro")) / KEY_NAME


def key_file() -> Path:
    """The cache's key file: ``$REPRO_CACHE_KEY``, else :func:`default_key_file`."""
    chosen = file("REPRO_CACHE_KEY")
    return chosen if chosen is not None else default_key_file()


def _key_error(path: Path, problem: str, fix: str) -> CacheKeyError:
    return CacheKeyError(f"the cache's key file {path} {problem}; the stage runs without the cache",
                         key="REPRO_CACHE_KEY", fix=fix)


def _inside(path: Path, directory: Path) -> bool:
    """Whether ``path`` is ``directory`` or lies under it (symlinks resolved)."""
    p, d = Path(os.path.realpath(path)), Path(os.path.realpath(directory))
    return p == d or d in p.parents


def _read_key(path: Path) -> bytes:
    """The key in ``path``, after checking its type, owner, mode and size; FileNotFoundError when absent."""
    unreadable = f"make {path} a readable file of yours, or point REPRO_CACHE_KEY elsewhere"
    renew = f"remove {path} (a new key is created and every entry is recomputed)"
    flags = os.O_RDONLY | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)                    # O_NONBLOCK: a FIFO planted there cannot make it wait
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise _key_error(path, f"cannot be read ({exc.strerror or exc})", unreadable) from None
    try:
        st = os.fstat(fd)
        data = os.read(fd, KEY_BYTES + 1) if stat.S_ISREG(st.st_mode) else b""
    except OSError as exc:
        raise _key_error(path, f"cannot be read ({exc.strerror or exc})", unreadable) from None
    finally:
        os.close(fd)
    mode = stat.S_IMODE(st.st_mode)
    if not stat.S_ISREG(st.st_mode):
        raise _key_error(path, "is not a regular file", f"{renew}, or point REPRO_CACHE_KEY at a file")
    if st.st_uid != os.geteuid():
        raise _key_error(path, f"belongs to uid {st.st_uid}, not to this user (uid {os.geteuid()})",
                         f"{renew}, or point REPRO_CACHE_KEY at a file of yours")
    if mode & 0o077:
        raise _key_error(path, f"is open to group or others (mode {mode:04o}), and whoever can read it can forge "
                         "cache entries", f"chmod 600 {path}; if others may have read it, {renew}")
    if st.st_size != KEY_BYTES or len(data) != KEY_BYTES:
        raise _key_error(path, f"holds {st.st_size} bytes, not {KEY_BYTES}", renew)
    return data


def _wait_written(path: Path) -> None:
    """Wait until another process's exclusive create of ``path`` holds the whole key, or give up."""
    deadline = time.monotonic() + KEY_WRITE_WAIT
    with contextlib.suppress(OSError):
        while os.stat(path).st_size < KEY_BYTES and time.monotonic() < deadline:
            time.sleep(0.005)


def _create_key(path: Path) -> None:
    """Create ``path`` holding a new random key, unless it exists (then another process won: keep its key).

    The key is written to a private temporary file (mode 0600) and hard-linked to ``path``, so it
    appears complete or not at all and two creators never both succeed; on a file system without hard
    links, ``O_CREAT | O_EXCL`` decides the race instead, and a loser waits (up to
    :data:`KEY_WRITE_WAIT` seconds) until the winner has written the whole key.
    """
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    key = secrets.token_bytes(KEY_BYTES)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")   # mode 0600
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(key)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            os.link(tmp, path)
        except FileExistsError:
            return                                    # another process created it first: its key is the key
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK, errno.ENOSYS):
                raise
            try:                                      # no hard links here: the exclusive create decides
                out = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o600)
            except FileExistsError:
                _wait_written(path)
                return
            with os.fdopen(out, "wb") as fh:
                fh.write(key)
                fh.flush()
                os.fsync(fh.fileno())
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def cache_secret(directory: Path | None = None) -> bytes:
    """The cache's secret key (:data:`KEY_BYTES` bytes) from :func:`key_file`, created when absent.

    Parameters
    ----------
    directory
        The cache folder: a key file inside it is refused.

    Raises
    ------
    CacheKeyError
        When the key file lies inside ``directory``, is not a regular file owned by this user, is
        open to group or others, has the wrong size, or cannot be created or read (the message
        names the file and the fix).
    """
    path = key_file()
    if directory is not None and _inside(path, directory):
        raise _key_error(path, f"lies inside the cache folder {directory}, where whoever can write the cache "
                         "could write the key", "point REPRO_CACHE_KEY outside the cache folder (or unset it: "
                         f"{default_key_file()}), or move the cache (cache.dir, REPRO_CACHE_DIR)")
    try:
        return _read_key(path)
    except FileNotFoundError:
        pass
    try:
        _create_key(path)
    except OSError as exc:
        raise _key_error(path, f"cannot be created ({exc.strerror or exc})",
                         "point REPRO_CACHE_KEY at a file in a writable folder of yours") from None
    try:
        return _read_key(path)
    except FileNotFoundError:
        raise _key_error(path, "vanished right after it was created", "run again; if this repeats, point "
                         "REPRO_CACHE_KEY at a file in a folder only you can write") from None


def fingerprint(obj: Any) -> Any:
    """A canonical JSON-able digest of the *content* of ``obj``.

    Arrays become their dtype, shape and the SHA-256 of their bytes; dataclasses
    their type and every init field; mappings, sequences and sets their items
    (sorted where order carries no meaning); floats their ``repr``.  Anything else
    is refused, so that no input of a stage is summarised by an accident of ``str``.
    """
    import dataclasses

    import numpy as np

    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return repr(obj)
    if isinstance(obj, np.generic):
        return fingerprint(obj.item())
    if isinstance(obj, np.ndarray):
        arr = np.ascontiguousarray(obj)
        if arr.dtype.kind in "OUS":
            return {"array": arr.shape, "items": fingerprint(arr.tolist())}
        return {"dtype": str(arr.dtype), "shape": list(arr.shape),
                "sha256": hashlib.sha256(arr.tobytes()).hexdigest()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"type": f"{type(obj).__module__}.{type(obj).__qualname__}",
                **{f.name: fingerprint(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}}
    if isinstance(obj, Mapping):
        return {"mapping": sorted([str(k), fingerprint(v)] for k, v in obj.items())}
    if isinstance(obj, (set, frozenset)):
        return {"set": sorted(json.dumps(fingerprint(v), sort_keys=True) for v in obj)}
    if isinstance(obj, (list, tuple)):
        return [fingerprint(v) for v in obj]
    raise TypeError(f"no content fingerprint for {type(obj).__name__}")


def content_key(*parts: Any) -> str:
    """SHA-256 of the canonical JSON of the :func:`fingerprint` of ``parts``, of the package version and of
    its source (:func:`~repro.base.numba_cache.package_digest`): an entry computed by other code, even of
    the same version number (an edit, a checkout of another commit), is a miss."""
    from repro._version import __version__

    text = json.dumps([VERSION, __version__, package_digest(), *(fingerprint(p) for p in parts)], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _set_aside(stem: Path, reason: str) -> None:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for f in entry_files(stem):
        with contextlib.suppress(OSError):
            os.replace(f, f.with_name(f"{f.name}.corrupt-{stamp}"))
    warnings.warn(f"cache entry {stem} {reason}; set aside and recomputed", RuntimeWarning, stacklevel=4)


def _load(stem: Path, kind: str, key: str | None, secret: bytes, *, again: bool = False) -> tuple[bool, Any]:
    try:
        return True, load_entry(stem, kind, key, secret=secret)
    except FileNotFoundError:
        return False, None
    except EntryKeyMismatch as exc:
        if not again:       # reported on the first look; the recomputed entry replaces it
            warnings.warn(f"cache entry {stem} {exc}: a cache shared between users (each user's entries are misses "
                          f"for the others), or a new key file {key_file()}; recomputed and stored under this "
                          "user's key (give each user their own cache.dir)", RuntimeWarning, stacklevel=3)
        return False, None
    except EntryAuthError as exc:
        _set_aside(stem, f"{exc} (the key is {key_file()}; check who can write the cache folder)")
        return False, None
    except EntryError as exc:
        _set_aside(stem, f"is not a valid {kind} ({exc})")
        return False, None
    except OSError as exc:
        warnings.warn(f"cache entry {stem} cannot be read ({exc}); recomputing", RuntimeWarning, stacklevel=3)
        return False, None


def cached(stage: str, key: str, compute: Callable[[], T], cfg: CacheSchema | Mapping | None = None, *,
           kind: str) -> tuple[T, bool]:
    """Return ``(value, hit)`` for a stage, computing and storing it on a miss.

    Parameters
    ----------
    stage
        Sub-directory of the cache (``"relation"``, ``"synthesis"``).
    key
        :func:`content_key` of the stage's inputs.
    compute
        Called once on a miss.
    cfg
        The ``cache`` group (``enabled``, ``dir``; its schema or a block); disabled → always compute.
    kind
        The type the entry must hold (a name of :data:`repro.framework.io.CODECS`).

    Warns
    -----
    RuntimeWarning
        When the key file cannot be used (:func:`cache_secret`; the stage is computed without
        the cache), an entry is set aside, the directory is not writable or a lock times out.
    """
    enabled = cfg.enabled if isinstance(cfg, CacheSchema) else (cfg or {}).get("enabled", CacheSchema.enabled)
    if cfg is not None and not enabled:
        return compute(), False
    directory = cache_dir(cfg)
    try:
        secret = cache_secret(directory)
    except CacheKeyError as exc:
        warnings.warn(exc.describe(), RuntimeWarning, stacklevel=2)
        return compute(), False
    stem = directory / stage / key
    hit, value = _load(stem, kind, key, secret)
    if hit:
        return value, True
    try:
        lock = file_lock(stem.with_suffix(".lock"), timeout=seconds("REPRO_LOCK_TIMEOUT"),
                         purpose=f"the cache entry {stem}")
        lock.__enter__()
    except LockTimeout as exc:
        warnings.warn(f"{exc.message}; computing this stage without the cache (REPRO_LOCK_TIMEOUT sets "
                      "the wait)", RuntimeWarning, stacklevel=2)
        return compute(), False
    except OSError as exc:
        warnings.warn(f"the cache directory {stem.parent} is not writable ({exc.strerror or exc}); "
                      "running without caching", RuntimeWarning, stacklevel=2)
        return compute(), False
    try:
        hit, value = _load(stem, kind, key, secret, again=True)  # another job may have written it meanwhile
        if hit:
            return value, True
        value = compute()
        try:
            save_entry(stem, value, key, secret=secret)
        except OSError as exc:
            warnings.warn(f"cannot store the cache entry {stem} ({exc}); the run goes on without it",
                          RuntimeWarning, stacklevel=2)
    finally:
        lock.__exit__(None, None, None)
    return value, False
