"""The band truncation of the Gaussian kernel and its one band-mass formula (Section 4.1 of the paper).

With independent noise per axis, the cell probabilities factorise per axis,
p_k(j | μ_k) = Φ((b_j − μ_k)/σ_k) − Φ((a_j − μ_k)/σ_k) (:func:`cell_probabilities`).  Each row keeps,
per axis, a band of cells around μ chosen by one rule, :func:`band_truncation`: the in-region mass
it drops is at most a tolerance (:data:`DROPPED_MASS_TOLERANCE`) and is bounded rigorously.  The
Storm and paynt product builders use the same rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.special import ndtr, ndtri

from repro.core.grid import UniformGrid, axis_cells
from repro.errors import GridError, NoiseError


#: Largest correlation coefficient |cov_ij|/√(cov_ii·cov_jj) between two axes of the noise R ς that
#: :func:`independent_noise_sigma` accepts as independent; what it accepts is charged as a total
#: variation (:func:`noise_correlation_charge`).
NOISE_CORRELATION_TOL = 1e-12


def independent_noise_sigma(R: np.ndarray, key: str = "model.R") -> np.ndarray:
    """Per-axis standard deviations of R ς, refusing correlated or degenerate noise.

    Two axes count as independent when their correlation coefficient is at most
    :data:`NOISE_CORRELATION_TOL` (relative to their own variances, not to the largest one: an
    axis with a tiny variance can be fully correlated with a large one at a tiny covariance).  The
    kernel treats the noise as independent; the correlations accepted are charged per step by
    :func:`noise_correlation_charge`.

    Raises
    ------
    NoiseError
        If the covariance R Rᵀ is not diagonal or has a zero on its diagonal.
    """
    cov = R @ R.T
    diag = np.diag(cov)
    if np.any(diag <= 0):
        raise NoiseError(f"noise variance is zero on axes {np.flatnonzero(diag <= 0).tolist()}",
                         key=key, fix="every abstract state axis needs Gaussian noise")
    off = np.abs(cov - np.diag(diag)) / np.sqrt(np.outer(diag, diag))
    if np.max(off, initial=0.0) > NOISE_CORRELATION_TOL:
        i, j = (int(v) for v in np.unravel_index(int(np.argmax(off)), off.shape))
        raise NoiseError(
            f"the noise covariance R Rᵀ of the abstract model is not diagonal (axes {i} and {j} have "
            f"correlation {off[i, j]:.3g}); the grid abstraction factorises only over independent noise "
            "per axis", key=key,
            fix="use a model with independent noise per axis (or a reduction whose R̂_r "
                "gives a diagonal covariance)")
    return np.sqrt(diag)


def sigma_rounding(R: np.ndarray) -> float:
    """A bound of |σ̃_i/σ_i − 1| for the float σ̃ of :func:`independent_noise_sigma` against the exact
    σ_i = √(Σ_k R_ik²) of the float R.

    The diagonal of R Rᵀ is a sum of d non-negative terms, so any summation order (BLAS, FMA or
    not) is within γ_d = du/(1 − du) relative (Higham, eq. (3.5)); the square root halves that and
    adds one rounding: γ_d/2 + u, charged as γ_d + 2u.
    """
    d = int(np.shape(R)[1])
    return float(gamma_n(d) + 2.0 * U_ROUND)


def noise_correlation_charge(R: np.ndarray) -> float:
    """An upper bound of the total variation between N(0, R Rᵀ) and N(0, diag R Rᵀ): what treating the
    noise as independent per axis may cost one row of the kernel (0.0 when R Rᵀ is exactly diagonal).

    TV ≤ (3/2)·‖C − I‖_F for the correlation matrix C (Devroye, Mehrabian and Reddad, "The total
    variation distance between high-dimensional Gaussians", 2018, Theorem 1.1), and for
    0 ≤ V ≤ 1 the expectations of V under the two laws differ by at most the TV.  ‖C − I‖_F² =
    Σ_{i≠j} cov_ij²/(cov_ii cov_jj) is computed exactly from the float R (rationals) and its root
    rounded up.
    """
    from fractions import Fraction

    R = np.asarray(R, float)
    s = R.shape[0]
    pairs = [(i, j) for i in range(s) for j in range(i + 1, s)
             if np.any((R[i] != 0) & (R[j] != 0))]
    if not pairs:
        return 0.0
    Rq = [[Fraction(float(v)) for v in row] for row in R]
    var = [sum((v * v for v in row), Fraction(0)) for row in Rq]
    total = Fraction(0)
    for i, j in pairs:
        cov = sum((a * b for a, b in zip(Rq[i], Rq[j])), Fraction(0))
        total += 2 * cov * cov / (var[i] * var[j])
    if total == 0:
        return 0.0
    root = math.sqrt(float(total)) * (1.0 + 1e-12)
    while Fraction(root) ** 2 < total:
        root = math.nextafter(root, math.inf)
    return float(min(1.0, 1.5 * root * (1.0 + 4 * U_ROUND)))


def gamma_n(n: int) -> float:
    """γ_n = nu/(1 − nu) (Higham, Lemma 3.1), rounded up: the relative error of n roundings."""
    nu = n * U_ROUND
    return float(nu / (1.0 - nu) * (1.0 + 4 * U_ROUND)) if n > 0 else 0.0


#: Default tolerance on the probability mass *inside the region* that the band
#: truncation may drop from one row of the kernel (one mean μ).  See
#: :func:`band_truncation`.
DROPPED_MASS_TOLERANCE = 1e-12

#: Unit roundoff of float64.
U_ROUND = 2.0 ** -53

#: The accuracy assumed of ``scipy.special.ndtr`` (Cephes): for z ≤ 0 the relative error is at most
#: NDTR_REL·(1 + z²)·u (the condition number of erfc grows like z²; measured against arb at 128
#: bits: at most 1.6·(1 + z²)·u on 60 000 arguments in [−37, 8.3], tests/test_rounding.py), for
#: z > 0 the absolute error is at most 4u.  Every rounding bound of the certified arithmetic
#: rests on it and on IEEE-754 arithmetic for everything else.
NDTR_REL = 8.0

#: Relative margin by which every tail bound is rounded up.  It covers the
#: floating-point evaluation of ndtr (relative error ~1e-15), of the cell edges
#: and of the cell holding μ (absolute errors ~1e-15, i.e. a relative change of
#: the tail ≤ z·1e-15/σ), with many orders of magnitude to spare.
_BOUND_MARGIN = 1e-9


def _tail(z: np.ndarray | float) -> np.ndarray:
    """Q(z) = P(ς > z) for a standard normal ς, computed in the tail (no cancellation)."""
    return ndtr(-np.asarray(z, dtype=float))


def cell_probabilities(edges_lo: np.ndarray, edges_hi: np.ndarray, mu: np.ndarray,
                       sigma: float) -> np.ndarray:
    """Φ((b − μ)/σ) − Φ((a − μ)/σ), accurate in both tails: the one band-mass formula of the kernel,
    the truncation and the product cross-check."""
    a = (edges_lo - mu) / sigma
    b = (edges_hi - mu) / sigma
    upper = a > 0
    return np.where(upper, ndtr(-a) - ndtr(-b), ndtr(b) - ndtr(a))


@dataclass(frozen=True)
class BandTruncation:
    """The cells a factorised Gaussian kernel keeps per axis (made by :func:`band_truncation`).

    Attributes
    ----------
    lo, eta, n
        Lower edge, cell size and number of cells of the grid, per axis.
    sigma
        Standard deviation of the noise, per axis.
    tolerance
        The per-row tolerance on the dropped in-region mass it was built for.
    half
        Cells kept on each side of the cell holding μ, per axis (≥ 1).
    width
        Cells kept per axis in clipped mode, ``min(2 half + 1, n)``.
    side_bound
        Rigorous upper bound of the mass beyond one edge of the band, per axis:
        ``Q(half·η/σ)`` rounded up; each is ≤ tolerance / (2·dim).
    """

    lo: np.ndarray
    eta: np.ndarray
    n: np.ndarray
    sigma: np.ndarray
    tolerance: float
    half: np.ndarray
    width: np.ndarray
    side_bound: np.ndarray

    @property
    def dim(self) -> int:
        """Number of axes."""
        return int(self.n.size)

    def spans(self, axis: int) -> bool:
        """Whether the clipped band along ``axis`` is the whole axis (nothing dropped there)."""
        return bool(self.width[axis] == self.n[axis])

    def cell_of(self, axis: int, mu: np.ndarray) -> np.ndarray:
        """Index c of the cell holding each μ along ``axis`` (may lie outside ``[0, n)``)."""
        return axis_cells(np.asarray(mu, dtype=float), self.lo[axis], self.eta[axis])

    def start(self, axis: int, mu: np.ndarray) -> np.ndarray:
        """First kept cell along ``axis`` in clipped mode: ``clip(c − half, 0, n − width)``."""
        n, w = int(self.n[axis]), int(self.width[axis])
        return np.clip(self.cell_of(axis, mu) - int(self.half[axis]), 0, n - w)

    def band(self, axis: int, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clipped band of each mean: first cell ``(N,)`` and the cell probabilities ``(N, width)``.

        Cell ``start[i] + j`` has probability ``probs[i, j]`` (exact, from the Gaussian CDF
        evaluated in its tails); every kept cell lies inside the grid.
        """
        mu = np.asarray(mu, dtype=float).ravel()
        start = self.start(axis, mu)
        cells = start[:, None] + np.arange(int(self.width[axis]))[None, :]
        lo, eta = self.lo[axis], self.eta[axis]
        probs = cell_probabilities(lo + eta * cells, lo + eta * (cells + 1), mu[:, None],
                                    float(self.sigma[axis]))
        return start, probs

    def bound(self, sliding: Sequence[int] = ()) -> float:
        """Upper bound of the in-region mass one row drops, for any mean μ.

        Parameters
        ----------
        sliding
            Axes used in sliding mode (the band ``c − half … c + half`` cut to the grid,
            not clipped into it); there the band may miss cells even if ``2 half + 1 ≥ n``.

        Returns
        -------
        float
            ``Σ_k 2·side_bound[k]`` over the axes that can drop mass (a union bound over
            axes and sides); at most ``tolerance``.
        """
        sliding = set(int(k) for k in sliding)
        return float(sum(2.0 * self.side_bound[k] for k in range(self.dim)
                         if k in sliding or not self.spans(k)))

    @property
    def dropped_mass_bound(self) -> float:
        """:meth:`bound` with every axis in clipped mode."""
        return self.bound()


def _side_bound(z: float) -> float:
    """Q(z) rounded up by the margin: a rigorous bound of the mass beyond z standard deviations."""
    return float(_tail(z)) * (1.0 + _BOUND_MARGIN)


#: The widest band half-width (cells) the kernel is built for: beyond it the noise spans more than
#: two billion cells of the grid, the band's tables cannot be allocated, and the float steps h·η/σ
#: no longer tell h from h + 1 (R = 10³⁰·I looped for ever, 10²⁰·I overflowed int64).
MAX_HALF = 2 ** 31


def _smallest_half(ratio: float, per_side: float, z: float) -> int:
    """Smallest h ≥ 1 with _side_bound(h·ratio) ≤ per_side (ratio = η/σ, z ≈ Q⁻¹(per_side)).

    Raises
    ------
    NoiseError
        When h would exceed :data:`MAX_HALF` cells (the noise is far wider than the grid's cells).
    """
    if not (ratio > 0.0 and z / ratio <= MAX_HALF):
        raise NoiseError(f"the noise is {1.0 / ratio:.3g} cells of the grid wide (σ/η): its band would span more "
                         f"than {MAX_HALF:.3g} cells, which no kernel can hold", key="model.R",
                         fix="shrink the noise (model.R) or coarsen the grid (abstraction.eta); with noise this "
                             "wide every successor leaves the region anyway")
    h = max(1, int(np.ceil(z / ratio)))
    while _side_bound(h * ratio) > per_side:
        h += 1
    while h > 1 and _side_bound((h - 1) * ratio) <= per_side:
        h -= 1
    return h


def band_truncation(grid: UniformGrid, sigma: np.ndarray,
                    tolerance: float = DROPPED_MASS_TOLERANCE) -> BandTruncation:
    """The truncation rule of the Gaussian band kernel: one rule for every consumer.

    The transition operator, and the sparse products built for Storm and paynt,
    keep from each row T̂(· | μ) only a band of cells around μ per axis.  This
    function decides the bands; nothing else may.

    Parameters
    ----------
    grid
        The grid of the region of interest.
    sigma
        Standard deviation of the independent Gaussian noise per axis.
    tolerance
        Largest in-region probability mass a row may drop (> 0).

    Returns
    -------
    BandTruncation

    Notes
    -----
    Contract.  The tolerance is split evenly over the 2·dim band edges:
    ``half_k`` is the smallest integer ≥ 1 with ``Q(half_k·η_k/σ_k) ≤
    tolerance/(2·dim)`` (Q the standard normal tail, computed as ``ndtr(−z)``
    and rounded up).  For a row with mean μ — inside the region or not — keep
    along axis k either

    * (clipped mode, :meth:`BandTruncation.band`) the ``width_k = min(2 half_k + 1, n_k)``
      cells from ``clip(c_k − half_k, 0, n_k − width_k)``, c_k the cell holding μ_k; or
    * (sliding mode) the cells ``c_k − half_k … c_k + half_k`` that lie in the grid.

    Every kept cell keeps its exact probability.  A dropped cell of axis k starts
    at least ``half_k·η_k`` from μ_k, so the in-region mass outside the kept
    product of bands is at most :meth:`BandTruncation.bound` ≤ tolerance (union
    bound over axes and sides; an axis whose clipped band is the whole axis
    contributes 0).  Mass outside the region is never truncated: it is φ's,
    computed exactly by :func:`outside_mass`.  The dropped mass carries no value:
    it counts as failure for robust satisfaction, and a worst-case-violation
    operator must add the bound as violation.
    """
    tolerance = float(tolerance)
    if not (np.isfinite(tolerance) and 0.0 < tolerance < 1.0):
        raise GridError(f"the truncation tolerance must lie in (0, 1), got {tolerance}",
                        key="abstraction.truncation_tolerance")
    sigma = np.broadcast_to(np.asarray(sigma, dtype=float), (grid.dim,))
    per_side = tolerance / (2 * grid.dim)
    z = -float(ndtri(per_side / (1.0 + _BOUND_MARGIN)))
    half = [_smallest_half(float(grid.eta[k] / sigma[k]), per_side, z) for k in range(grid.dim)]
    side = [_side_bound(h * float(grid.eta[k] / sigma[k])) for k, h in enumerate(half)]
    n = np.asarray(grid.shape, dtype=np.int64)
    half_a = np.asarray(half, dtype=np.int64)
    return BandTruncation(lo=grid.box.lo.astype(float), eta=grid.eta.astype(float), n=n,
                          sigma=sigma.copy(), tolerance=tolerance, half=half_a,
                          width=np.minimum(2 * half_a + 1, n), side_bound=np.asarray(side))


# ---------------------------------------------------------------------------- compiled kernels
# Every output entry is summed by one thread in a fixed order, so results do not
# depend on the number of threads.  Inner loops run over slices (computed once per
# band cell) so that the compiler sees unit-stride, non-negative indices and
# vectorises them; band cells are taken four at a time to cut the read-modify-write
# traffic on the accumulator.
