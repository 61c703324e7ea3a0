"""One cell-location rule: ``axis_cells`` (floor((v − lo)/η)) behind ``UniformGrid.locate``, the band
truncation and the product cross-check, and its compiled twin in the Monte Carlo kernel pinned to it."""

from __future__ import annotations

import numpy as np
import pytest

from repro.core import controller as C
from repro.core.abstraction import UniformGrid, axis_cells, band_truncation
from repro.core.models import Box


def _points(grid: UniformGrid, rng, n: int = 3000) -> np.ndarray:
    lo, hi = grid.box.lo, grid.box.hi
    pts = rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), (n, grid.dim))
    # every cell edge, the region's corners and the upper edge (closed) along each axis
    edges = [lo[k] + grid.eta[k] * np.arange(grid.shape[k] + 1) for k in range(grid.dim)]
    for k in range(grid.dim):
        e = np.repeat(pts[: len(edges[k])], 1, axis=0)
        e[:, k] = edges[k][: len(e)]
        pts = np.vstack([pts, e, np.nextafter(e, -np.inf), np.nextafter(e, np.inf)])
    return np.vstack([pts, lo, hi, np.where(np.arange(grid.dim) % 2 == 0, lo, hi)])


@pytest.mark.parametrize("lo,hi,eta", [([-1.0], [1.0], [0.1]), ([-0.5, 0.0], [0.5, 2.1], [0.05, 0.3]),
                                       ([19.0, 19.0, 15.0], [21.0, 21.0, 22.0], [0.2, 0.25, 0.7])])
def test_compiled_locate_is_uniform_grid_locate(lo, hi, eta):
    grid = UniformGrid(Box(lo, hi), eta)
    pts = _points(grid, np.random.default_rng(0))
    want = grid.locate(pts)
    shape = np.asarray(grid.shape, np.int64)
    got = np.array([C._locate(np.ascontiguousarray(p), grid.box.lo, grid.box.hi, grid.eta, shape) for p in pts])
    assert np.array_equal(got, want)
    assert np.all(want[np.all(pts == grid.box.hi, axis=1)] == grid.size - 1)   # the upper corner is in


def test_the_band_truncation_and_the_grid_share_the_rule():
    grid = UniformGrid(Box([-1.0, 0.0], [1.0, 3.0]), [0.1, 0.25])
    trunc = band_truncation(grid, np.array([0.05, 0.2]), 1e-9)
    mu = np.random.default_rng(1).uniform(-1.5, 3.5, 500)
    for axis in range(2):
        assert np.array_equal(trunc.cell_of(axis, mu), axis_cells(mu, grid.box.lo[axis], grid.eta[axis]))
    inside = (mu > -1.0) & (mu < 1.0)
    idx = grid.locate(np.stack([mu[inside], np.full(inside.sum(), 1.0)], axis=1))
    rows = np.unravel_index(idx, grid.shape)[0]
    assert np.array_equal(rows, axis_cells(mu[inside], -1.0, 0.1))
