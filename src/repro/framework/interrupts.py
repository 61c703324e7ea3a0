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
import os
import signal
import sys
import threading
from typing import Iterator


#: Seconds after which a swallowed termination signal is sent again (:func:`_redeliver_unraisable`).
REDELIVERY_DELAY_S = 0.05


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


def _redeliver_unraisable(previous):
    """A ``sys.unraisablehook`` that sends a swallowed :class:`Terminated` again.

    A Python signal handler runs between any two bytecodes, also inside a ``__del__`` or a weakref
    callback (SQLAlchemy's, during garbage collection), where an exception is printed as
    "Exception ignored in …" and dropped: the run went on as if no SIGTERM had come (seen once in
    ``test_sigterm_marks_the_run_killed``: a 1e6-run Monte Carlo kept running).  The signal is
    sent again from a helper thread a moment later, so that the handler runs in ordinary code
    (raising it here would raise inside this hook, where it would be dropped again).
    """
    def hook(args) -> None:
        if isinstance(args.exc_value, Terminated):
            timer = threading.Timer(REDELIVERY_DELAY_S, os.kill, (os.getpid(), args.exc_value.signum))
            timer.daemon = True
            timer.start()
            return
        previous(args)
    return hook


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
    previous_hook = sys.unraisablehook
    try:
        sys.unraisablehook = _redeliver_unraisable(previous_hook)
        for s in signums:
            if signal.getsignal(s) is not signal.SIG_IGN:
                old[s] = signal.signal(s, _raise)
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        sys.unraisablehook = previous_hook
