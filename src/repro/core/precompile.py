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

import pickle
import subprocess
import sys
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

#: How long a run waits for the child before it compiles the kernels itself (seconds).
WAIT_TIMEOUT_S = 600.0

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
            proc = subprocess.Popen([sys.executable, "-m", "repro.core.precompile"], stdin=subprocess.PIPE,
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
        """Wait until the child has finished (True if it compiled every job; then the run loads them)."""
        if self.process is None:
            return False
        try:
            return self.process.wait(timeout) == 0
        except subprocess.TimeoutExpired:
            self.close()
            return False

    def close(self) -> None:
        """Stop the child if it still runs."""
        if self.running:
            self.process.kill()
            self.process.wait()

    def __enter__(self) -> "Precompile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main() -> int:
    """The child: compile each (kernel, signature) read from stdin into numba's cache."""
    jobs = pickle.load(sys.stdin.buffer)
    table = kernels()
    for name, sig in jobs:
        table[name].compile(tuple(sig))
    return 0


if __name__ == "__main__":
    sys.exit(main())
