"""A content-addressed cache for expensive stages (relation search, synthesis).

An entry's key is the SHA-256 of the canonical JSON of everything the stage
depends on (the config blocks it reads and the package version).  Entries are
pickles written atomically (temporary file + rename) under a per-entry file
lock, so parallel sweep jobs compute a stage once and never see a torn file.
A corrupt entry is reported, recomputed and replaced; nothing else is touched.
The directory is ``cache.dir``, else ``$REPRO_CACHE_DIR``, else ``./.cache/repro``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import tempfile
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping, TypeVar

from .locks import file_lock  # noqa: F401 - re-exported: the cache's entry locks

T = TypeVar("T")
VERSION = "2"  # bump when a cached stage changes its meaning


def cache_dir(cfg: Mapping | None = None) -> Path:
    """Where entries live."""
    if cfg and cfg.get("dir"):
        return Path(cfg["dir"])
    env = os.environ.get("REPRO_CACHE_DIR")
    return Path(env) if env else Path.cwd() / ".cache" / "repro"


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
    from . import __version__

    text = json.dumps([VERSION, __version__, *(fingerprint(p) for p in parts)], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _load(path: Path) -> tuple[bool, Any]:
    try:
        with open(path, "rb") as fh:
            return True, pickle.load(fh)
    except FileNotFoundError:
        return False, None
    except Exception as exc:  # noqa: BLE001 - any unreadable entry is recomputed
        warnings.warn(f"cache entry {path} is corrupt ({type(exc).__name__}); recomputing it",
                      RuntimeWarning, stacklevel=3)
        return False, None


def _store(path: Path, value: Any) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def cached(stage: str, key: str, compute: Callable[[], T], cfg: Mapping | None = None) -> tuple[T, bool]:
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
        The ``cache`` config block (``enabled``, ``dir``); disabled → always compute.
    """
    if cfg is not None and not cfg.get("enabled", True):
        return compute(), False
    path = cache_dir(cfg) / stage / f"{key}.pkl"
    hit, value = _load(path)
    if hit:
        return value, True
    with file_lock(path.with_suffix(".lock")):
        hit, value = _load(path)  # another job may have written it meanwhile
        if hit:
            return value, True
        value = compute()
        _store(path, value)
    return value, False
