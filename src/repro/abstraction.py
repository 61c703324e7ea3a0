"""Finite abstraction of a game on a uniform grid (Section 4.1 of the paper).

The region of interest X̂_rs is a box cut into uniform cells whose centres are
the representative points; one absorbing state φ collects every successor
outside the region.  Inputs of Player I and II are the centres of uniform
grids on their boxes.

The dense kernel T̂(x̂'|x̂,û,ŵ) is never stored.  With additive Gaussian noise
the cell probabilities depend only on the mean μ = f̂(x̂,û,ŵ), and with
independent noise per axis they factorise:

    T̂(x̂'_j | μ) = Π_k p_k(j_k | μ_k),   p_k(j | μ_k) = Φ((b_j − μ_k)/σ_k) − Φ((a_j − μ_k)/σ_k).

The expectation Σ_x̂' V(x̂') T̂(x̂'|μ) is therefore a chain of one-dimensional
banded contractions (one per axis), each over the distinct values that the
partial means take (:class:`GaussianGridKernel`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numba
import numpy as np
from scipy.special import ndtr

from .errors import GridError, NoiseError, DimensionError
from .models import Box, Game

#: Number of standard deviations kept on each side of the mean.  The mass
#: beyond it, Φ(−9) ≈ 1.1e-19, is far below the 1e-12 accuracy we promise.
TAIL_SIGMAS = 9.0


def _cells_along(lo: float, hi: float, eta: float, key: str) -> int:
    if not eta > 0:
        raise GridError(f"grid step must be positive, got {eta}", key=key)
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
        eta = np.broadcast_to(np.asarray(self.eta, dtype=float), self.box.lo.shape).copy()
        object.__setattr__(self, "eta", eta)
        object.__setattr__(self, "_n", tuple(
            _cells_along(lo, hi, e, f"{self.key}.eta")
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
        """Cell centres along one axis, increasing."""
        n = self.shape[axis]
        return self.box.lo[axis] + self.eta[axis] * (np.arange(n) + 0.5)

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
        idx = np.floor((pts - self.box.lo) / self.eta).astype(np.int64)
        n = np.asarray(self.shape)
        idx = np.where(pts == self.box.hi, n - 1, idx)
        inside = np.all((idx >= 0) & (idx < n), axis=-1)
        flat = np.ravel_multi_index(tuple(np.clip(idx, 0, n - 1).T), self.shape)
        return np.where(inside, flat, -1)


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
        raise GridError(f"cell sizes {eta!r} are not numbers", key=key) from None
    if arr.ndim != 1 or arr.size not in (1, dim):
        raise GridError(f"{arr.size} cell sizes given for {dim} axes", key=key,
                        fix=f"give one number or {dim} numbers")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise GridError(f"cell sizes must be positive and finite, got {arr.tolist()}", key=key)
    return np.broadcast_to(arr, (dim,)).copy()


def input_points(box: Box, eta: Sequence[float] | float | None, key: str) -> np.ndarray:
    """Centres of a uniform grid of an input box, shape ``(n, dim)``.

    A box that is a single point (for example W = {0}) gives that point.
    """
    if box.is_point:
        return box.lo.reshape(1, -1)
    grid = UniformGrid(box, np.asarray(eta, dtype=float), key=key)
    return grid.centers()


def independent_noise_sigma(R: np.ndarray, key: str = "model.R") -> np.ndarray:
    """Per-axis standard deviations of R ς, refusing correlated or degenerate noise.

    Raises
    ------
    NoiseError
        If the covariance R Rᵀ is not diagonal or has a zero on its diagonal.
    """
    cov = R @ R.T
    diag = np.diag(cov)
    off = cov - np.diag(diag)
    scale = max(float(np.max(np.abs(diag))), 1e-300)
    if np.max(np.abs(off), initial=0.0) > 1e-12 * scale:
        raise NoiseError(
            "the noise covariance R Rᵀ of the abstract model is not diagonal; the grid "
            "abstraction factorises only over independent noise per axis", key=key,
            fix="use a model with independent noise per axis (or a reduction whose R̂_r "
                "gives a diagonal covariance)")
    if np.any(diag <= 0):
        raise NoiseError(f"noise variance is zero on axes {np.flatnonzero(diag <= 0).tolist()}",
                         key=key, fix="every abstract state axis needs Gaussian noise")
    return np.sqrt(diag)


def _cell_probabilities(edges_lo: np.ndarray, edges_hi: np.ndarray, mu: np.ndarray,
                        sigma: float) -> np.ndarray:
    """Φ((b − μ)/σ) − Φ((a − μ)/σ), accurate in both tails."""
    a = (edges_lo - mu) / sigma
    b = (edges_hi - mu) / sigma
    upper = a > 0
    return np.where(upper, ndtr(-a) - ndtr(-b), ndtr(b) - ndtr(a))


@numba.njit(parallel=True, cache=True, fastmath=True)
def _band_contract(T, parent, start, probs, out):  # pragma: no cover - compiled
    """out[p, u] = Σ_j probs[u, j] · T[p, parent[u], start[u] + j]."""
    P = T.shape[0]
    K, w = probs.shape
    for u in numba.prange(K):
        pu = parent[u]
        s0 = start[u]
        for p in range(P):
            acc = 0.0
            for j in range(w):
                acc += probs[u, j] * T[p, pu, s0 + j]
            out[p, u] = acc


_CHUNK = 1 << 16


def _band_half_width(sigma: float, eta: float) -> int:
    """Cells kept on each side of the cell holding μ.

    The first dropped cell starts at least ``half·η`` from μ, so the dropped
    mass per side is at most Q(half·η/σ) ≤ Q(9) ≈ 1.1e-19.
    """
    return max(1, int(np.ceil(TAIL_SIGMAS * sigma / eta - 1e-9)))


def _unique_pairs(mu: np.ndarray, parent: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct (μ, parent) pairs, their parents and the inverse map (exact equality)."""
    order = np.lexsort((parent, mu))
    mu_s, parent_s = mu[order], parent[order]
    new = np.ones(mu.size, dtype=bool)
    new[1:] = (mu_s[1:] != mu_s[:-1]) | (parent_s[1:] != parent_s[:-1])
    ids = np.cumsum(new) - 1
    inverse = np.empty(mu.size, dtype=np.int64)
    inverse[order] = ids
    return mu_s[new], parent_s[new], inverse


@numba.njit(parallel=True, cache=True, fastmath=True)
def _shift_correlate(T, parent, start0, probs, n_index, out2):  # pragma: no cover - compiled
    """out2[b, i, u] = Σ_j probs[u, j] · T[b, parent[u], start0[u] + i + j] for i < n_index.

    One band per key u slides along its parent row (a 1-D correlation, cache
    friendly).  Cells outside the grid are skipped: their mass belongs to φ.
    """
    B, _, n = T.shape
    K, w = probs.shape
    for u in numba.prange(K):
        p = parent[u]
        acc = np.empty(n_index)
        for b in range(B):
            acc[:] = 0.0
            for j in range(w):
                c = probs[u, j]
                off = start0[u] + j
                i0 = max(0, -off)
                i1 = min(n_index, n - off)
                for i in range(i0, i1):
                    acc[i] += c * T[b, p, off + i]
            for i in range(n_index):
                out2[b, i, u] = acc[i]


@numba.njit(parallel=True, cache=True)
def _gather_shift(out2, key, index, v_phi, phi_mass, out):  # pragma: no cover - compiled
    """out[b, m] = out2[b, index[m], key[m]] + v_phi[b] · phi_mass[m]."""
    B = out.shape[0]
    for m in numba.prange(key.shape[0]):
        for b in range(B):
            out[b, m] = out2[b, index[m], key[m]] + v_phi[b] * phi_mass[m]


@dataclass
class _AxisStep:
    axis: int
    parent: np.ndarray  # (K,) key of the later axes
    start: np.ndarray   # (K,) first cell of the band
    probs: np.ndarray   # (K, w) cell probabilities of the band
    key: np.ndarray | None = None    # shift mode: band of each mean
    index: np.ndarray | None = None  # shift mode: cell offset of each mean
    dense: np.ndarray | None = None  # first step on a short axis: the band as a dense (K, n) matrix


class GaussianGridKernel:
    """Σ_x̂' V(x̂') T̂(x̂' | μ) for many means μ, without the dense kernel.

    Parameters
    ----------
    grid
        The grid of the region of interest.
    means
        Means of the successor distribution, shape ``(N, dim)``.
    sigma
        Standard deviation of the independent Gaussian noise per axis.

    Notes
    -----
    Axes are contracted one at a time, last to first in an order chosen so
    that the axes whose mean depends on fewest others come first.  At each
    step the distinct (partial mean, key of the later axes) pairs are the new
    keys, so a mean coordinate that does not depend on some state coordinates
    is contracted once for all of them.  Bands are ``2 ceil(9σ/η) + 1`` cells
    wide; every probability inside a band is exact, the mass outside it is
    below 1e-19 per side.  Along a shift axis (see :func:`shift_axes`) the
    last contraction stores one band per distinct rest of the mean.
    """

    def __init__(self, grid: UniformGrid, means: np.ndarray, sigma: np.ndarray,
                 shift: dict[int, tuple[np.ndarray, np.ndarray]] | None = None):
        means = np.asarray(means, dtype=float)
        self.shift = shift or {}
        self._buffers: dict[str, np.ndarray] = {}
        if means.ndim != 2 or means.shape[1] != grid.dim:
            raise DimensionError(f"means have shape {means.shape}, expected (N, {grid.dim})")
        self.grid = grid
        self.sigma = np.asarray(sigma, dtype=float)
        self.n_means = means.shape[0]
        self.order = self._axis_order(means)
        self.steps: list[_AxisStep] = []
        key = np.zeros(self.n_means, dtype=np.int64)
        for axis in reversed(self.order):
            key = self._plan_axis(axis, means[:, axis], key)
        self.final_key = key  # None: the last step is already in the order of the means
        self.phi_mass = self._outside_mass(means)
        self._check_probabilities()

    # planning ---------------------------------------------------------------
    @staticmethod
    def _axis_order(means: np.ndarray) -> list[int]:
        """Axes sorted by how many distinct values their mean takes (most first)."""
        distinct = [np.unique(means[:, k]).size for k in range(means.shape[1])]
        return sorted(range(means.shape[1]), key=lambda k: -distinct[k])

    def _plan_axis(self, axis: int, mu: np.ndarray, parent_key: np.ndarray) -> np.ndarray:
        last = len(self.steps) == self.grid.dim - 1
        if last and axis in self.shift:
            return self._plan_shift_axis(axis, parent_key)
        mu_u, parent_u, inverse = _unique_pairs(mu, parent_key)
        if last and mu_u.size > mu.size // 2:
            # Few repeats: one band per mean saves the final gather.
            mu_u, parent_u, inverse = mu, parent_key, None
        n = self.grid.shape[axis]
        eta = self.grid.eta[axis]
        lo = self.grid.box.lo[axis]
        half = _band_half_width(self.sigma[axis], eta)
        width = min(2 * half + 1, n)
        start = np.clip(np.floor((mu_u - lo) / eta).astype(np.int64) - half, 0, n - width)
        probs = np.empty((mu_u.size, width))
        offsets = np.arange(width)
        for a in range(0, mu_u.size, _CHUNK):
            b = min(a + _CHUNK, mu_u.size)
            cells = start[a:b, None] + offsets[None, :]
            probs[a:b] = _cell_probabilities(lo + eta * cells, lo + eta * (cells + 1),
                                             mu_u[a:b, None], self.sigma[axis])
        step = _AxisStep(axis, np.ascontiguousarray(parent_u), start, probs)
        if not self.steps and n <= 8 * width:
            dense = np.zeros((mu_u.size, n))
            np.put_along_axis(dense, start[:, None] + np.arange(width)[None, :], probs, axis=1)
            step.dense = dense
        self.steps.append(step)
        return inverse

    def _plan_shift_axis(self, axis: int, parent_key: np.ndarray) -> None:
        """Final step along a shift axis: one band per distinct (rest, parent).

        The band of a mean c_i + rest is the band of c_0 + rest moved by i cells
        (exact in real arithmetic; in floating point the two means differ by
        rounding only, about 1e-16).
        """
        index, rest = self.shift[axis]
        rest_u, parent_u, key = _unique_pairs(np.asarray(rest, float), parent_key)
        eta, lo = self.grid.eta[axis], self.grid.box.lo[axis]
        half = _band_half_width(self.sigma[axis], eta)
        width = 2 * half + 1
        mu0 = (lo + 0.5 * eta) + rest_u
        start0 = np.floor((mu0 - lo) / eta).astype(np.int64) - half
        cells = start0[:, None] + np.arange(width)[None, :]
        probs = _cell_probabilities(lo + eta * cells, lo + eta * (cells + 1), mu0[:, None],
                                    self.sigma[axis])
        self.steps.append(_AxisStep(axis, np.ascontiguousarray(parent_u), start0,
                                    np.ascontiguousarray(probs), key=key,
                                    index=np.asarray(index, dtype=np.int64)))
        return None

    def _outside_mass(self, means: np.ndarray) -> np.ndarray:
        return outside_mass(self.grid, means, self.sigma)

    def _check_probabilities(self) -> None:
        """No NaN, negative or >1 probability may reach the operators."""
        for step in self.steps:
            if not (np.all(np.isfinite(step.probs)) and np.all(step.probs >= 0) and np.all(step.probs <= 1)):
                raise NoiseError("the abstraction produced cell probabilities outside [0, 1] or NaN",
                                 key="model", fix="check the model for non-finite or huge coefficients")
        if not (np.all(np.isfinite(self.phi_mass)) and np.all((self.phi_mass >= 0) & (self.phi_mass <= 1))):
            raise NoiseError("the abstraction produced an exit probability to φ outside [0, 1]", key="model")

    # evaluation -------------------------------------------------------------
    @property
    def dropped_mass_bound(self) -> float:
        """An upper bound of the in-region mass a row loses to the band truncation.

        Every dropped cell of axis k lies at least ``half_k·η_k`` from the mean, so a
        side loses at most Q(half_k·η_k/σ_k); an axis whose band always spans all its
        cells loses nothing; the union bound sums the axes.
        """
        total = 0.0
        for step in self.steps:
            k = step.axis
            n = self.grid.shape[k]
            half = _band_half_width(self.sigma[k], self.grid.eta[k])
            covers = (2 * half + 1 >= n) if step.key is None else (half >= n - 1)
            if not covers:
                total += 2.0 * float(ndtr(-half * self.grid.eta[k] / self.sigma[k]))
        return total

    @property
    def band_entries(self) -> int:
        """Number of stored band probabilities (the operator's memory, in entries)."""
        return int(sum(step.probs.size for step in self.steps))

    def expect(self, V: np.ndarray, v_phi: np.ndarray) -> np.ndarray:
        """Expected next value for every mean.

        Parameters
        ----------
        V
            Values on the cells, shape ``(B, *grid.shape)`` (a batch of B value functions).
        v_phi
            Value of φ for each batch member, shape ``(B,)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(B, N)``: Σ_cells V T̂ + v_phi · T̂(φ | μ).
        """
        V = np.asarray(V, dtype=float)
        v_phi = np.ascontiguousarray(v_phi, dtype=float)
        B = V.shape[0]
        # Bring the axes into contraction order: order[0] outermost, order[-1] innermost.
        T = np.ascontiguousarray(np.transpose(V, (0, *[1 + k for k in self.order])))
        shape = [self.grid.shape[k] for k in self.order]
        T = T.reshape(B * int(np.prod(shape[:-1])), 1, shape[-1])
        for i, step in enumerate(self.steps):
            if step.key is not None:  # final step along a shift axis, φ added in the gather
                n_index = self.grid.shape[step.axis]
                out2 = self._buffer("corr", (T.shape[0], n_index, step.probs.shape[0]))
                _shift_correlate(T, step.parent, step.start, step.probs, n_index, out2)
                out = np.empty((T.shape[0], step.key.size))
                _gather_shift(out2, step.key, step.index, v_phi, self.phi_mass, out)
                return out
            last = i + 1 == len(self.steps)
            if step.dense is not None and not last:
                # first step on a short axis: BLAS, written straight into the next step's layout
                n_next = shape[-(i + 2)]
                T = np.matmul(step.dense, T.reshape(-1, n_next, shape[-1]).transpose(0, 2, 1))
                continue
            if step.dense is not None:
                out = T[:, 0, :] @ step.dense.T
            else:
                out = np.empty((T.shape[0], step.probs.shape[0]))
                _band_contract(T, step.parent, step.start, step.probs, out)
            if not last:
                n_next = shape[-(i + 2)]
                T = np.ascontiguousarray(out.reshape(-1, n_next, out.shape[1]).transpose(0, 2, 1))
            else:
                T = out
        values = T.reshape(B, -1)
        if self.final_key is not None:
            values = values[:, self.final_key]
        return values + v_phi[:, None] * self.phi_mass[None, :]

    def _buffer(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """A scratch array reused across calls (no page faults in the Bellman loop)."""
        buf = self._buffers.get(name)
        if buf is None or buf.shape != shape:
            buf = np.empty(shape)
            self._buffers[name] = buf
        return buf


def shift_axes(game: Game) -> list[int]:
    """Axes k whose mean is x_k + (terms free of x_k): A_kk = 1 and φ(Fx) not in row k through x_k.

    Along such an axis, moving x̂ one cell moves the successor distribution one
    cell, so the kernel stores one band per value of the remaining terms.
    """
    return [k for k in range(game.s)
            if game.A[k, k] == 1.0 and not (game.E[k, 0] != 0 and game.F[0, k] != 0)]


def outside_mass(grid: UniformGrid, means: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """T̂(φ | μ) = 1 − Π_k P(μ_k + σ_k ς_k ∈ [lo_k, hi_k]), computed from the tails (no cancellation)."""
    log_inside = np.zeros(means.shape[0])
    for k in range(grid.dim):
        a = (grid.box.lo[k] - means[:, k]) / sigma[k]
        b = (grid.box.hi[k] - means[:, k]) / sigma[k]
        outside = ndtr(a) + ndtr(-b)
        with np.errstate(divide="ignore"):
            log_inside += np.log1p(-np.minimum(outside, 1.0))
    return -np.expm1(log_inside)


def _mean_coordinates(game: Game, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Means f̂(x̂, û, ŵ) for all combinations, shape ``(n_x, n_u, n_w, s)``.

    Sums run over the non-zero coefficients only, in a fixed order, so that a
    mean coordinate that does not depend on a state coordinate is bit-for-bit
    the same for all its values (the kernel's planning relies on it).  Along a
    shift axis k (see :func:`shift_axes`) the mean is computed as x_k + rest_k.
    """
    return _mean_parts(game, x, u, w)[0]


def _mean_parts(game: Game, x: np.ndarray, u: np.ndarray, w: np.ndarray
                ) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Means and, for every shift axis k, the rest_k with mean_k = x_k + rest_k."""
    s = game.s
    shifts = set(shift_axes(game))
    fx = np.zeros(x.shape[0])
    for j in np.flatnonzero(game.F[0]):
        fx = fx + game.F[0, j] * x[:, j]
    phi = game.phi(fx)
    out = np.empty((x.shape[0], u.shape[0], w.shape[0], s))
    rests: dict[int, np.ndarray] = {}
    for i in range(s):
        xs = np.zeros(x.shape[0])
        for j in np.flatnonzero(game.A[i]):
            if not (i in shifts and j == i):
                xs = xs + game.A[i, j] * x[:, j]
        if game.E[i, 0] != 0:
            xs = xs + game.E[i, 0] * phi
        if game.c[i] != 0:
            xs = xs + game.c[i]
        us = np.zeros(u.shape[0])
        for j in np.flatnonzero(game.B[i]):
            us = us + game.B[i, j] * u[:, j]
        ws = np.zeros(w.shape[0])
        for j in np.flatnonzero(game.D[i]):
            ws = ws + game.D[i, j] * w[:, j]
        rest = (xs[:, None, None] + us[None, :, None]) + ws[None, None, :]
        if i in shifts:
            rests[i] = rest
            out[..., i] = x[:, i, None, None] + rest
        else:
            out[..., i] = rest
    return out, rests


@dataclass
class Abstraction:
    """The finite abstraction D̂ of an (abstract, possibly reduced) game.

    Parameters
    ----------
    game
        The game the grid discretises (the reduced game, or the original when P = I).
    grid
        Grid of the region of interest.
    u_hat
        Player I's finite inputs Û′ the synthesis may use, shape ``(n_u, m̂)``.
    w_hat
        Player II's finite inputs Ŵ, shape ``(n_w, p)``.
    u_hat_all
        All of Û (for memory accounting); defaults to ``u_hat``.
    """

    game: Game
    grid: UniformGrid
    u_hat: np.ndarray
    w_hat: np.ndarray
    u_hat_all: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.u_hat = np.atleast_2d(np.asarray(self.u_hat, dtype=float))
        self.w_hat = np.atleast_2d(np.asarray(self.w_hat, dtype=float))
        if self.u_hat_all is None:
            self.u_hat_all = self.u_hat
        if self.grid.dim != self.game.s:
            raise DimensionError(f"grid has {self.grid.dim} axes, the abstract game {self.game.s} states",
                                 key="abstraction.region")
        if self.u_hat.shape[1] != self.game.m or self.u_hat.shape[0] == 0:
            raise DimensionError(f"Û′ has shape {self.u_hat.shape}, the game has {self.game.m} inputs",
                                 key="abstraction.u")
        if self.w_hat.shape[1] != self.game.p:
            raise DimensionError(f"Ŵ has shape {self.w_hat.shape}, the game has {self.game.p} "
                                 "adversary inputs", key="abstraction.w")
        self.sigma = independent_noise_sigma(self.game.R)
        self.centers = self.grid.centers()
        self._kernel: GaussianGridKernel | None = None

    @property
    def n_states(self) -> int:
        """|X̂| including φ."""
        return self.grid.size + 1

    @property
    def dropped_mass_bound(self) -> float:
        """Upper bound of the in-region probability a kernel row drops (see the kernel)."""
        return self.kernel.dropped_mass_bound

    def means(self) -> np.ndarray:
        """Successor means for all (x̂, û, ŵ), shape ``(n_x, n_u, n_w, s)``."""
        return _mean_coordinates(self.game, self.centers, self.u_hat, self.w_hat)

    @property
    def kernel(self) -> GaussianGridKernel:
        """The factorised transition operator (built on first use)."""
        if self._kernel is None:
            means, rests = _mean_parts(self.game, self.centers, self.u_hat, self.w_hat)
            n_uw = self.u_hat.shape[0] * self.w_hat.shape[0]
            cell_index = np.indices(self.grid.shape).reshape(self.grid.dim, -1)
            shift = {k: (np.repeat(cell_index[k], n_uw), rest.ravel()) for k, rest in rests.items()}
            self._kernel = GaussianGridKernel(self.grid, means.reshape(-1, self.game.s),
                                              self.sigma, shift=shift)
        return self._kernel

    def expect(self, V: np.ndarray, v_phi: np.ndarray) -> np.ndarray:
        """Σ_x̂' V(x̂') T̂(x̂'|x̂,û,ŵ) for a batch of value functions.

        Returns shape ``(B, n_x, n_u, n_w)``.
        """
        B = np.shape(V)[0]
        out = self.kernel.expect(np.reshape(V, (B, *self.grid.shape)), v_phi)
        return out.reshape(B, self.grid.size, self.u_hat.shape[0], self.w_hat.shape[0])

    def dense_kernel(self) -> np.ndarray:
        """The dense kernel T̂, shape ``(n_x, n_u, n_w, n_x + 1)`` (last column φ).

        For tests and tiny grids only: this is what the paper stores.
        """
        means = self.means()
        probs = np.ones(means.shape[:3] + self.grid.shape)
        for k in range(self.grid.dim):
            edges = self.grid.edges_along(k)
            pk = _cell_probabilities(edges[:-1], edges[1:], means[..., k, None], self.sigma[k])
            shape = [1] * self.grid.dim
            shape[k] = -1
            probs = probs * pk.reshape(means.shape[:3] + tuple(shape))
        inside = probs.reshape(means.shape[:3] + (-1,))
        phi = outside_mass(self.grid, means.reshape(-1, self.grid.dim), self.sigma)
        return np.concatenate([inside, phi.reshape(means.shape[:3] + (1,))], axis=-1)

    def dense_kernel_entries(self) -> int:
        """|X̂|² · |Û′| · |Ŵ|, the entries of the dense kernel as the paper counts them."""
        return self.n_states ** 2 * self.u_hat.shape[0] * self.w_hat.shape[0]


def abstraction_from_config(game: Game, cfg: Mapping, u_prime: Box | None = None) -> Abstraction:
    """Build an :class:`Abstraction` from an ``abstraction`` config block.

    Keys: ``region {lo, hi}``, ``eta``, ``u {lo, hi, eta}``, ``w {lo, hi, eta}``.
    ``u`` and ``w`` default to the game's boxes.  ``u_prime`` restricts Û to Û′.
    """
    grid, u_hat, w_hat, u_all = abstraction_inputs(game, cfg, u_prime)
    return Abstraction(game=game, grid=grid, u_hat=u_hat, w_hat=w_hat, u_hat_all=u_all)


def band_widths(game: Game, grid: UniformGrid) -> tuple[int, ...]:
    """Cells per band along each axis (the kernel's truncation rule), without building the kernel."""
    sigma = independent_noise_sigma(game.R)
    return tuple(min(2 * _band_half_width(sg, e) + 1, n) for sg, e, n in zip(sigma, grid.eta, grid.shape))


def abstraction_inputs(game: Game, cfg: Mapping, u_prime: Box | None = None
                       ) -> tuple[UniformGrid, np.ndarray, np.ndarray, np.ndarray]:
    """The grid, Û′, Ŵ and Û of an ``abstraction`` block: cheap, nothing of size |X̂| is allocated."""
    if cfg.get("region") is None or cfg.get("eta") is None:
        raise GridError("the abstraction needs a region {lo, hi} and cell sizes eta", key="abstraction",
                        fix="give abstraction.region and abstraction.eta")
    region = Box.from_config(cfg["region"], "abstraction.region", dim=game.s)
    grid = UniformGrid(region, grid_steps(cfg["eta"], game.s, "abstraction.eta"), key="abstraction")
    u_cfg = cfg.get("u") or {}
    u_box = Box.from_config(u_cfg, "abstraction.u", dim=game.m) if "lo" in u_cfg else game.U
    u_all = input_points(u_box, None if u_box.is_point else grid_steps(u_cfg.get("eta"), game.m, "abstraction.u.eta"),
                         "abstraction.u")
    w_cfg = cfg.get("w") or {}
    w_box = Box.from_config(w_cfg, "abstraction.w", dim=game.p) if "lo" in w_cfg else game.W
    w_hat = input_points(w_box, None if w_box.is_point else grid_steps(w_cfg.get("eta"), game.p, "abstraction.w.eta"),
                         "abstraction.w")
    u_hat = u_all if u_prime is None else u_all[u_prime.contains(u_all, tol=1e-12)]
    if u_hat.shape[0] == 0:
        raise GridError("the restriction Û′ of the relation keeps none of the inputs Û",
                        key="relation.u_prime", fix="widen relation.u_prime or refine abstraction.u.eta")
    return grid, u_hat, w_hat, u_all
