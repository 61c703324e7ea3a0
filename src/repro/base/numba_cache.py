"""numba's on-disk cache, invalidated by a change anywhere in the package, not only in a kernel's own file.

numba keys a cached kernel by the content of the file that defines it.  A kernel also holds
what it calls in other modules, compiled into it (``inline="always"`` helpers and plain
``@njit`` callees alike), and the values of the module globals it reads.  After a change in
such a module alone (an edit, a ``git pull``, a checkout of another commit) numba loads
the old machine code from the cache without a word, so the run computes with the old function
(numba issue #1833, open since 2016; numba documents it as a limitation of caching).  For ``repro`` that would mean different numbers from the same source on
two machines: ``core/controller.py``'s Monte Carlo kernel inlines the greedy adversary of
``core/adversaries.py``, and the Bellman kernels of ``core/synthesis.py`` call
``core/kernel.py``.

:func:`install` adds cache locators, in front of numba's own, for the files under a given
folder.  They find the same cache folder as numba's (next to the module, else numba's per-user
folder, or ``NUMBA_CACHE_DIR``), and they add a digest of every module under the folder
(:func:`source_digest`) to the file's own stamp.  Any change to a module then makes every cached
kernel under the folder stale, and numba compiles it again on first use and rewrites its entry.
``repro/__init__.py`` installs it for the package, before any kernel is defined.
``tests/conftest.py`` installs it for the tests' pinned reference kernels, which inline the
package's functions.

The locators are placed in numba's list (``CacheImpl._locator_classes``, numba 0.68, pinned in
the lock).  A ``NUMBA_CACHE_LOCATOR_CLASSES`` set by the user replaces that list, and with
it this protection.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from numba.core import caching

#: The registered folders and files (resolved) and their digests.
_ROOTS: dict[Path, str] = {}


def source_digest(*paths: Path | str) -> str:
    """SHA-256 over the relative path and bytes of each file, or of every ``*.py`` under each folder.

    ``__pycache__`` folders are left out.
    """
    h = hashlib.sha256()
    for given in paths:
        root = Path(given).resolve()
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
        for path in files:
            rel = (path.name if path == root else path.relative_to(root).as_posix()).encode()
            data = path.read_bytes()
            h.update(b"%d:%s%d:" % (len(rel), rel, len(data)))
            h.update(data)
    return h.hexdigest()


def _registered(py_file: str) -> str | None:
    """The digest of the registered folder that holds ``py_file`` (or of ``py_file`` itself), or None."""
    path = Path(py_file).resolve()
    for root, digest in _ROOTS.items():
        if path.is_relative_to(root):
            return digest
    return None


class _FolderStamp:
    """Mixin for a numba locator: only files of a registered folder, stamped with the folder's digest too."""

    _folder_digest: str

    @classmethod
    def from_function(cls, py_func, py_file):
        digest = _registered(py_file)
        if digest is None:
            return None
        self = super().from_function(py_func, py_file)
        if self is not None:
            self._folder_digest = digest
        return self

    def get_source_stamp(self):
        return super().get_source_stamp(), self._folder_digest


class UserProvidedLocator(_FolderStamp, caching.UserProvidedCacheLocator):
    """``NUMBA_CACHE_DIR``, when set."""


class InTreeLocator(_FolderStamp, caching.InTreeCacheLocator):
    """The ``__pycache__`` folder next to the module, when writable."""


class UserWideLocator(_FolderStamp, caching.UserWideCacheLocator):
    """numba's per-user cache folder."""


LOCATORS = (UserProvidedLocator, InTreeLocator, UserWideLocator)


def package_digest() -> str:
    """The digest of ``repro``'s own modules as this process imported them (what :func:`install` stamped
    the package's kernels with; the content cache's keys carry it too)."""
    root = Path(__file__).resolve().parents[1]
    if root not in _ROOTS:
        _ROOTS[root] = source_digest(root)
    return _ROOTS[root]


def install(path: Path | str, digest: str | None = None) -> str:
    """Stamp the cached kernels of every module under ``path`` (a folder, or one file) with ``digest``.

    The default ``digest`` is :func:`source_digest` of ``path``.  Call this before the kernels
    are defined: numba picks a kernel's locator when the decorator runs.  Installing again for
    the same path replaces its digest.  Returns the digest.
    """
    root = Path(path).resolve()
    _ROOTS[root] = source_digest(root) if digest is None else digest
    classes = caching.CacheImpl._locator_classes
    for i, cls in enumerate(LOCATORS):
        if cls not in classes:
            classes.insert(i, cls)
    return _ROOTS[root]
