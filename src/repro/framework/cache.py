"""A content-addressed cache for expensive stages (relation search, synthesis).

An entry's key is the SHA-256 of the canonical JSON of the content of everything the
stage reads (:func:`fingerprint` of its inputs, and the package version).  Entries are
data only — arrays in an ``.npz`` read with ``allow_pickle=False`` and JSON metadata with
the type and the checksum of the arrays (:mod:`repro.framework.io`) — written atomically under a
per-entry file lock, so parallel sweep jobs compute a stage once and never see a torn
file.  An entry that fails its checksum, does not decode or holds another type is set
aside (renamed ``*.corrupt-<time>``), reported and recomputed; a cache directory that
cannot be written means a warning and a run without caching.  A job waits for the lock of an
entry another job is computing at most ``REPRO_LOCK_TIMEOUT`` seconds (60); then it warns,
naming the holder (pid, host, since when, command), and computes the stage without the cache.
The directory is ``cache.dir``, else ``$REPRO_CACHE_DIR``, else ``./.cache/repro``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping, TypeVar

from repro.base.environment import folder, seconds
from repro.base.schemas import CacheSchema
from repro.errors import LockTimeout
from repro.framework.io import EntryError, entry_files, load_entry, save_entry
from repro.framework.locks import file_lock

T = TypeVar("T")
VERSION = "5"  # bump when a cached stage changes its meaning (4: rounding charge; 5: exact cell centres)


def cache_dir(cfg: CacheSchema | Mapping | None = None) -> Path:
    """Where entries live: ``cache.dir``, else ``$REPRO_CACHE_DIR``, else ``./.cache/repro``."""
    where = cfg.dir if isinstance(cfg, CacheSchema) else (cfg or {}).get("dir")
    if where:
        return Path(where)
    env = folder("REPRO_CACHE_DIR")
    return env if env is not None else Path.cwd() / ".cache" / "repro"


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
    """SHA-256 of the canonical JSON of the :func:`fingerprint` of ``parts`` (and the package version)."""
    from repro._version import __version__

    text = json.dumps([VERSION, __version__, *(fingerprint(p) for p in parts)], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _set_aside(stem: Path, reason: str) -> None:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for f in entry_files(stem):
        with contextlib.suppress(OSError):
            os.replace(f, f.with_name(f"{f.name}.corrupt-{stamp}"))
    warnings.warn(f"cache entry {stem} {reason}; set aside and recomputed", RuntimeWarning, stacklevel=4)


def _load(stem: Path, kind: str, key: str | None = None) -> tuple[bool, Any]:
    try:
        return True, load_entry(stem, kind, key)
    except FileNotFoundError:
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
    """
    enabled = cfg.enabled if isinstance(cfg, CacheSchema) else (cfg or {}).get("enabled", CacheSchema.enabled)
    if cfg is not None and not enabled:
        return compute(), False
    stem = cache_dir(cfg) / stage / key
    hit, value = _load(stem, kind, key)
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
        hit, value = _load(stem, kind, key)  # another job may have written it meanwhile
        if hit:
            return value, True
        value = compute()
        try:
            save_entry(stem, value, key)
        except OSError as exc:
            warnings.warn(f"cannot store the cache entry {stem} ({exc}); the run goes on without it",
                          RuntimeWarning, stacklevel=2)
    finally:
        lock.__exit__(None, None, None)
    return value, False
