""""compiling kernels (first run only)…" is printed when numba compiles, and only then (issue 25: it
was printed on every run, because kernels that are inlined or unused never get a cache file)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import numba
    from repro.base.progress import compile_notice

    compile_notice()
    compile_notice()                      # idempotent: one listener, one line

    @numba.njit(cache=True)
    def twice(x):
        return 2 * x

    @numba.njit(cache=True)
    def thrice(x):
        return 3 * x

    print(twice(2), thrice(2))
""")


def test_the_notice_comes_with_a_compile_and_not_with_a_cached_kernel(tmp_path):
    (tmp_path / "kern.py").write_text(SCRIPT)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run() -> list[str]:
        out = subprocess.run([sys.executable, str(tmp_path / "kern.py")], cwd=tmp_path, env=env,
                             capture_output=True, text=True, check=True, timeout=300)
        return out.stdout.splitlines()

    assert run() == ["compiling kernels (first run only)…", "4 6"]      # two kernels compiled, one line
    assert run() == ["4 6"]                                              # both loaded from the cache
