"""One exception family for everything a user can get wrong.

The command line turns any :class:`ReproError` into a one-paragraph message
(naming the configuration key and the fix) and exit status 2, without a
traceback.  Programming errors are not ``ReproError`` and stay tracebacks.
"""

from __future__ import annotations


class ReproError(Exception):
    """Base class of all user-facing errors of ``repro``.

    Parameters
    ----------
    message
        What went wrong, in the user's vocabulary.
    key
        The configuration key at fault, if any (for example ``"model.A"``).
    fix
        How to fix it, if known.
    """

    def __init__(self, message: str, *, key: str | None = None, fix: str | None = None):
        self.message = message
        self.key = key
        self.fix = fix
        super().__init__(self.describe())

    def describe(self) -> str:
        """Return the one-paragraph message shown to the user."""
        parts = []
        if self.key:
            parts.append(f"[{self.key}]")
        parts.append(self.message)
        if self.fix:
            parts.append(f"Fix: {self.fix}")
        return " ".join(parts)


class DimensionError(ReproError, ValueError):
    """Matrices or vectors whose shapes do not fit together."""


class SpecError(ReproError, ValueError):
    """A DFA or labelling function that is not total, deterministic or a partition."""


class GridError(ReproError, ValueError):
    """A grid whose step does not divide its region, or an empty grid."""


class NoiseError(ReproError, ValueError):
    """A noise model the abstraction cannot represent exactly."""


class InitialStateError(ReproError, ValueError):
    """An initial state outside the region or related to no abstract state."""


class RelationError(ReproError, ValueError):
    """A relation that cannot be established, verified or used."""


class ConfigError(ReproError, ValueError):
    """A configuration value of the wrong kind."""


class MissingDependencyError(ReproError, ImportError):
    """An optional dependency a task needs is not installed."""


class ExecutorError(ReproError, RuntimeError):
    """The cluster running a computation lost work that could not be redone (a scheduler or workers gone)."""


class LockTimeout(ReproError, TimeoutError):
    """A file lock still held by another process when the wait timed out (names the holder)."""


class GuaranteeContradicted(ReproError, RuntimeError):
    """A Monte Carlo interval of the controller lay below its guarantee: a bug report, so no guarantee is given."""
