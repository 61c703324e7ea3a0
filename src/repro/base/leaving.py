"""Leaving a process without tearing the interpreter down."""

from __future__ import annotations

import atexit
import multiprocessing
import os
import sys
import threading
from typing import NoReturn


def leave(status: int) -> NoReturn:
    """Exit with ``status``: the ``atexit`` callbacks, stdout and stderr flushed, then ``os._exit``.

    The teardown of the thousands of modules a run imports (MLflow's store, SQLAlchemy, numba,
    matplotlib) takes about 1 s and changes nothing that lasts.  While a thread that is not a
    daemon or a child process is alive, the ordinary exit (``sys.exit``) is taken instead.
    """
    others = [t for t in threading.enumerate() if t is not threading.current_thread() and not t.daemon]
    if others or multiprocessing.active_children():
        sys.exit(status)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(status)
