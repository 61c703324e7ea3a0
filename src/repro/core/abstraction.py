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
partial means take (:class:`GaussianGridKernel`), in the axis order of least
work.  Each row keeps, per axis, a band of cells around μ chosen by one rule,
:func:`band_truncation`: the in-region mass it drops is at most a tolerance
(1e-12 by default) and is bounded rigorously by ``dropped_mass_bound``; it
carries value 0 (failure for robust satisfaction; the worst-case-violation
operator adds the bound as violation).  The Storm and paynt product builders
must use the same rule.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr

from repro.core.grid import UniformGrid, axis_cells, cells_along, distinct_points, grid_steps, input_points
from repro.core.kernel import GaussianGridKernel
from repro.core.kernel import rounding_bound as kernel_rounding_bound
from repro.core.models import NONLINEARITIES, Game, frozen
from repro.core.truncation import (
    DROPPED_MASS_TOLERANCE,
    NDTR_REL,
    U_ROUND,
    BandTruncation,
    band_truncation,
    cell_probabilities,
    gamma_n,
    independent_noise_sigma,
    noise_correlation_charge,
    sigma_rounding,
)
from repro.errors import DimensionError

__all__ = ["DROPPED_MASS_TOLERANCE", "NDTR_REL", "U_ROUND", "Abstraction", "BandTruncation", "GaussianGridKernel",
           "UniformGrid", "axis_cells", "band_truncation", "band_widths", "cell_probabilities", "cells_along",
           "grid_steps", "independent_noise_sigma", "input_points", "outside_mass", "shift_axes"]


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
    """Means (shape ``(n_x, n_u, n_w, s)``) and, for every shift axis k, the rest_k with mean_k = x_k + rest_k."""
    by_axis, rests = _mean_parts_by_axis(game, x, u, w)
    return np.moveaxis(by_axis, 0, -1), rests


def _mean_parts_by_axis(game: Game, x: np.ndarray, u: np.ndarray, w: np.ndarray
                        ) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """As :func:`_mean_parts`, with the means stored axis by axis: shape ``(s, n_x, n_u, n_w)``."""
    s = game.s
    shifts = set(shift_axes(game))
    fx = np.zeros(x.shape[0])
    for j in np.flatnonzero(game.F[0]):
        fx = fx + game.F[0, j] * x[:, j]
    phi = game.phi(fx)
    out = np.empty((s, x.shape[0], u.shape[0], w.shape[0]))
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
        if i in shifts:
            rest = (xs[:, None, None] + us[None, :, None]) + ws[None, None, :]
            rests[i] = rest
            np.add(x[:, i, None, None], rest, out=out[i])
        else:   # (xs + us) + ws, written in place (no temporaries of the full size)
            np.add(xs[:, None, None], us[None, :, None], out=out[i])
            out[i] += ws[None, None, :]
    return out, rests


def mean_error_bound(game: Game, x: np.ndarray, u: np.ndarray, w: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Per axis, a bound of |μ̃_i − μ_i| for the float means of :func:`_mean_parts_by_axis`, and the scale.

    μ_i = Σ_j A_ij x_j + E_i φ(Σ_j F_j x_j) + c_i + Σ_k B_ik u_k + Σ_l D_il w_l is the exact mean of the
    float data (real arithmetic, the exact φ); μ̃_i is what the code computes, for every x among the
    rows of ``x``, u of ``u`` and w of ``w``.

    Returns
    -------
    error, scale : numpy.ndarray
        ``error[i]`` bounds |μ̃_i − μ_i|, ``scale[i]`` bounds Σ|terms| of μ_i (and |μ̃_i|).

    Notes
    -----
    The derivation (IEEE-754 binary64, unit roundoff u, γ_n = nu/(1 − nu); Higham, *Accuracy and
    Stability of Numerical Algorithms*, Lemma 3.1 and eq. (3.4)):

    * The argument of φ, z̃ = fl(Σ_{F_j ≠ 0} F_j x_j), summed left to right from 0 over n_F
      products: |z̃ − z| ≤ γ_{n_F + 1}·S_F with S_F = Σ_j |F_j|·max|x_j|.
    * φ: |φ(z̃) − φ(z)| ≤ Lip·|z̃ − z| (Lip = max(|b_lo|, |b_hi|) of the registered slope bounds), and
      the library's value fl(φ(z̃)) is within ``rel·u·|φ(z̃)| + 2⁻¹⁰⁷⁴`` of φ(z̃) (the float model
      :attr:`Nonlinearity.float_rel`: numpy's sin and tanh, checked against arb in
      ``tests/test_rounding.py``).  So Δφ ≤ Lip·γ_{n_F+1}·S_F + rel·u·min(sup|φ|, S_F(1 + γ)) + 2⁻¹⁰⁷⁴.
    * The mean is a sum of T_i leaves (the products A_ij x_j, E_i·φ̃, the constant c_i, B_ik u_k,
      D_il w_l, and x_i itself along a shift axis): xs, us and ws are each summed left to right from
      0, then (xs + us) + ws, then x_i + rest along a shift axis.  Every leaf passes through at most
      T_i + 4 roundings (its product, the additions of its own chain, the two outer additions, the
      shift), in whatever order, so |μ̃_i − μ̂_i| ≤ γ_{T_i + 4}·Σ|leaves| where μ̂_i is the same sum of
      the computed leaves (a bound in the number of terms: for a thousand inputs it is a thousand
      times larger than for one).  The one leaf that is not exact is E_i·φ̃, off by |E_i|·Δφ.

    Hence error_i = γ_{T_i+4}·scale_i + |E_i|·Δφ·(1 + γ_{T_i+4}), with scale_i = Σ_j |A_ij| max|x_j| +
    |E_i|·(min(sup|φ|, S_F) + Δφ) + |c_i| + Σ_k |B_ik| max|u_k| + Σ_l |D_il| max|w_l|.  Everything is
    rounded up by a relative 1e-9 (far above the rounding of this evaluation itself).
    """
    nl = NONLINEARITIES[game.nonlinearity]
    xm = np.max(np.abs(np.atleast_2d(x)), axis=0, initial=0.0)
    um = np.max(np.abs(np.atleast_2d(u)), axis=0, initial=0.0)
    wm = np.max(np.abs(np.atleast_2d(w)), axis=0, initial=0.0)
    F = np.asarray(game.F, float).reshape(-1)
    E = np.asarray(game.E, float).reshape(-1)
    s_F = float(np.abs(F) @ xm)
    g_F = gamma_n(int(np.count_nonzero(F)) + 1)
    lip = max(abs(float(b)) for b in nl.slope)
    phi_max = min(nl.sup, s_F * (1.0 + g_F))
    d_phi = (lip * g_F * s_F + nl.float_rel * U_ROUND * phi_max + 2.0 ** -1074) if nl.sup > 0 else 0.0
    error = np.zeros(game.s)
    scale = np.zeros(game.s)
    for i in range(game.s):
        leaves = (int(np.count_nonzero(game.A[i]))          # with x_i itself along a shift axis (A_ii = 1) + int(E[i] != 0) + int(game.c[i] != 0)
                  + int(np.count_nonzero(game.B[i])) + int(np.count_nonzero(game.D[i])))
        g = gamma_n(leaves + 4)
        scale[i] = (float(np.abs(game.A[i]) @ xm) + abs(E[i]) * (phi_max + d_phi) + abs(float(game.c[i]))
                    + float(np.abs(game.B[i]) @ um) + float(np.abs(game.D[i]) @ wm))
        error[i] = g * scale[i] + abs(E[i]) * d_phi * (1.0 + g)
    return error * (1.0 + 1e-9), scale * (1.0 + 1e-9)


@dataclass(frozen=True, eq=False)
class Abstraction:
    """The finite abstraction D̂ of an (abstract, possibly reduced) game.

    Parameters
    ----------
    game
        The game the grid discretises (the reduced game, or the original when P = I).
    grid
        Grid of the region of interest.
    u_hat
        Player I's finite inputs Û′ the synthesis may use, shape ``(n_u, m̂)``: distinct points.
    w_hat
        Player II's finite inputs Ŵ, shape ``(n_w, p)``: distinct points.
    u_hat_all
        All of Û (for memory accounting); defaults to ``u_hat``.
    truncation_tolerance
        In-region mass each kernel row may drop (:func:`band_truncation`).

    An abstraction is read-only: its fields cannot be assigned and its arrays cannot be written
    (σ, the centres and the kernel, built on first use, included), so that the values computed
    on it, and the cache entries keyed by its content, belong to what it holds.

    Raises
    ------
    DimensionError
        For inputs of the wrong shape.
    GridError
        For an input listed twice (Û′ and Ŵ are sets: a repeated point would be counted twice).
    """

    game: Game
    grid: UniformGrid
    u_hat: np.ndarray
    w_hat: np.ndarray
    u_hat_all: np.ndarray | None = None
    truncation_tolerance: float = DROPPED_MASS_TOLERANCE
    sigma: np.ndarray = field(init=False, repr=False, compare=False)
    centers: np.ndarray = field(init=False, repr=False, compare=False)
    _kernel: GaussianGridKernel | None = field(default=None, init=False, repr=False, compare=False)
    kernel_seconds: float = field(default=0.0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "u_hat", frozen(np.atleast_2d(np.asarray(self.u_hat, dtype=float))))
        set_(self, "w_hat", frozen(np.atleast_2d(np.asarray(self.w_hat, dtype=float))))
        set_(self, "u_hat_all", self.u_hat if self.u_hat_all is None else frozen(np.atleast_2d(self.u_hat_all)))
        set_(self, "truncation_tolerance", float(self.truncation_tolerance))
        if self.grid.dim != self.game.s:
            raise DimensionError(f"grid has {self.grid.dim} axes, the abstract game {self.game.s} states",
                                 key="abstraction.region")
        if self.u_hat.shape[1] != self.game.m or self.u_hat.shape[0] == 0:
            raise DimensionError(f"Û′ has shape {self.u_hat.shape}, the game has {self.game.m} inputs",
                                 key="abstraction.u")
        if self.w_hat.shape[1] != self.game.p:
            raise DimensionError(f"Ŵ has shape {self.w_hat.shape}, the game has {self.game.p} "
                                 "adversary inputs", key="abstraction.w")
        distinct_points(self.u_hat, "abstraction.u_prime", "Û′")
        distinct_points(self.w_hat, "abstraction.w", "Ŵ")
        set_(self, "sigma", frozen(independent_noise_sigma(self.game.R)))
        set_(self, "centers", frozen(self.grid.centers()))

    @property
    def n_states(self) -> int:
        """|X̂| including φ."""
        return self.grid.size + 1

    def means(self) -> np.ndarray:
        """Successor means for all (x̂, û, ŵ), shape ``(n_x, n_u, n_w, s)``."""
        return _mean_coordinates(self.game, self.centers, self.u_hat, self.w_hat)

    @property
    def kernel(self) -> GaussianGridKernel:
        """The factorised transition operator (built on first use, then read-only; ``kernel_seconds``
        times the build)."""
        if self._kernel is None:
            t0 = time.perf_counter()
            by_axis, rests = _mean_parts_by_axis(self.game, self.centers, self.u_hat, self.w_hat)
            n_uw = self.u_hat.shape[0] * self.w_hat.shape[0]
            cell_index = np.indices(self.grid.shape).reshape(self.grid.dim, -1)
            shift = {k: (np.repeat(cell_index[k], n_uw), rest.ravel()) for k, rest in rests.items()}
            kernel = GaussianGridKernel(
                self.grid, by_axis.reshape(self.game.s, -1).T, self.sigma, shift=shift,
                tolerance=self.truncation_tolerance,
                factor_shape=(*self.grid.shape, self.u_hat.shape[0], self.w_hat.shape[0]))
            object.__setattr__(self, "kernel_seconds", time.perf_counter() - t0)
            object.__setattr__(self, "_kernel", kernel)
        return self._kernel

    @property
    def kernel_built(self) -> bool:
        """True once :attr:`kernel` has been built (a cached synthesis never builds it)."""
        return self._kernel is not None

    @property
    def dropped_mass_bound(self) -> float:
        """Upper bound of the in-region mass each row of :meth:`expect` drops (it carries value 0).

        Robust satisfaction counts it as failure as it is; a worst-case-violation
        operator must add it as violation.  See :func:`band_truncation`.
        """
        return self.kernel.dropped_mass_bound

    @property
    def mean_scale(self) -> np.ndarray:
        """Per axis, a bound of Σ|terms| of the mean coordinate over all (x̂, û, ŵ).

        Σ_j |Â_ij|·max|x̂_j| + Σ|B̂_ik|·max|û_k| + Σ|D̂_il|·max|ŵ_l| + |Ê_i|·max|φ| + |ĉ_i|, with
        max|φ| ≤ min(sup|φ|, max|F̂x̂|) (every registered φ has φ(0) = 0 and slopes in [−1, 1]).
        """
        return mean_error_bound(self.game, self.centers, self.u_hat, self.w_hat)[1]

    @property
    def mean_error(self) -> np.ndarray:
        """Per axis, a bound of |μ̃ − μ| for the float means (:meth:`means`) against the exact means of
        the float data (:func:`mean_error_bound`)."""
        return mean_error_bound(self.game, self.centers, self.u_hat, self.w_hat)[0]

    @property
    def rounding_bound(self) -> float:
        """A bound of the floating-point error of every entry of :meth:`expect` for 0 ≤ V ≤ 1.

        The entries of :meth:`expect` against Σ V T̂ with T̂ the exact Gaussian cell masses of the
        exact means of the float data: :meth:`GaussianGridKernel.rounding_bound` with the means'
        error (:func:`mean_error_bound`) and σ's (:func:`sigma_rounding`), plus the total variation
        that treating the noise as independent per axis may cost (:func:`noise_correlation_charge`;
        0 when R̂R̂ᵀ is diagonal).  The sound operator charges it every step.
        """
        err, scale = mean_error_bound(self.game, self.centers, self.u_hat, self.w_hat)
        truncation = band_truncation(self.grid, self.sigma, self.truncation_tolerance)
        # every shift axis as if contracted sliding, |μ̃| ≤ scale + err: at least the built kernel's own
        # bound (GaussianGridKernel.rounding_bound), known before the kernel is built (a cached
        # synthesis is checked against synthesis.max_rounding_share without building it)
        bound = kernel_rounding_bound(truncation, shift_axes(self.game), (scale + err) * (1.0 + 1e-9) + 1e-300,
                                      err, sigma_rounding(self.game.R))
        return float(np.nextafter(bound + noise_correlation_charge(self.game.R), np.inf))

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
            pk = cell_probabilities(edges[:-1], edges[1:], means[..., k, None], self.sigma[k])
            shape = [1] * self.grid.dim
            shape[k] = -1
            probs = probs * pk.reshape(means.shape[:3] + tuple(shape))
        inside = probs.reshape(means.shape[:3] + (-1,))
        phi = outside_mass(self.grid, means.reshape(-1, self.grid.dim), self.sigma)
        return np.concatenate([inside, phi.reshape(means.shape[:3] + (1,))], axis=-1)

    def dense_kernel_entries(self) -> int:
        """|X̂|² · |Û′| · |Ŵ|, the entries of the dense kernel as the paper counts them."""
        return self.n_states ** 2 * self.u_hat.shape[0] * self.w_hat.shape[0]


def band_widths(game: Game, grid: UniformGrid,
                tolerance: float = DROPPED_MASS_TOLERANCE) -> tuple[int, ...]:
    """Cells per band along each axis (:func:`band_truncation`), without building the kernel."""
    return tuple(int(w) for w in band_truncation(grid, independent_noise_sigma(game.R), tolerance).width)
