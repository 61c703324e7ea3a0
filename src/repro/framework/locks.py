"""Advisory file locks that time out and say who holds them, in a per-user directory.

A lock is an ``flock`` on a file.  The holder writes ``pid``, host, start time and
command into the file while it holds the lock, so that a process that gives up
after ``timeout`` seconds can name the holder.  The system releases the lock of a
process that ends (even by SIGKILL), so a lock is never stale on one host.

:func:`user_lock_dir` is where locks that are not tied to a folder of the user's
(the tracking store's) live: ``$REPRO_LOCK_DIR``, else ``$XDG_RUNTIME_DIR/repro``,
else ``~/.cache/repro/locks``, else ``<tmp>/repro-<uid>``; each must be a directory
owned by this user and writable by nobody else.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import fcntl
import math
import os
import socket
import stat
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Iterator

from repro.base.environment import folder
from repro.errors import LockTimeout


def _private_dir(path: Path) -> Path:
    """Create ``path`` (mode 0700) and check that it is ours and closed to others.

    Raises
    ------
    OSError
        When it cannot be created, is a symlink, belongs to another user or is
        writable by group or others.
    """
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise OSError(errno.ENOTDIR, "not a directory (or a symlink)", str(path))
    if st.st_uid != os.getuid():
        raise OSError(errno.EPERM, f"owned by uid {st.st_uid}, not by this user", str(path))
    if st.st_mode & 0o022:
        raise OSError(errno.EPERM, "writable by group or others", str(path))
    return path


def lock_dir_candidates() -> list[Path]:
    """The per-user lock directories tried in order (see the module docstring)."""
    out = []
    chosen = folder("REPRO_LOCK_DIR")
    if chosen is not None:
        out.append(chosen)
    if os.environ.get("XDG_RUNTIME_DIR"):
        out.append(Path(os.environ["XDG_RUNTIME_DIR"]) / "repro")
    with contextlib.suppress(RuntimeError, KeyError):
        out.append(Path.home() / ".cache" / "repro" / "locks")
    out.append(Path(tempfile.gettempdir()) / f"repro-{os.getuid()}")
    return out


def user_lock_dir() -> Path:
    """The first usable per-user lock directory.

    Raises
    ------
    OSError
        When none of :func:`lock_dir_candidates` is usable (with the reasons).
    """
    reasons = []
    chosen = folder("REPRO_LOCK_DIR")
    for cand in lock_dir_candidates():
        try:
            found = _private_dir(cand)
        except OSError as exc:
            reasons.append(f"{cand}: {exc.strerror or exc}")
            continue
        if chosen is not None and found != chosen:       # the user's choice is not used: say so
            warnings.warn(f"REPRO_LOCK_DIR={chosen} cannot hold the locks ({reasons[0].split(': ', 1)[-1]}); "
                          f"using {found} (fix: point REPRO_LOCK_DIR at a folder of this user's, mode 0700)",
                          UserWarning, stacklevel=2)
        return found
    raise OSError(errno.EACCES, "no usable per-user lock directory (" + "; ".join(reasons) + ")")


def holder_line() -> str:
    """What a lock holder writes into its lock file: pid, host, time and command."""
    now = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    cmd = " ".join(sys.argv)[:200]
    return f"pid={os.getpid()} host={socket.gethostname()} since={now} cmd={cmd}\n"


def _read_holder(fd: int) -> str:
    with contextlib.suppress(OSError):
        text = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        if text:
            return text
    return "an unknown process (it wrote no holder line)"


def _acquire(fd: int, path: Path, timeout: float | None, purpose: str) -> None:
    if timeout is None:
        fcntl.flock(fd, fcntl.LOCK_EX)
        return
    if not (math.isfinite(float(timeout)) and float(timeout) >= 0):   # nan would wait for ever
        raise ValueError(f"a lock timeout must be a finite number of seconds ≥ 0, got {timeout!r}")
    deadline = time.monotonic() + float(timeout)
    wait = 0.02
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if time.monotonic() >= deadline:
                raise LockTimeout(
                    f"{purpose}: gave up after {timeout:g} s waiting for the lock {path}, "
                    f"held by {_read_holder(fd)}",
                    fix="wait for that process to finish or stop it (a lock is released when "
                        "its process ends, even by SIGKILL)") from None
            time.sleep(wait)
            wait = min(2 * wait, 0.5)


@contextlib.contextmanager
def file_lock(path: Path | str, timeout: float | None = None, purpose: str = "lock") -> Iterator[None]:
    """An exclusive advisory lock held on ``path`` (created if missing).

    Parameters
    ----------
    path
        The lock file; its folder is created if missing.
    timeout
        Seconds to wait for the lock (finite, ≥ 0); None waits for ever.
    purpose
        What the lock protects, for the message on timeout.

    Raises
    ------
    LockTimeout
        When the lock is still held by another process after ``timeout`` seconds;
        the message names the holder (pid, host, since when, command).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
        writable = True
    except PermissionError:          # another user's lock file: lock it read-only
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        writable = False
    try:
        _acquire(fd, path, timeout, purpose)
        if writable:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
                os.pwrite(fd, holder_line().encode(), 0)
        try:
            yield
        finally:
            if writable:
                with contextlib.suppress(OSError):
                    os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
