"""The transition engine of commit f9d8a91, pinned as the reference of the benchmarks.

This is a verbatim copy of the factorised Gaussian band kernel
(``GaussianGridKernel`` with its fixed 9σ band, ``_band_contract``,
``_shift_correlate``, ``_gather_shift``) as it was before the engine rewrite
of issue 15, so that ``benchmarks/bench_synthesis.py`` can time old and new
side by side in one run and the tests can check that the new values never
exceed the old satisfaction bound (nor fall below the old violation bound).
The only addition is ``GaussianGridKernel.dropped_mass_bound`` (this engine's
own tail bound), which the sound violation operator now requires.

Do not edit it to follow the library: it is the fixed point of comparison.
:func:`reference_abstraction` wraps a :class:`repro.core.abstraction.Abstraction`
so that :func:`repro.core.synthesis.synthesize` runs on this engine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.special import ndtr

from repro.core.abstraction import Abstraction, UniformGrid
from repro.core.models import Game
from repro.errors import DimensionError, NoiseError

#: Number of standard deviations kept on each side of the mean.  The mass
#: beyond it, Φ(−9) ≈ 1.1e-19, is far below the 1e-12 accuracy we promise.
TAIL_SIGMAS = 9.0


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
        """The in-region mass a row of this engine's 9σ band may lose (union bound over axes).

        Not in f9d8a91 itself: the sound worst-case-violation operator of
        ``repro.core.synthesis`` adds it as violation, so the pinned engine states its own
        (about 1e-19 per side, and 0 on axes its band always spans).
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


@dataclass(frozen=True, eq=False)
class _ReferenceAbstraction(Abstraction):
    """An :class:`Abstraction` whose transition operator is the pinned engine."""

    @property
    def kernel(self) -> GaussianGridKernel:  # type: ignore[override]
        if self._kernel is None:
            means, rests = _mean_parts(self.game, self.centers, self.u_hat, self.w_hat)
            n_uw = self.u_hat.shape[0] * self.w_hat.shape[0]
            cell_index = np.indices(self.grid.shape).reshape(self.grid.dim, -1)
            shift = {k: (np.repeat(cell_index[k], n_uw), rest.ravel()) for k, rest in rests.items()}
            object.__setattr__(self, "_kernel", GaussianGridKernel(self.grid, means.reshape(-1, self.game.s),
                                                                   self.sigma, shift=shift))
        return self._kernel

    def expect(self, V: np.ndarray, v_phi: np.ndarray) -> np.ndarray:
        B = np.shape(V)[0]
        out = self.kernel.expect(np.reshape(V, (B, *self.grid.shape)), v_phi)
        return out.reshape(B, self.grid.size, self.u_hat.shape[0], self.w_hat.shape[0])

    @property
    def rounding_bound(self) -> float:
        """The current engine's bound for the same abstraction: the same band masses and nested
        non-negative sums (so the sound operator charges both engines alike)."""
        return Abstraction(game=self.game, grid=self.grid, u_hat=self.u_hat, w_hat=self.w_hat,
                           u_hat_all=self.u_hat_all, truncation_tolerance=self.truncation_tolerance).rounding_bound


def reference_abstraction(ab: Abstraction) -> Abstraction:
    """The same abstraction (game, grid, Û′, Ŵ) on the pinned reference engine."""
    return _ReferenceAbstraction(game=ab.game, grid=ab.grid, u_hat=ab.u_hat, w_hat=ab.w_hat,
                                 u_hat_all=ab.u_hat_all)
