"""The transition engine of issue 15: truncation rule, n-D plans, and the old engine as a bound.

* ``band_truncation`` follows its contract: the smallest half-width whose tail
  Q(half·η/σ) is at most tolerance/(2·dim), checked with ``scipy.stats.norm``;
  the in-region mass a row really drops (computed from scratch with
  ``scipy.stats.norm``) never exceeds ``dropped_mass_bound``, and comes close to
  it for a worst-case mean (the check is not vacuous).
* The kernel equals a from-scratch reference (every cell probability from
  ``scipy.stats.norm``, the documented bands applied) to 1e-12 on 1-D to 4-D
  grids, with bands that span an axis and bands that do not, nonlinear and
  sliding (shift) axes, and with class mode and blocking forced on tiny grids.
* Results do not depend on the number of threads (bit for bit).
* Against the pinned engine of f9d8a91 (``benchmarks/_reference_engine.py``):
  satisfaction values never rise, violation values (the operator counts each
  engine's dropped mass as violation) never fall, and they move by at most the
  dropped mass per step.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numba
import numpy as np
import pytest
from scipy.stats import norm

import repro.core.kernel as kernel_module
from repro.core.abstraction import (
    DROPPED_MASS_TOLERANCE,
    Abstraction,
    GaussianGridKernel,
    UniformGrid,
    band_truncation,
    input_points,
    shift_axes,
)
from repro.core.models import Box, Game
from repro.core.synthesis import synthesize
from repro.errors import GridError
from systems import random_abstraction, reach_avoid_spec, sequence_spec, tiny_quadrotor

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _reference_engine import reference_abstraction  # noqa: E402


# ---------------------------------------------------------------------------- references
def interval_mass(lo: np.ndarray, hi: np.ndarray, mu: np.ndarray, sigma: float) -> np.ndarray:
    """P(μ + σς ∈ [lo, hi]) from scipy.stats.norm, using the upper tail above the mean."""
    a, b = (lo - mu) / sigma, (hi - mu) / sigma
    return np.where(a > 0, norm.sf(a) - norm.sf(b), norm.cdf(b) - norm.cdf(a))


def band_mask(grid: UniformGrid, k: int, mu: np.ndarray, half: int, sliding: bool) -> np.ndarray:
    """The documented band of each mean along axis k, as a mask ``(N, n_k)``.

    Clipped mode: ``min(2 half + 1, n)`` cells from ``clip(c − half, 0, n − width)``;
    sliding mode: ``c − half … c + half`` cut to the grid (c the cell holding μ).
    """
    n = grid.shape[k]
    cell = np.floor((mu - grid.box.lo[k]) / grid.eta[k]).astype(np.int64)[:, None]
    j = np.arange(n)[None, :]
    if sliding:
        return (j >= cell - half) & (j <= cell + half)
    width = min(2 * half + 1, n)
    start = np.clip(cell - half, 0, n - width)
    return (j >= start) & (j < start + width)


def reference_expectation(grid: UniformGrid, means: np.ndarray, sigma: np.ndarray, V: np.ndarray,
                          v_phi: np.ndarray, half: np.ndarray | None = None,
                          sliding: tuple[int, ...] = ()) -> np.ndarray:
    """Σ_kept V T̂ + v_φ T̂(φ) for every mean (B, N): per-axis scipy probabilities, then einsum."""
    P, inside = [], np.ones(means.shape[0])
    for k in range(grid.dim):
        edges = grid.edges_along(k)
        p = interval_mass(edges[None, :-1], edges[None, 1:], means[:, k, None], sigma[k])
        if half is not None:
            p = np.where(band_mask(grid, k, means[:, k], int(half[k]), k in sliding), p, 0.0)
        P.append(p)
        inside = inside * interval_mass(grid.box.lo[k], grid.box.hi[k], means[:, k], sigma[k])
    R = np.einsum("bi...,mi->bm...", V.reshape(V.shape[0], *grid.shape), P[0])
    for p in P[1:]:
        R = np.einsum("bmi...,mi->bm...", R, p)
    return R + v_phi[:, None] * (1.0 - inside)[None, :]


def kernel_means(ab: Abstraction) -> np.ndarray:
    return ab.means().reshape(-1, ab.grid.dim)


def linear_game(A, B, R, D=None, E=None, F=None, nonlinearity="zero") -> Game:
    A = np.asarray(A, float)
    s = A.shape[0]
    D = np.zeros((s, 1)) if D is None else D
    return Game(A=A, B=B, C=np.eye(1, s), D=D, E=np.zeros(s) if E is None else E,
                F=np.zeros(s) if F is None else F, R=R, U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]),
                nonlinearity=nonlinearity, name="test")


def cs1bas_like(eta12: float = 0.25, eta34: float = 0.5, n_u: int = 3, noise: float = 1.0) -> Abstraction:
    """A 4-D system with the coupling of CS1BAS: (x1, x3) and (x2, x4) blocks joined by û."""
    A = [[0.6, 0, 0.1, 0], [0, 0.65, 0, 0.08], [0.9, 0, -0.05, 0], [0, 0.7, 0, 0.2]]
    B = [[0.3], [0.35], [0], [0]]
    R = np.diag([0.12, 0.15, 0.3, 0.25]) * noise
    grid = UniformGrid(Box(-np.ones(4), np.ones(4)), [eta12, eta12, eta34, eta34])
    return Abstraction(linear_game(A, B, R, D=[[0.2], [0.0], [0.1], [0.0]]), grid,
                       input_points(Box([-1.0], [1.0]), 2.0 / n_u, "u"),
                       input_points(Box([-0.5], [0.5]), 0.5, "w"))


def random_nd(seed: int, s: int, eta: list[float], sigma_scale: float, nonlinear: bool = False,
              n_u: int = 2) -> Abstraction:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(s, s)) * 0.4
    A[rng.random((s, s)) < 0.3] = 0.0
    game = linear_game(A, rng.normal(size=(s, 1)) * 0.5, np.diag(rng.uniform(0.5, 1.0, s) * sigma_scale),
                       D=rng.normal(size=(s, 1)) * 0.3,
                       E=rng.normal(size=s) * 0.3 if nonlinear else None,
                       F=rng.normal(size=s) * 0.5 if nonlinear else None,
                       nonlinearity="sin" if nonlinear else "zero")
    grid = UniformGrid(Box(-np.ones(s), np.ones(s)), eta)
    return Abstraction(game, grid, input_points(Box([-1.0], [1.0]), 2.0 / n_u, "u"),
                       input_points(Box([-0.5], [0.5]), 0.5, "w"))


@pytest.fixture
def forced_modes(monkeypatch):
    """Class mode and blocking on tiny grids (their thresholds are sized for full-size cases)."""
    monkeypatch.setattr(kernel_module, "_FULL_LEVEL_BYTES", 256)
    monkeypatch.setattr(kernel_module, "_BLOCK_BYTES", 512)
    monkeypatch.setattr(kernel_module, "_CLASS_MIN_PARENTS", 2)
    monkeypatch.setattr(kernel_module, "_CLASS_ROW", 10**6)
    monkeypatch.setattr(kernel_module, "_CACHE_BYTES", 0)


# ---------------------------------------------------------------------------- truncation rule
@pytest.mark.parametrize("sigma,eta,n,tol,dim", [
    (0.02, 0.02, 70, 1e-12, 2), (0.0774, 0.025, 40, 1e-12, 4), (0.3872, 0.3, 10, 1e-12, 4),
    (0.5, 0.1, 5, 1e-6, 1), (0.01, 0.5, 20, 1e-3, 3), (0.2, 0.2, 30, 1e-15, 5)])
def test_band_truncation_contract(sigma, eta, n, tol, dim):
    grid = UniformGrid(Box(np.zeros(dim), np.full(dim, n * eta)), np.full(dim, eta))
    tr = band_truncation(grid, np.full(dim, sigma), tol)
    per_side = tol / (2 * dim)
    for k in range(dim):
        h = int(tr.half[k])
        assert h >= 1 and norm.sf(h * eta / sigma) <= per_side
        assert h == 1 or norm.sf((h - 1) * eta / sigma) > per_side     # the smallest such half-width
        assert tr.width[k] == min(2 * h + 1, n)
        assert tr.side_bound[k] >= norm.sf(h * eta / sigma)             # rounded up, never down
    assert 0.0 <= tr.dropped_mass_bound <= tr.bound(range(dim)) <= tol
    spans = [k for k in range(dim) if tr.width[k] == n]
    assert tr.dropped_mass_bound == pytest.approx(
        sum(2 * tr.side_bound[k] for k in range(dim) if k not in spans), rel=1e-15, abs=0)


def test_band_truncation_refuses_bad_tolerances():
    grid = UniformGrid(Box([0.0], [1.0]), [0.1])
    for bad in (0.0, -1e-3, 1.0, np.nan):
        with pytest.raises(GridError, match="tolerance"):
            band_truncation(grid, [0.1], bad)


def test_default_tolerance_never_widens_the_old_9_sigma_band():
    for ratio in (0.1, 0.5, 1.0, 3.1, 10.0):
        grid = UniformGrid(Box(np.zeros(4), np.full(4, 1000.0)), np.full(4, 1.0))
        h = band_truncation(grid, np.full(4, ratio), DROPPED_MASS_TOLERANCE).half
        assert np.all(h <= max(1, int(np.ceil(9.0 * ratio - 1e-9))))


@pytest.mark.parametrize("tol", [1e-3, 1e-6, 1e-12])
def test_dropped_mass_never_exceeds_the_bound(tol):
    """True in-region mass minus the kept mass, from scipy, for means inside, on edges and outside."""
    grid = UniformGrid(Box([-1.0, -0.5, 0.0], [1.0, 0.5, 2.0]), [0.1, 0.05, 0.25])
    sigma = np.array([0.1, 0.04, 0.2])
    rng = np.random.default_rng(3)
    mu = rng.uniform([-1.5, -0.8, -0.5], [1.5, 0.8, 2.5], size=(200, 3))
    # worst cases: a mean on a cell's lower edge, far from the region's edges, on every axis
    mu[:4] = grid.box.lo + grid.eta * np.array([[10, 10, 4], [9, 9, 3], [11, 10, 4], [10, 11, 5]])
    kernel = GaussianGridKernel(grid, mu, sigma, tolerance=tol)
    kept = kernel.expect(np.ones((1, *grid.shape)), np.zeros(1))[0]
    inside = np.prod([interval_mass(grid.box.lo[k], grid.box.hi[k], mu[:, k], sigma[k])
                      for k in range(3)], axis=0)
    dropped = inside - kept
    assert np.all(dropped >= -1e-15)
    assert np.all(dropped <= kernel.dropped_mass_bound + 1e-15)
    assert kernel.dropped_mass_bound <= tol
    if tol >= 1e-6:    # not vacuous: the worst-case mean drops a good part of the bound
        assert dropped.max() >= 0.3 * kernel.dropped_mass_bound


def test_dropped_mass_bound_api():
    ab = tiny_quadrotor()
    bound = ab.dropped_mass_bound
    assert isinstance(bound, float) and bound == ab.kernel.dropped_mass_bound
    assert 0.0 < bound <= DROPPED_MASS_TOLERANCE
    # the quadrotor's first axis slides (shift axis): it counts even though its band is 9 of 10 cells
    assert bound == pytest.approx(ab.kernel.truncation.bound([0]))
    # bands that span every axis drop nothing
    wide = random_abstraction(3, 3)
    assert all(wide.kernel.truncation.spans(k) for k in range(3))
    assert wide.dropped_mass_bound == 0.0
    loose = Abstraction(ab.game, ab.grid, ab.u_hat, ab.w_hat, truncation_tolerance=1e-4)
    assert ab.dropped_mass_bound < loose.dropped_mass_bound <= 1e-4


# ---------------------------------------------------------------------------- n-D kernels
ND_CASES = {
    "1d-partial": lambda: random_nd(1, 1, [0.05], 0.1),
    "2d-partial-sin": lambda: random_nd(2, 2, [0.1, 0.125], 0.15, nonlinear=True),
    "3d-spanning": lambda: random_nd(3, 3, [0.5, 0.4, 1.0], 0.4),
    "3d-partial": lambda: random_nd(4, 3, [0.2, 0.25, 0.2], 0.12),
    "4d-cs1bas-spanning": lambda: cs1bas_like(),
    "4d-cs1bas-partial": lambda: cs1bas_like(eta12=0.2, eta34=0.5, noise=0.3),
    "4d-partial": lambda: random_nd(5, 4, [0.25, 0.4, 0.5, 0.2], 0.1),
    "quadrotor-sliding": lambda: tiny_quadrotor(),
}


def check_against_reference(ab: Abstraction, seed: int = 0) -> None:
    kernel = ab.kernel
    rng = np.random.default_rng(seed)
    V = rng.random((2, *ab.grid.shape))
    v_phi = rng.random(2)
    sliding = (kernel.order[-1],) if kernel.levels[-1].sliding else ()
    ref = reference_expectation(ab.grid, kernel_means(ab), ab.sigma, V, v_phi,
                                half=kernel.truncation.half, sliding=sliding)
    got = kernel.expect(V, v_phi)
    np.testing.assert_allclose(got, ref, atol=1e-12, rtol=0)
    # and the untruncated kernel differs by at most the dropped mass
    full = reference_expectation(ab.grid, kernel_means(ab), ab.sigma, V, v_phi)
    assert np.all(got <= full + 1e-13)
    assert np.all(full - got <= kernel.dropped_mass_bound * V.max() + 1e-13)


@pytest.mark.parametrize("name", list(ND_CASES))
def test_kernel_matches_scipy_reference(name):
    ab = ND_CASES[name]()
    check_against_reference(ab)
    tr = ab.kernel.truncation
    if "spanning" in name:
        assert all(tr.spans(k) for k in range(ab.grid.dim))
    if "partial" in name:
        assert not all(tr.spans(k) for k in range(ab.grid.dim))


@pytest.mark.parametrize("name", ["3d-partial", "4d-cs1bas-spanning", "4d-cs1bas-partial", "4d-partial",
                                  "quadrotor-sliding"])
def test_blocking_matches_the_reference(name, forced_modes):
    ab = ND_CASES[name]()
    kernel = ab.kernel
    assert kernel._block_level is not None                      # blocking really happens
    assert len(kernel._blocks(2)) > 1
    check_against_reference(ab, seed=1)


def level_bytes(kernel: GaussianGridKernel) -> list[int]:
    """Size of each level's full intermediate table for one value function."""
    return [level.n_keys * row * 8 for level, row in zip(kernel.levels, kernel._widths())]


@pytest.mark.parametrize("name", ["4d-cs1bas-spanning", "4d-cs1bas-partial"])
@pytest.mark.parametrize("blocked", [False, True])
def test_class_mode_matches_the_reference(name, blocked, monkeypatch):
    """Class mode on full tables, and as the blocking level (blocks of whole classes)."""
    monkeypatch.setattr(kernel_module, "_CLASS_MIN_PARENTS", 2)
    monkeypatch.setattr(kernel_module, "_CLASS_ROW", 10**6)
    probe = ND_CASES[name]().kernel
    sizes = level_bytes(probe)
    classes = [i for i, level in enumerate(probe.levels) if level.classes is not None]
    assert classes, "the coupled blocks joined by û form classes"
    if blocked:   # block at the first class level: the tables before it fit, its own does not
        c = classes[0]
        monkeypatch.setattr(kernel_module, "_FULL_LEVEL_BYTES", max(sizes[:c] + [0]) + 1)
        monkeypatch.setattr(kernel_module, "_BLOCK_BYTES", sizes[c] // 3)
        assert sizes[c] >= max(sizes[:c] + [0]) + 1
    ab = ND_CASES[name]()
    kernel = ab.kernel
    assert (kernel._block_level is not None) == blocked
    if blocked:
        assert kernel.levels[kernel._block_level].classes is not None
        assert len(kernel._blocks(2)) > 1
    check_against_reference(ab, seed=2)


def scratch_bytes(ab: Abstraction) -> int:
    ab.expect(np.ones((1, ab.grid.size)), np.zeros(1))
    from repro.core.kernel import _SCRATCH

    return sum(buf.nbytes for buf in _SCRATCH.get(ab.kernel, {}).values())


def test_blocking_bounds_the_work_memory(monkeypatch):
    """Past the budget, the intermediates are evaluated in blocks: work memory stays bounded."""
    unbounded = scratch_bytes(cs1bas_like(eta12=0.2, eta34=0.5, n_u=4))
    monkeypatch.setattr(kernel_module, "_FULL_LEVEL_BYTES", 64 * 2**10)
    monkeypatch.setattr(kernel_module, "_BLOCK_BYTES", 16 * 2**10)
    ab = cs1bas_like(eta12=0.2, eta34=0.5, n_u=4)
    bounded = scratch_bytes(ab)
    assert ab.kernel._block_level is not None
    assert bounded <= unbounded / 4
    assert bounded <= 8 * 64 * 2**10


def test_band_tables_are_per_value_not_per_key():
    """No band table is keyed by the coupled blocks (that would multiply it by |Û′|·|Ŵ|)."""
    ab = cs1bas_like(eta12=0.2, eta34=0.5, n_u=4)
    kernel = ab.kernel
    means = kernel_means(ab)
    for level in kernel.levels:
        assert level.probs.shape[0] == np.unique(means[:, level.axis]).size
    assert max(level.n_keys for level in kernel.levels) > 10 * max(level.probs.shape[0]
                                                                   for level in kernel.levels)


@pytest.mark.parametrize("name", ["4d-cs1bas-partial", "quadrotor-sliding", "3d-partial"])
def test_results_do_not_depend_on_the_thread_count(name, forced_modes):
    ab = ND_CASES[name]()
    rng = np.random.default_rng(5)
    V, v_phi = rng.random((3, ab.grid.size)), rng.random(3)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = ab.expect(V, v_phi)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = ab.expect(V, v_phi)
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(one, many)


def test_quadrotor_slides_along_its_shift_axis():
    ab = tiny_quadrotor()
    assert shift_axes(ab.game) == [0, 1]
    last = ab.kernel.levels[-1]
    assert last.sliding and last.stride > 0


# ---------------------------------------------------------------------------- against the old engine
ORDER_CASES = [
    ("quadrotor-reach", tiny_quadrotor, lambda: reach_avoid_spec(8, "satisfaction")),
    ("quadrotor-sequence", tiny_quadrotor, lambda: sequence_spec(6)),
    ("quadrotor-stay", tiny_quadrotor, lambda: reach_avoid_spec(8, "violation")),
    ("2d-partial-stay", lambda: random_nd(2, 2, [0.1, 0.125], 0.15, nonlinear=True),
     lambda: reach_avoid_spec(6, "violation")),
    ("3d-partial-stay", lambda: random_nd(4, 3, [0.2, 0.25, 0.2], 0.12),
     lambda: reach_avoid_spec(5, "violation")),
    ("3d-partial-sequence", lambda: random_nd(4, 3, [0.2, 0.25, 0.2], 0.3), lambda: sequence_spec(5)),
]


@pytest.mark.parametrize("tolerance", [DROPPED_MASS_TOLERANCE, 1e-4])
@pytest.mark.parametrize("name,make_ab,make_spec", ORDER_CASES, ids=[c[0] for c in ORDER_CASES])
def test_never_above_old_satisfaction_never_below_old_violation(name, make_ab, make_spec, tolerance):
    spec = make_spec()
    base = make_ab()
    ab = Abstraction(base.game, base.grid, base.u_hat, base.w_hat, truncation_tolerance=tolerance)
    old = reference_abstraction(ab)
    moved = 0.0
    for eps, delta in ((0.0, 0.0), (0.02, 0.001)):
        new_V = synthesize(ab, spec, eps, delta).V
        old_V = synthesize(old, spec, eps, delta).V
        # both engines charge their rounding bound per step (the bands, hence the bounds, may differ)
        rounding = spec.horizon * max(ab.rounding_bound, old.rounding_bound)
        budget = spec.horizon * ab.dropped_mass_bound + rounding + 1e-14
        if spec.problem == "satisfaction":
            assert np.all(new_V <= old_V + rounding + 1e-15)
            assert np.all(old_V - new_V <= budget)
        else:
            assert np.all(new_V >= old_V - rounding - 1e-15)
            assert np.all(new_V - old_V <= budget)
        moved = max(moved, float(np.abs(new_V - old_V).max()))
    if tolerance > 1e-6:   # the looser bands really move the values (the ordering is not vacuous)
        assert moved > 1e-12
