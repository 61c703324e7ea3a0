"""Issue 33, item 6 (part 2): the exported φ and slope b are the compiled ones at the edges.

The compiled kernels (``repro.core.controller._phi``/``_slope``, numba), the numpy-only runtime
(:mod:`repro.export.runtime`, copied verbatim as ``ctrl.py``) and the C export
(``templates/controller.c.j2``: ``phi``/``slope_b``) are compared bit for bit on zero, signed
zero, subnormal, tiny, huge, infinite and NaN arguments and all their combinations (NaN compared
as NaN).  The audit found the sin slope dividing by h = fe/2 = 0 at fe = 5e-324 in both exports
(ZeroDivisionError in Python, NaN in C, which then lost x̂), while the compiled kernel takes the
limit 1; and Python's ``math.sin``/``math.cos`` raising at ±inf and ``math.cosh`` at overflow,
where the C library gives NaN and inf.  Then a closed loop from F(x − Px̂) = ±5e-324: the
compiled controller, ``ctrl.py`` and the C controller return the same inputs, none raises, and
x̂ stays on the grid.
"""

from __future__ import annotations

import copy
import itertools
import math
import subprocess

import numpy as np
import pytest

import repro
from repro.core import controller as C
from repro.core.controller import RefinedController
from repro.core.models import NONLINEARITIES
from repro.export import runtime as RT
from repro.export.controller import _write_c
from test_export import CFLAGS, DRIVER, assert_bits_equal, c_compiler, load_module

INF, NAN = math.inf, math.nan
#: Zero and signed zero, the smallest subnormal (and twice it: h = fe/2 is then the smallest), the
#: largest subnormal's neighbourhood, tiny, one, huge, the largest magnitudes, infinities, NaN.
EDGES = [0.0, -0.0, 5e-324, -5e-324, 1e-323, 2.2e-308, -2.2e-308, 1e-300, 1.0, -1.0, 1e300, -1e300, 1e308,
         -1e308, INF, -INF, NAN]
TRIPLES = np.array(list(itertools.product(EDGES, repeat=3)))         # (fx, fpx, fe)
CODES = {NONLINEARITIES[n].code: n for n in NONLINEARITIES}

HARNESS = r"""
#include <stdio.h>
#include "ctrl.c"      /* the exported source itself: its static phi and slope_b */

/* in: (fx, fpx, fe) triples of doubles; out: phi(fx), slope_b(fx, fpx, fe) per triple */
int main(int argc, char **argv)
{
    double a[3], r[2];
    FILE *in, *out;
    if (argc != 3)
        return 2;
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (!in || !out)
        return 3;
    while (fread(a, sizeof(double), 3, in) == 3) {
        r[0] = phi(a[0]);
        r[1] = slope_b(a[0], a[1], a[2]);
        fwrite(r, sizeof(double), 2, out);
    }
    fclose(out);
    return 0;
}
"""


def assert_same_bits(got, want, args, what: str) -> None:
    """Bit-identical doubles, NaN matching NaN (of any payload); the first difference is named."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    nan_g, nan_w = np.isnan(got), np.isnan(want)
    same = np.where(nan_g | nan_w, nan_g & nan_w, got.view(np.uint64) == want.view(np.uint64))
    if not same.all():
        i = int(np.flatnonzero(~same)[0])
        pytest.fail(f"{what}: {int((~same).sum())} of {same.size} differ; first at (fx, fpx, fe) = "
                    f"{tuple(args[i])}: got {got[i]!r}, compiled {want[i]!r}")


def compiled(code: int, triples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = NONLINEARITIES[CODES[code]].slope
    phi = np.array([C._phi(code, fx) for fx in triples[:, 0]])
    slope = np.array([C._slope(code, fx, fpx, fe, lo, hi) for fx, fpx, fe in triples])
    return phi, slope


@pytest.mark.parametrize("code", sorted(CODES))
def test_python_runtime_phi_and_slope_are_the_compiled_ones_at_the_edges(code):
    lo, hi = NONLINEARITIES[CODES[code]].slope
    want_phi, want_slope = compiled(code, TRIPLES)
    got_phi = np.array([RT._phi(code, float(fx)) for fx in TRIPLES[:, 0]])      # none raises
    got_slope = np.array([RT._slope(code, float(fx), float(fpx), float(fe), lo, hi) for fx, fpx, fe in TRIPLES])
    assert_same_bits(got_phi, want_phi, TRIPLES, f"runtime φ ({CODES[code]})")
    assert_same_bits(got_slope, want_slope, TRIPLES, f"runtime slope ({CODES[code]})")


def test_the_limits_at_the_smallest_subnormal_fe():
    """sin: h = fe/2 rounds to 0 and sin(h)/h is its limit 1; tanh: sinh(fe)/fe = 1 with fe ≠ 0 (no guard needed)."""
    for fe in (5e-324, -5e-324):
        assert 0.5 * fe == 0.0
        for code, name in CODES.items():
            lo, hi = NONLINEARITIES[name].slope
            want = 0.0 if code == 0 else 1.0
            assert C._slope(code, fe, 0.0, fe, lo, hi) == want == RT._slope(code, fe, 0.0, fe, lo, hi)
        assert math.sinh(fe) == fe and math.sinh(fe) / fe == 1.0


@pytest.fixture(scope="module")
def tiny_tables():
    """The step tables and certificate of the smallest verified problem (the counterexample game)."""
    from repro.framework.testing import counterexample

    game, reduction, relation, abstraction, spec = counterexample(horizon=5)
    problem = repro.Problem(game=game, spec=spec, abstraction=abstraction, reduction=reduction, relation=relation,
                            x0=np.zeros(1))
    solution = problem.solve()
    ctrl = RefinedController(problem.game, problem.abstraction, problem.spec, problem.relation, solution.result,
                             problem.reduction)
    return ctrl.step_tables(), solution


@pytest.mark.parametrize("code", sorted(CODES))
def test_c_phi_and_slope_are_the_compiled_ones_at_the_edges(code, tiny_tables, tmp_path):
    """The exported C source, rendered for each φ (its phi and slope_b are all that is called), against numba."""
    cc = c_compiler()
    tables, solution = tiny_tables
    cert = copy.deepcopy(solution.export_controller(tmp_path / "probe", format="c").certificate)
    name = CODES[code]
    tables = dict(tables, phicode=np.int64(code), slope=np.array(NONLINEARITIES[name].slope, float))
    _write_c(tmp_path / "ctrl", tables, cert)
    assert f"#define PHICODE {code}\n" in (tmp_path / "ctrl.c").read_text()
    (tmp_path / "harness.c").write_text(HARNESS)
    proc = subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", "harness.c", "-o", "harness", "-lm"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    TRIPLES.astype("<f8").tofile(tmp_path / "in.bin")
    proc = subprocess.run(["./harness", "in.bin", "out.bin"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    out = np.fromfile(tmp_path / "out.bin", "<f8").reshape(len(TRIPLES), 2)
    want_phi, want_slope = compiled(code, TRIPLES)
    assert_same_bits(out[:, 0], want_phi, TRIPLES, f"C phi ({name})")
    assert_same_bits(out[:, 1], want_slope, TRIPLES, f"C slope_b ({name})")


# ----------------------------------------------------------------------------- the closed loop
@pytest.fixture(scope="module")
def centred():
    """The running example (sin) on X_rs = [-11.88, 11.88]: 99 cells, the middle one centred at exactly 0.

    With x̂ = 0, P x̂ = 0 and x = (±5e-324, 0, 0) gives F(x − P x̂) = ±5e-324 (no centre of the
    published grid is 0, and then no x makes F(x − P x̂) subnormal).
    """
    problem = repro.Problem.from_experiment("running_example_psi", overrides=[
        "tracking=none", "spec.horizon=8", "abstraction.region.lo=[-11.88]", "abstraction.region.hi=[11.88]"])
    assert problem.verified and problem.game.nonlinearity == "sin"
    return problem, problem.solve()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_closed_loop_from_the_smallest_subnormal_fe_agrees_and_keeps_x_hat(centred, sign, tmp_path):
    problem, solution = centred
    game = problem.game
    ctrl = RefinedController(game, problem.abstraction, problem.spec, problem.relation, solution.result,
                             problem.reduction)
    t = ctrl.step_tables()
    cell0 = int(np.flatnonzero(t["centers"][:, 0] == 0.0)[0])
    x0 = np.array([sign * 5e-324, 0.0, 0.0])
    # F(x − P x̂) summed as every kernel sums it
    xh, fe = t["centers"][cell0], 0.0
    for i in range(game.s):
        px = 0.0
        for j in range(xh.shape[0]):
            px += t["P"][i, j] * xh[j]
        fe += t["plant_F"][0, i] * (x0[i] - px)
    assert fe == sign * 5e-324 and 0.5 * fe == 0.0
    # the compiled controller (the reference) on one trajectory of H steps
    rng = np.random.default_rng(33)
    H = ctrl.horizon
    xs, ws = np.empty((H, game.s)), np.zeros((H, game.p))
    us, cells = np.empty((H, game.m)), np.empty(H, np.int64)
    ctrl.reset(x0, cell0)
    x, u, w = x0, None, None
    for k in range(H):
        if k > 0:
            w = rng.uniform(game.W.lo, game.W.hi)
            x = game.step(x, u, w, 0.5 * rng.standard_normal(game.d))
            ws[k] = w
        u = ctrl.step(x, w)
        xs[k], us[k], cells[k] = x, u, ctrl.memory["cell"]
    assert np.isfinite(us).all() and (cells >= 0).all()        # x̂ is kept: the step is well defined
    assert C._slope(1, fe, 0.0, fe, -1.0, 1.0) == 1.0
    # ctrl.py
    export = solution.export_controller(tmp_path / "py" / "ctrl", format="npz")
    rt = load_module(export.files["module"]).ExportedController()
    rt.reset(x0, cell0)
    got_u = np.array([rt.step(xs[k], ws[k] if k else None) for k in range(H)])
    assert rt.memory["cell"] == cells[-1]
    assert_bits_equal(got_u, us)
    # the C controller (the driver of tests/test_export.py, one trajectory)
    cc = c_compiler()
    export = solution.export_controller(tmp_path / "c" / "ctrl", format="c")
    work = export.files["source"].parent
    (work / "driver.c").write_text(DRIVER)
    proc = subprocess.run([cc, *CFLAGS, "ctrl.c", "driver.c", "-o", "driver", "-lm"], cwd=work,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    stream = [[float(cell0)], x0] + [v for k in range(1, H) for v in (ws[k], xs[k])]
    np.concatenate(stream).astype("<f8").tofile(work / "in.bin")
    proc = subprocess.run(["./driver", "in.bin", "out.bin", "1", str(H)], cwd=work, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    rec = np.fromfile(work / "out.bin", "<f8")[1:].reshape(H, game.m + 4)
    assert_bits_equal(rec[:, :game.m], us)
    np.testing.assert_array_equal(rec[:, game.m].astype(np.int64), cells)
