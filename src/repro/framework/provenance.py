"""What a number depends on besides its inputs: the numerical stack's versions and the machine.

Recorded in ``results.json`` (``environment``) and as MLflow tags (``repro.env.*``), so that
two runs that disagree can be compared.  Versions are read from the installed distributions'
metadata (nothing is imported for them); the BLAS is the one numpy loaded at run time, as
threadpoolctl reports it (its kernel family, e.g. OpenBLAS ``Haswell`` or ``Zen``, is part of it).
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata
from pathlib import Path

#: Distributions whose release can move a computed number.
PACKAGES = ("numpy", "scipy", "numba", "cvxpy", "clarabel", "scs", "python-flint", "repro")


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else what ``platform`` knows)."""
    info = Path("/proc/cpuinfo")
    if info.exists():
        for line in info.read_text(errors="replace").splitlines():
            if line.lower().startswith(("model name", "hardware", "cpu model")):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine() or "unknown"


def blas() -> str:
    """The BLAS numpy uses at run time: library, version, kernel family and thread count."""
    import numpy  # noqa: F401  (threadpoolctl sees only loaded libraries)
    from threadpoolctl import threadpool_info

    parts = []
    for lib in threadpool_info():
        if lib.get("user_api") == "blas":
            parts.append(" ".join(str(x) for x in (lib.get("internal_api"), lib.get("version"),
                                                    lib.get("architecture"), f"{lib.get('num_threads')} threads")
                                  if x is not None))
    return "; ".join(parts) or "unknown"


@functools.lru_cache(maxsize=1)
def environment() -> dict[str, str]:
    """Python, the numerical packages, the BLAS and the CPU, as strings.

    Examples
    --------
    >>> env = environment()
    >>> sorted(env)[:4], env["python"].count(".") == 2
    (['blas', 'clarabel', 'cpu', 'cvxpy'], True)
    """
    env = {"python": platform.python_version(), "machine": platform.machine(), "system": platform.system(),
           "cpu": cpu_model(), "blas": blas()}
    env.update({name: _version(name) for name in PACKAGES})
    return env
