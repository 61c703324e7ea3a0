"""When to show progress bars (one home for the rule)."""

from __future__ import annotations

import os
import sys


def progress_enabled() -> bool:
    """Progress bars are on for interactive terminals and off in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")


_COMPILE_LISTENER = None


def compile_notice() -> None:
    """Print "compiling kernels (first run only)…" on stdout (a status line like the run summary) when
    numba first compiles a kernel in this process.

    Listens to numba's ``numba:compile`` event, which fires on a compilation only: a kernel loaded
    from its on-disk cache raises none, so a run whose kernels are all cached prints nothing.
    Idempotent: the listener is registered once and prints once.
    """
    global _COMPILE_LISTENER
    if _COMPILE_LISTENER is not None:
        return
    from numba.core import event

    class _Notice(event.Listener):
        shown = False

        def on_start(self, ev) -> None:
            if not self.shown:
                self.shown = True
                print("compiling kernels (first run only)…", file=sys.stdout, flush=True)

        def on_end(self, ev) -> None:
            pass

    _COMPILE_LISTENER = _Notice()
    event.register("numba:compile", _COMPILE_LISTENER)
