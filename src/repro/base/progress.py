"""When to show progress bars (one home for the rule)."""

from __future__ import annotations

import os
import sys


def progress_enabled() -> bool:
    """Progress bars are on for interactive terminals and off in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")


_COMPILE_NOTICE_SHOWN = False


def uncompiled_kernels(modules) -> list[str]:
    """Names of numba kernels of these modules that have no on-disk cache yet (compiled on first use).

    Reads numba's cache index files (a private part of numba: any surprise means "unknown",
    and no kernel is reported).
    """
    missing = []
    for module in modules:
        for name, obj in vars(module).items():
            cache = getattr(obj, "_cache", None)
            index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
            if index is None:
                continue
            try:
                if not os.path.exists(index):
                    missing.append(f"{module.__name__}.{name}")
            except (OSError, TypeError):
                continue
    return missing


def compile_notice(modules) -> bool:
    """Print "compiling kernels (first run only)…" (on stdout, a status line like the run summary) once per
    process when a kernel has no cache yet."""
    global _COMPILE_NOTICE_SHOWN
    if _COMPILE_NOTICE_SHOWN or not uncompiled_kernels(modules):
        return False
    _COMPILE_NOTICE_SHOWN = True
    print("compiling kernels (first run only)…", file=sys.stdout, flush=True)
    return True
