"""The Monte Carlo kernels compiled in a child process while the synthesis runs.

On the first run after an install, or after any change to the package (which makes every cached
kernel stale, :mod:`repro.base.numba_cache`), numba compiles the synthesis kernels and then the
Monte Carlo kernels, one after the other and on one core: numba compiles one function at a time
per process.  On this project's 2-core machine the Monte Carlo block kernel takes 8–10 s to
compile and the controller's step kernel (the latency measurement) 4–6 s, so a first run waited
for them after the synthesis.  Their argument types are known as soon as the abstraction is
built: they depend on the dtypes, dimensions and flags of the tables, not on the policy's
contents (:meth:`~repro.core.controller.BlockSimulator.kernel_signature`,
:meth:`~repro.core.controller.RefinedController.step_signatures`, computed on a controller
that holds a stand-in policy of the synthesis' dtypes, :func:`~repro.core.synthesis.index_dtypes`).
So a child process compiles them on the other core meanwhile and writes them to numba's cache,
and the run loads them from there.

Nothing the child does can change a number: it compiles the same source, stamped with the same
package digest, into numba's own cache, which the run would otherwise fill itself.  The run waits
for the child before its Monte Carlo (:meth:`Precompile.wait`); if the child failed, was stopped
or compiled another signature, the run compiles what it lacks as before.  No child starts when
numba's cache already holds every kernel the run needs, so a warm run pays nothing but the check.

The child reads the list of (kernel, signature) pairs, pickled, from its standard input: a pipe
from the parent process, never a file.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

#: How long a run waits for the child before it compiles the kernels itself (seconds).
WAIT_TIMEOUT_S = 600.0
#: After how many seconds of waiting the run says that it waits for the child.
WAIT_NOTICE_S = 5.0
#: How often the wait looks whether the child is stopped (seconds).
WAIT_POLL_S = 0.5

#: A job: the name of a kernel in :func:`kernels` and the numba argument types to compile it for.
Job = tuple[str, tuple]


def kernels() -> dict:
    """The compiled functions a child may compile, by name."""
    from repro.core import controller

    return {"block": controller._simulate_block_kernel, "step": controller._step_kernel,
            "input_fault": controller._input_fault}


def is_cached(name: str, sig: tuple) -> bool:
    """Whether numba's on-disk cache holds kernel ``name`` compiled for ``sig`` (loaded or not).

    Reads numba's cache index the way numba does (numba 0.68, pinned in the lock); if that fails,
    False, so that the worst case is a child that finds the kernel in the cache and exits.
    """
    disp = kernels()[name]
    if tuple(sig) in disp.overloads:
        return True
    try:
        cache = disp._cache
        key = cache._index_key(tuple(sig), disp.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:   # noqa: BLE001 - numba's private cache API: in doubt, not cached
        return False


def monte_carlo_jobs(game, abstraction, spec, relation, reduction, adversaries: Sequence[str], *,
                     store_adversary: bool, latency: bool) -> list[Job]:
    """The kernels the Monte Carlo of this setup calls, with their signatures, in the order it calls them.

    Built on a :class:`~repro.core.controller.RefinedController` whose synthesis is a stand-in of
    the synthesis' shapes and dtypes (zeros: the pages are never written).
    """
    from repro.base.immutable import frozen_array
    from repro.core.controller import RefinedController
    from repro.core.synthesis import index_dtypes

    H, nq, n_x = int(spec.horizon), int(spec.dfa.n_states), int(abstraction.grid.size)
    n_u, n_w = int(abstraction.u_hat.shape[0]), int(abstraction.w_hat.shape[0])
    u_dtype, w_dtype = index_dtypes(n_u, n_w)
    # read-only, as a synthesis result's tables are (numba types a read-only array apart)
    stand_in = _StandIn(policy=frozen_array(np.zeros((H, nq, n_x), u_dtype)),
                        adversary=frozen_array(np.zeros((H, nq, n_x, n_u), w_dtype)) if store_adversary else None)
    ctrl = RefinedController(game, abstraction, spec, relation, stand_in, reduction)
    jobs: list[Job] = []
    for adversary in adversaries:
        job = ("block", ctrl.simulator(adversary).kernel_signature())
        if job not in jobs:
            jobs.append(job)
    if latency:
        jobs.extend(ctrl.step_signatures().items())
    return jobs


@dataclass(frozen=True)
class _StandIn:
    """What :class:`~repro.core.controller.RefinedController` reads of a synthesis result."""

    policy: np.ndarray
    adversary: np.ndarray | None


@dataclass
class Precompile:
    """A child process compiling kernels into numba's cache (none when the cache holds them all).

    Use as a context manager around the synthesis and the Monte Carlo: leaving it stops a child
    that is still running (an error, an interrupt).
    """

    jobs: list[Job]
    process: subprocess.Popen | None = field(default=None, repr=False)

    @classmethod
    def start(cls, jobs: Sequence[Job]) -> "Precompile":
        """Start a child for the jobs numba's cache lacks (no child when it lacks none)."""
        missing = [job for job in jobs if not is_cached(*job)]
        if not missing:
            return cls(jobs=[])
        try:
            proc = subprocess.Popen(child_command(), stdin=subprocess.PIPE, env=child_env(),
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            proc.stdin.write(pickle.dumps(missing))
            proc.stdin.close()
        except (OSError, pickle.PicklingError):
            return cls(jobs=[])
        return cls(jobs=missing, process=proc)

    @property
    def running(self) -> bool:
        """Whether the child is still compiling."""
        return self.process is not None and self.process.poll() is None

    def wait(self, timeout: float = WAIT_TIMEOUT_S) -> bool:
        """Wait until the child has finished (True if it compiled every job; then the run loads them).

        Says so on stderr when the wait passes :data:`WAIT_NOTICE_S` seconds; gives up at once on a
        child that is stopped (SIGSTOP, a frozen file system under it) and after ``timeout`` seconds,
        with a warning: the run then compiles what it lacks itself."""
        if self.process is None:
            return False
        start = time.monotonic()
        noticed = False
        while True:
            waited = time.monotonic() - start
            try:
                return self.process.wait(min(WAIT_POLL_S, max(0.0, timeout - waited))) == 0
            except subprocess.TimeoutExpired:
                pass
            waited = time.monotonic() - start
            stopped = _is_stopped(self.process.pid)
            if stopped or waited >= timeout:
                why = "is stopped" if stopped else f"did not finish within {timeout:g} s"
                warnings.warn(f"the child compiling the Monte Carlo kernels (pid {self.process.pid}) {why}; "
                              "the run compiles them itself", RuntimeWarning, stacklevel=2)
                self.close()
                return False
            if not noticed and waited >= WAIT_NOTICE_S:
                print(f"waiting for the child compiling the Monte Carlo kernels (pid {self.process.pid}, "
                      f"at most {timeout:g} s)…", file=sys.stderr, flush=True)
                noticed = True

    def close(self) -> None:
        """Stop the child if it still runs."""
        if self.running:
            self.process.kill()
            self.process.wait()

    def __enter__(self) -> "Precompile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def child_command() -> list[str]:
    """The child's command line: ``-P``, so that the working directory (where a planted ``repro/``
    could lie) is never on its ``sys.path``."""
    return [sys.executable, "-P", "-m", "repro.core.precompile"]


def child_env() -> dict[str, str]:
    """The child's environment: the parent's, with the folder of the package the parent runs first on
    ``PYTHONPATH`` (the child imports the same ``repro``, whatever is installed or lies elsewhere)."""
    env = dict(os.environ)
    own = str(Path(__file__).resolve().parents[2])     # the folder that holds this repro/
    env["PYTHONPATH"] = os.pathsep.join([own, *filter(None, [env.get("PYTHONPATH")])])
    return env


def _is_stopped(pid: int) -> bool:
    """Whether process ``pid`` is stopped (``T`` in /proc, or psutil's ``stopped``); False when unknown."""
    try:
        import psutil
        return psutil.Process(pid).status() in (psutil.STATUS_STOPPED, psutil.STATUS_TRACING_STOP)
    except Exception:  # noqa: BLE001 - psutil missing, the process gone: not known to be stopped
        return False


def main() -> int:
    """The child: compile each (kernel, signature) read from stdin into numba's cache."""
    jobs = pickle.load(sys.stdin.buffer)
    table = kernels()
    for name, sig in jobs:
        table[name].compile(tuple(sig))
    return 0


if __name__ == "__main__":
    sys.exit(main())
