"""The uniform grid of the region of interest and the grids of the inputs (Section 4.1 of the paper).

The region X̂_rs is a box cut into uniform cells whose centres are the representative points;
:func:`axis_cells` is the one cell-location rule; the inputs of Player I and II are the centres of
uniform grids on their boxes (:func:`input_points`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

import numpy as np

from repro.core.models import Box, frozen
from repro.errors import DimensionError, GridError


def axis_cells(values: np.ndarray, lo, eta) -> np.ndarray:
    """floor((v − lo)/η) as int64: the cell of each value along an axis (outside [0, n) when off the grid).

    The one cell-location rule of the package: :meth:`UniformGrid.locate` (with the last cell
    closed), :meth:`BandTruncation.cell_of`, the product's bands (:mod:`repro.crosscheck.product`);
    the compiled twin ``repro.core.controller._locate`` is pinned to :meth:`UniformGrid.locate` by
    ``tests/test_grid_rules.py``.
    """
    return np.floor((values - lo) / eta).astype(np.int64)


def cells_along(lo: float, hi: float, eta: float, key: str) -> int:
    """The number of cells of step ``eta`` in [lo, hi]: a whole number, else a :class:`GridError` naming ``key``."""
    if not eta > 0:
        raise GridError(f"grid step must be positive, got {eta}", key=key,
                        fix=f"give {key} positive cell sizes that divide the region")
    ratio = (hi - lo) / eta
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, abs(ratio)):
        raise GridError(f"step {eta} does not divide the interval [{lo}, {hi}] "
                        f"({ratio:.6g} cells)", key=key,
                        fix="choose a step that divides the interval into a whole number of cells")
    return n


@dataclass(frozen=True)
class UniformGrid:
    """A uniform grid of a box with cell centres as representative points.

    Parameters
    ----------
    box
        The region ``[lo, hi]``.
    eta
        Cell sizes per axis; each must divide its side.
    key
        Config key used in error messages.
    """

    box: Box
    eta: np.ndarray
    key: str = "abstraction.grid"

    def __post_init__(self) -> None:
        eta = frozen(np.broadcast_to(np.asarray(self.eta, dtype=float), self.box.lo.shape))
        object.__setattr__(self, "eta", eta)
        object.__setattr__(self, "_n", tuple(
            cells_along(lo, hi, e, f"{self.key}.eta")
            for lo, hi, e in zip(self.box.lo, self.box.hi, eta)))

    @property
    def dim(self) -> int:
        """Number of axes."""
        return self.box.dim

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of cells along each axis."""
        return self._n  # type: ignore[attr-defined]

    @property
    def size(self) -> int:
        """Total number of cells (φ not included)."""
        return int(np.prod(self.shape))

    def centers_along(self, axis: int) -> np.ndarray:
        """Cell centres along one axis, increasing: lo + (k + ½)η of the numbers as written.

        lo and η are read as the decimals they print as (the shortest representation that
        round-trips, e.g. 0.2 for the float nearest 0.2); each centre is computed from them in
        exact rational arithmetic and rounded once.  So a grid means what its numbers say: the
        centres of [−0.5, 0.5] at step 0.2 are the floats nearest −0.4, −0.2, 0, 0.2, 0.4
        (symmetric, and 0 is 0), not −0.19999999999999996, 2.8e-17 and 0.20000000000000007.
        """
        return _exact_centres(float(self.box.lo[axis]), float(self.eta[axis]), int(self.shape[axis]))

    def edges_along(self, axis: int) -> np.ndarray:
        """Cell edges along one axis (n + 1 values)."""
        n = self.shape[axis]
        return self.box.lo[axis] + self.eta[axis] * np.arange(n + 1)

    def centers(self) -> np.ndarray:
        """All cell centres, shape ``(size, dim)``, in C order of the multi-index."""
        mesh = np.meshgrid(*[self.centers_along(k) for k in range(self.dim)], indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=-1)

    def locate(self, points: np.ndarray) -> np.ndarray:
        """Flat cell index of each point, or -1 outside the region (Π_x).

        Cells are half-open ``[a, b)`` except the last one on each axis, which
        also holds the upper edge of the region.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if pts.shape[-1] != self.dim:
            raise DimensionError(f"points have dimension {pts.shape[-1]}, the grid {self.dim}")
        idx = axis_cells(pts, self.box.lo, self.eta)
        n = np.asarray(self.shape)
        idx = np.where(pts == self.box.hi, n - 1, idx)
        inside = np.all((idx >= 0) & (idx < n), axis=-1)
        flat = np.ravel_multi_index(tuple(np.clip(idx, 0, n - 1).T), self.shape)
        return np.where(inside, flat, -1)


@functools.lru_cache(maxsize=256)
def _exact_centres(lo: float, eta: float, n: int) -> np.ndarray:
    lo_q, eta_q = Fraction(repr(lo)), Fraction(repr(eta))
    out = np.array([float(lo_q + eta_q * (2 * k + 1) / 2) for k in range(n)], dtype=float)
    out.setflags(write=False)
    return out


def grid_steps(eta, dim: int, key: str) -> np.ndarray:
    """Cell sizes from a config value: one positive finite number, or one per axis (``dim`` entries).

    Raises
    ------
    GridError
        Naming ``key`` for a missing, non-numeric, non-positive or wrongly sized value.
    """
    if eta is None:
        raise GridError("no cell size given", key=key, fix=f"give {key} (one number or {dim})")
    try:
        arr = np.atleast_1d(np.asarray(eta, dtype=float))
    except (TypeError, ValueError):
        raise GridError(f"cell sizes {eta!r} are not numbers", key=key,
                        fix=f"give {key} one number or {dim} numbers") from None
    if arr.ndim != 1 or arr.size not in (1, dim):
        raise GridError(f"{arr.size} cell sizes given for {dim} axes", key=key,
                        fix=f"give one number or {dim} numbers")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise GridError(f"cell sizes must be positive and finite, got {arr.tolist()}", key=key,
                        fix=f"give {key} positive cell sizes that divide the region")
    return np.broadcast_to(arr, (dim,)).copy()


def distinct_points(points: np.ndarray, key: str, name: str) -> None:
    """Refuse a list of input points (Û′, Ŵ) that holds a point twice: the inputs are a set.

    A repeated point changes nothing of the operators' max and min, but it fools every count
    (the verifier's product-grid test of Ŵ counted 3 diagonal points listed 3 times as a 3 × 3
    grid, and certified a covering radius for a W it did not cover).

    Raises
    ------
    GridError
        Naming ``key`` and the first repeated point.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.shape[0] < 2:
        return
    uniq, counts = np.unique(pts, axis=0, return_counts=True)
    if uniq.shape[0] != pts.shape[0]:
        twice = uniq[int(np.argmax(counts > 1))].tolist()
        raise GridError(f"{name} lists the point {twice} {int(counts.max())} times ({pts.shape[0]} points, "
                        f"{uniq.shape[0]} distinct): the inputs are a set", key=key,
                        fix=f"give each point of {name} once (a uniform grid of its box, or distinct points)")


def input_points(box: Box, eta: Sequence[float] | float | None, key: str) -> np.ndarray:
    """Centres of a uniform grid of an input box, shape ``(n, dim)``.

    A box that is a single point (for example W = {0}) gives that point.
    """
    if box.is_point:
        return box.lo.reshape(1, -1)
    grid = UniformGrid(box, np.asarray(eta, dtype=float), key=key)
    return grid.centers()
