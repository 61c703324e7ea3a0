"""A cached kernel is recompiled when a module it calls into changes (``repro.base.numba_cache``).

numba alone keys a cached kernel by its own file, so after an edit of a callee's module it
would load the old machine code: on the two-module package below ``g(1)`` would stay 20 after
``f`` changes to return ``x + 2`` (checked by hand against numba 0.68.1, the locked version).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import repro
from repro.base import numba_cache

CALLEE = textwrap.dedent("""
    import numba

    @numba.njit(cache=True)
    def f(x):
        return x + 1
""")
CALLER = textwrap.dedent("""
    import numba
    from pkg.a import f

    @numba.njit(cache=True, inline="always")
    def h(x):
        return f(x) * 10

    @numba.njit(cache=True)
    def g(x):
        return h(x) + 0 * SCALE

    SCALE = 1
""")
RUN = "from repro.base import numba_cache; numba_cache.install({pkg!r}); from pkg.b import g; print(g(1))"


def test_a_change_in_a_callee_module_recompiles_the_caller(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(CALLEE)
    (pkg / "b.py").write_text(CALLER)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}

    def run() -> str:
        out = subprocess.run([sys.executable, "-c", RUN.format(pkg=str(pkg))], cwd=tmp_path, env=env,
                             capture_output=True, text=True, check=True, timeout=300)
        return out.stdout.strip()

    assert run() == "20"
    assert list((pkg / "__pycache__").glob("b.g-*.nbi"))       # cached next to the module, as numba does
    assert run() == "20"                                        # loaded from the cache
    (pkg / "a.py").write_text(CALLEE.replace("x + 1", "x + 2"))
    assert run() == "30"                                        # numba alone: 20
    (pkg / "a.py").write_text(CALLEE)
    assert run() == "20"


def test_the_digest_covers_every_module_and_nothing_else(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("A = 1\n")
    (tmp_path / "sub" / "b.py").write_text("B = 1\n")
    first = numba_cache.source_digest(tmp_path)
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "x.py").write_text("junk")
    (tmp_path / "notes.txt").write_text("not a module")
    assert numba_cache.source_digest(tmp_path) == first
    (tmp_path / "sub" / "b.py").write_text("B = 2\n")
    assert numba_cache.source_digest(tmp_path) != first
    (tmp_path / "sub" / "b.py").write_text("B = 1\n")
    assert numba_cache.source_digest(tmp_path) == first
    (tmp_path / "sub" / "b.py").rename(tmp_path / "b.py")      # same bytes, another module
    assert numba_cache.source_digest(tmp_path) != first


def test_the_package_kernels_carry_the_package_digest():
    from repro.core import adversaries, controller, synthesis

    digest = numba_cache.source_digest(Path(repro.__file__).parent)
    for kernel in (controller._simulate_block_kernel, adversaries.greedy_choice, synthesis._saddle):
        locator = kernel._cache._impl.locator
        assert isinstance(locator, numba_cache.LOCATORS), type(locator)
        assert locator.get_source_stamp()[1] == digest
