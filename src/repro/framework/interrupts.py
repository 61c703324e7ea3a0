"""SIGTERM as an exception, so that a run ends its bookkeeping (the MLflow run) on the way out.

``timeout`` and SLURM end a job with SIGTERM, whose default action kills the
process without unwinding: an MLflow run would stay RUNNING for ever.  Inside
:func:`raise_on_signals` SIGTERM raises :class:`Terminated` (a ``BaseException``,
like ``KeyboardInterrupt`` for SIGINT, so that no ``except Exception`` swallows it)
and every ``with`` block on the stack exits.  SIGKILL cannot be caught; see
:func:`repro.framework.tracking.reap_stale_runs` for that case.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator


class Terminated(BaseException):
    """The process received a termination signal (SIGTERM, or SIGHUP)."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(f"terminated by {signal_name(self.signum)}")

    @property
    def exit_status(self) -> int:
        """The shell's status for a process ended by this signal (128 + its number)."""
        return 128 + self.signum


def signal_name(signum: int) -> str:
    """``SIGTERM`` for 15, etc."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def interruption_message(exc: BaseException) -> str | None:
    """What ended the run, for an MLflow run's ``error`` tag; None if ``exc`` is no interruption."""
    if isinstance(exc, Terminated):
        return (f"terminated by {signal_name(exc.signum)} (sent by timeout, SLURM, kill or a shutdown) "
                "before the run finished")
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted by SIGINT (Ctrl-C) before the run finished"
    return None


def _raise(signum: int, _frame) -> None:
    raise Terminated(signum)


@contextlib.contextmanager
def raise_on_signals(signums: tuple[int, ...] = (signal.SIGTERM, signal.SIGHUP)) -> Iterator[None]:
    """Turn ``signums`` into :class:`Terminated` inside the block (main thread only; elsewhere a no-op).

    SIGINT already raises ``KeyboardInterrupt``.  A signal that is ignored (``nohup``
    ignores SIGHUP) stays ignored.  The previous handlers are restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    try:
        for s in signums:
            if signal.getsignal(s) is not signal.SIG_IGN:
                old[s] = signal.signal(s, _raise)
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
