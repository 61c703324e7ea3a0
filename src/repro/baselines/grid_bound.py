r"""Error bounds of the grid-based baseline (paper Section 6.3, Table 5).

The baseline of Section 6.3 is the grid-based abstraction of Abate et al.
(2010), used by Kamgarpour et al. (2011) and Ding et al. (2013).  Its
probabilistic closeness :math:`|p - \hat p| \le e` grows linearly with the
grid size.  Two bounds are offered here for a linear Gaussian model

.. math::  x(k+1) = A x(k) + (\text{inputs}) + \varsigma(k),
           \qquad \varsigma(k) \sim \mathcal N(0, \operatorname{diag}(\sigma^2)),

on a box region of interest with side lengths :math:`L_i`:

* :func:`per_dimension_bound` -- the per-dimension bound for factorised
  Gaussian kernels (Soudjani, Abate and Majumdar, dynamic Bayesian networks
  as abstractions, Section 5).  This is the bound the paper evaluates.
* :func:`global_lipschitz_bound` -- the single-Lipschitz-constant bound of
  Abate et al. (2010), :math:`e = N\,h\,\mathcal L(X_{rs})\,\|\eta\|`.

:func:`required_eta` returns the grid that minimises the number of cells
subject to a target error, and :func:`dense_kernel_memory_gib` the memory of
the dense stochastic kernel on that grid.  :func:`grid_bound_table` collects
all four numbers per property.

Everything is pure numpy; nothing here depends on the rest of ``repro``
except the error classes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from repro.errors import DimensionError, GridError, NoiseError

__all__ = [
    "GridBound",
    "dense_kernel_memory_gib",
    "factor_lipschitz_constants",
    "global_lipschitz_bound",
    "global_lipschitz_constant",
    "grid_bound",
    "grid_bound_table",
    "number_of_cells",
    "per_dimension_bound",
    "per_dimension_constants",
    "region_lengths_of",
    "required_eta",
]

#: Bytes per kernel entry (single-precision float).
BYTES_PER_ENTRY: int = 4
#: Bytes per GiB.
GIB: int = 2**30


# --------------------------------------------------------------------------
# Input checking
# --------------------------------------------------------------------------
def _as_matrix(A: ArrayLike) -> NDArray[np.float64]:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise DimensionError(f"A must be a square matrix, got shape {A.shape}.")
    return A


def _as_vector(v: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    v = np.atleast_1d(np.asarray(v, dtype=float))
    if v.shape != (n,):
        raise DimensionError(f"{name} must have shape ({n},), got {v.shape}.")
    if not np.all(np.isfinite(v)):
        raise DimensionError(f"{name} must be finite, got {v}.")
    return v


def _check_positive(v: NDArray[np.float64], name: str, err: type[Exception]) -> None:
    if np.any(v <= 0):
        raise err(f"{name} must be positive, got {v}.")


def _check_horizon(horizon: float) -> None:
    if horizon < 0:
        raise DimensionError(f"horizon must be non-negative, got {horizon}.")


def _check_model(A: ArrayLike, sigma: ArrayLike, region_lengths: ArrayLike):
    A = _as_matrix(A)
    n = A.shape[0]
    sigma = _as_vector(sigma, n, "sigma")
    _check_positive(sigma, "sigma", NoiseError)
    lengths = _as_vector(region_lengths, n, "region_lengths")
    _check_positive(lengths, "region_lengths", GridError)
    return A, sigma, lengths


# --------------------------------------------------------------------------
# Per-dimension bound (Soudjani, Abate, Majumdar)
# --------------------------------------------------------------------------
def factor_lipschitz_constants(A: ArrayLike, sigma: ArrayLike) -> NDArray[np.float64]:
    r"""Lipschitz constants :math:`h_{ij}` of the Gaussian kernel factors.

    With independent noise per axis the kernel factorises,
    :math:`t(y \mid x) = \prod_i \phi_{\sigma_i}(y_i - a_i^\top x)`.  The
    :math:`i`-th factor is Lipschitz in :math:`x_j` with constant

    .. math:: h_{ij} = |a_{ij}|\,\sup_z |\phi_{\sigma_i}'(z)|
                     = \frac{|a_{ij}|\, e^{-1/2}}{\sqrt{2\pi}\,\sigma_i^2},

    the supremum of :math:`|z|\,\phi_{\sigma}(z)/\sigma^2` being attained
    at :math:`|z| = \sigma`.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    sigma : array_like, shape (n,)
        Noise standard deviation per axis.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        ``h[i, j]``.
    """
    A = _as_matrix(A)
    sigma = _as_vector(sigma, A.shape[0], "sigma")
    _check_positive(sigma, "sigma", NoiseError)
    peak = np.exp(-0.5) / (np.sqrt(2.0 * np.pi) * sigma**2)
    return np.abs(A) * peak[:, None]


def per_dimension_constants(
    A: ArrayLike, sigma: ArrayLike, region_lengths: ArrayLike
) -> NDArray[np.float64]:
    r"""Constants :math:`H_{ij} = h_{ij} L_i` of the per-dimension bound.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    sigma : array_like, shape (n,)
        Noise standard deviation per axis.
    region_lengths : array_like, shape (n,)
        Side lengths :math:`L_i` of the box region of interest.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        ``H[i, j]``.
    """
    A, sigma, lengths = _check_model(A, sigma, region_lengths)
    return factor_lipschitz_constants(A, sigma) * lengths[:, None]


def _per_axis_cost(
    A: ArrayLike, sigma: ArrayLike, region_lengths: ArrayLike, horizon: float
) -> NDArray[np.float64]:
    """Cost :math:`c_j = N \\sum_i H_{ij}` of one unit of grid size along axis j."""
    _check_horizon(horizon)
    return float(horizon) * per_dimension_constants(A, sigma, region_lengths).sum(axis=0)


def per_dimension_bound(
    A: ArrayLike,
    sigma: ArrayLike,
    region_lengths: ArrayLike,
    eta: ArrayLike,
    horizon: float,
) -> float:
    r"""Per-dimension error bound of the grid abstraction.

    .. math:: e = N \sum_i \sum_j H_{ij}\,\eta_j, \qquad
              H_{ij} = \frac{|a_{ij}|\, e^{-1/2}}{\sqrt{2\pi}\,\sigma_i^2} L_i,

    (Soudjani, Abate and Majumdar, DBN abstractions, Section 5), for a linear
    model with independent Gaussian noise :math:`\sigma_i` per axis, a box
    region of side lengths :math:`L_i` and grid sizes :math:`\eta_j`.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    sigma : array_like, shape (n,)
        Noise standard deviation per axis.
    region_lengths : array_like, shape (n,)
        Side lengths :math:`L_i` of the region of interest.
    eta : array_like, shape (n,)
        Grid size per axis.
    horizon : float
        Time horizon :math:`N`.

    Returns
    -------
    float
        The bound :math:`e` (may exceed 1, in which case it is vacuous).
    """
    cost = _per_axis_cost(A, sigma, region_lengths, horizon)
    eta = _as_vector(eta, cost.size, "eta")
    _check_positive(eta, "eta", GridError)
    return float(cost @ eta)


# --------------------------------------------------------------------------
# Global-Lipschitz bound (Abate et al. 2010)
# --------------------------------------------------------------------------
def global_lipschitz_constant(A: ArrayLike, sigma: ArrayLike) -> float:
    r"""Lipschitz constant :math:`h` of the Gaussian kernel in the state.

    The kernel is :math:`t(y \mid x) = \phi_\Sigma(y - Ax)` with
    :math:`\Sigma = \operatorname{diag}(\sigma^2)`.  Its gradient in
    :math:`x` is :math:`A^\top \Sigma^{-1} z\,\phi_\Sigma(z)` with
    :math:`z = y - Ax`, so

    .. math:: |t(y \mid x) - t(y \mid x')| \le h\,\|x - x'\|_2, \qquad
              h = \|A\|_2 \sup_z \|\Sigma^{-1} z\|_2\, \phi_\Sigma(z).

    Substituting :math:`w = \Sigma^{-1/2} z` gives
    :math:`\|\Sigma^{-1} z\| = \|\Sigma^{-1/2} w\| \le \|w\| / \sigma_{\min}`
    (equality along the axis of :math:`\sigma_{\min}`) and
    :math:`\phi_\Sigma(z) = (2\pi)^{-n/2} (\prod_i \sigma_i)^{-1}
    e^{-\|w\|^2/2}`; the maximum of :math:`r e^{-r^2/2}` is
    :math:`e^{-1/2}` at :math:`r = 1`.  Hence

    .. math:: h = \frac{\|A\|_2\, e^{-1/2}}
                       {(2\pi)^{n/2}\, \sigma_{\min} \prod_i \sigma_i},

    which for isotropic noise is
    :math:`\|A\|_2 e^{-1/2} / ((2\pi)^{n/2} \sigma^{n+1})`.  The supremum
    over :math:`z` is exact; the factor :math:`\|A\|_2` (spectral norm) is
    the tightest bound on :math:`\|A^\top v\|` valid for every :math:`v`.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    sigma : array_like, shape (n,)
        Noise standard deviation per axis.

    Returns
    -------
    float
        :math:`h`.
    """
    A = _as_matrix(A)
    n = A.shape[0]
    sigma = _as_vector(sigma, n, "sigma")
    _check_positive(sigma, "sigma", NoiseError)
    density_peak = np.exp(-0.5) / ((2.0 * np.pi) ** (n / 2) * sigma.min() * np.prod(sigma))
    return float(np.linalg.norm(A, 2) * density_peak)


def global_lipschitz_bound(
    A: ArrayLike,
    sigma: ArrayLike,
    region_lengths: ArrayLike,
    eta: ArrayLike,
    horizon: float,
) -> float:
    r"""Global-Lipschitz error bound of Abate et al. (2010).

    .. math:: e = N\, h\, \mathcal L(X_{rs})\, \|\eta\|_2,

    with :math:`h` from :func:`global_lipschitz_constant`.  The reading used
    here: :math:`\mathcal L(\cdot)` is the Lebesgue measure of the region of
    interest (the safe set, called :math:`A` in Abate et al. 2010, not the
    state matrix), :math:`\mathcal L = \prod_i L_i`; and
    :math:`\|\eta\|_2` is the diameter of one grid cell.  For the quadrotor
    and :math:`\psi_1` this gives :math:`5.88 \times 10^5`.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    sigma : array_like, shape (n,)
        Noise standard deviation per axis.
    region_lengths : array_like, shape (n,)
        Side lengths of the region of interest.
    eta : array_like, shape (n,)
        Grid size per axis.
    horizon : float
        Time horizon :math:`N`.

    Returns
    -------
    float
        The bound :math:`e`.
    """
    A, sigma, lengths = _check_model(A, sigma, region_lengths)
    _check_horizon(horizon)
    eta = _as_vector(eta, A.shape[0], "eta")
    _check_positive(eta, "eta", GridError)
    h = global_lipschitz_constant(A, sigma)
    return float(horizon * h * np.prod(lengths) * np.linalg.norm(eta))


# --------------------------------------------------------------------------
# Required grid and its memory
# --------------------------------------------------------------------------
def required_eta(
    A: ArrayLike,
    sigma: ArrayLike,
    region_lengths: ArrayLike,
    horizon: float,
    target: float = 1.0,
) -> NDArray[np.float64]:
    r"""Grid sizes with the fewest cells whose per-dimension bound is ``target``.

    With :math:`c_j = N \sum_i H_{ij}` the bound is
    :math:`e = \sum_j c_j \eta_j`.  Minimise the number of cells
    :math:`\prod_j L_j / \eta_j`, equivalently
    :math:`-\sum_j \log \eta_j`, subject to
    :math:`\sum_j c_j \eta_j = \text{target}`.  The Lagrangian
    :math:`-\sum_j \log\eta_j + \lambda (\sum_j c_j \eta_j - \text{target})`
    is stationary at :math:`1/\eta_j = \lambda c_j`; the constraint gives
    :math:`n/\lambda = \text{target}`, so

    .. math:: \eta_j = \frac{\text{target}}{n\, N \sum_i H_{ij}} ,

    i.e. each axis takes an equal share :math:`\text{target}/n` of the error
    budget.  The objective is strictly convex on the constraint set, so this
    is the unique minimiser.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    sigma : array_like, shape (n,)
        Noise standard deviation per axis.
    region_lengths : array_like, shape (n,)
        Side lengths of the region of interest.
    horizon : float
        Time horizon :math:`N` (positive).
    target : float, default 1.0
        Required error bound.

    Returns
    -------
    numpy.ndarray, shape (n,)
        :math:`\eta`.

    Raises
    ------
    GridError
        If some axis does not influence the bound (:math:`c_j = 0`), so that
        its grid size is unconstrained, or if ``target`` is not positive.
    """
    if target <= 0:
        raise GridError(f"target must be positive, got {target}.")
    cost = _per_axis_cost(A, sigma, region_lengths, horizon)
    if np.any(cost <= 0):
        raise GridError(
            f"axes {np.flatnonzero(cost <= 0).tolist()} do not enter the bound; "
            "their grid size is unconstrained."
        )
    return float(target) / (cost.size * cost)


def number_of_cells(region_lengths: ArrayLike, eta: ArrayLike) -> float:
    r"""Number of grid cells :math:`\prod_j L_j / \eta_j` (not rounded).

    Parameters
    ----------
    region_lengths : array_like, shape (n,)
        Side lengths of the region.
    eta : array_like, shape (n,)
        Grid size per axis.

    Returns
    -------
    float
        The cell count, as a real number.
    """
    lengths = np.atleast_1d(np.asarray(region_lengths, dtype=float))
    eta = _as_vector(eta, lengths.size, "eta")
    _check_positive(eta, "eta", GridError)
    return float(np.prod(lengths / eta))


def dense_kernel_memory_gib(
    region_lengths: ArrayLike, eta: ArrayLike, n_inputs_total: int
) -> float:
    r"""Memory of a dense single-precision stochastic kernel, in GiB.

    .. math:: \Bigl(\prod_j L_j/\eta_j\Bigr)^2 \cdot n_\text{inputs}
              \cdot 4\ \text{B} / 2^{30}.

    Parameters
    ----------
    region_lengths : array_like, shape (n,)
        Side lengths of the region.
    eta : array_like, shape (n,)
        Grid size per axis.
    n_inputs_total : int
        Number of input combinations (e.g. :math:`|\hat U|\cdot|\hat W|`).

    Returns
    -------
    float
        GiB.
    """
    if n_inputs_total < 0:
        raise GridError(f"n_inputs_total must be non-negative, got {n_inputs_total}.")
    cells = number_of_cells(region_lengths, eta)
    return cells**2 * n_inputs_total * BYTES_PER_ENTRY / GIB


# --------------------------------------------------------------------------
# Table
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class GridBound:
    """Error bounds and required grid of one property.

    Attributes
    ----------
    e : float
        Per-dimension bound at the given grid.
    e_global : float
        Global-Lipschitz bound at the given grid.
    eta_required : tuple of float
        Grid giving ``e == target`` with the fewest cells.
    memory_gib_required : float
        Dense kernel memory on that grid, GiB.
    """

    e: float
    e_global: float
    eta_required: tuple[float, ...]
    memory_gib_required: float


def grid_bound(
    A: ArrayLike,
    sigma: ArrayLike,
    region_lengths: ArrayLike,
    eta: ArrayLike,
    horizon: float,
    n_inputs_total: int,
    target: float = 1.0,
) -> GridBound:
    """All baseline numbers of one property; see :class:`GridBound`.

    Parameters
    ----------
    A, sigma, region_lengths, eta, horizon
        As in :func:`per_dimension_bound`.
    n_inputs_total : int
        Input combinations for :func:`dense_kernel_memory_gib`.
    target : float, default 1.0
        Target error of :func:`required_eta`.

    Returns
    -------
    GridBound
    """
    eta_req = required_eta(A, sigma, region_lengths, horizon, target)
    return GridBound(
        e=per_dimension_bound(A, sigma, region_lengths, eta, horizon),
        e_global=global_lipschitz_bound(A, sigma, region_lengths, eta, horizon),
        eta_required=tuple(float(x) for x in eta_req),
        memory_gib_required=dense_kernel_memory_gib(region_lengths, eta_req, n_inputs_total),
    )


def grid_bound_table(
    A: ArrayLike,
    sigma: ArrayLike,
    eta: ArrayLike,
    n_inputs_total: int,
    properties: Mapping[str, tuple[Sequence[float], float]],
    target: float = 1.0,
) -> dict[str, GridBound]:
    """Baseline numbers for several properties (paper Section 6.3, Table 5).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    sigma : array_like, shape (n,)
        Noise standard deviation per axis.
    eta : array_like, shape (n,)
        Grid size per axis at which ``e`` and ``e_global`` are evaluated.
    n_inputs_total : int
        Input combinations for the memory.
    properties : mapping
        ``name -> (region_lengths, horizon)``.
    target : float, default 1.0
        Target error of the required grid.

    Returns
    -------
    dict of str to GridBound
    """
    return {
        name: grid_bound(A, sigma, lengths, eta, horizon, n_inputs_total, target)
        for name, (lengths, horizon) in properties.items()
    }


def region_lengths_of(box: Sequence[tuple[float, float]]) -> NDArray[np.float64]:
    """Side lengths of a box given as ``[(lo, hi), ...]``.

    Parameters
    ----------
    box : sequence of (float, float)
        Bounds per axis.

    Returns
    -------
    numpy.ndarray
        ``hi - lo`` per axis.
    """
    b = np.asarray(box, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2:
        raise DimensionError(f"box must have shape (n, 2), got {b.shape}.")
    lengths = b[:, 1] - b[:, 0]
    _check_positive(lengths, "box side lengths", GridError)
    return lengths
