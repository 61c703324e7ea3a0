"""The two radii a relation is defined with: the chi-square radius of γ2 and the covering
radius of Ŵ in W (the smallest ε̃ for which R_w holds)."""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
from scipy.special import chdtri

from repro.core.models import Box
from repro.errors import ConfigError, DimensionError, RelationError
from repro.relation.linalg import _tilde_matrix

#: Readings of the chi-square radius of γ2.
CHI2_READINGS = ("sqrt", "literal")


def chi2_radius(delta: float, d: int, reading: str = "sqrt") -> float:
    """Radius c of the noise ball in γ2.

    ``"sqrt"``: c = √χ⁻¹_d(1−δ), so that P{‖ς‖ ≤ c} = 1−δ (correct);
    ``"literal"``: c = χ⁻¹_d(1−δ) as printed in (4.14).  It exists to reproduce the
    paper's ε = 0.1509 for the running example; it is conservative only while
    χ⁻¹_d(1−δ) ≥ √χ⁻¹_d(1−δ), i.e. χ⁻¹_d(1−δ) ≥ 1 (δ ≤ 0.317 for d = 1, δ ≤ 0.607 for
    d = 2), and is refused beyond.  δ = 0 gives ∞.

    Examples
    --------
    >>> round(chi2_radius(0.3, 1), 4), round(chi2_radius(0.001, 1, "literal"), 3)
    (1.0364, 10.828)
    >>> chi2_radius(0.0, 2)
    inf
    """
    if reading not in CHI2_READINGS:
        raise ConfigError(f"unknown chi-square reading {reading!r}", key="relation.chi2_reading",
                          fix=f"use one of {CHI2_READINGS}")
    if not 0.0 <= delta < 1.0:
        raise ConfigError(f"δ = {delta} is not in [0, 1)", key="relation.delta")
    if delta == 0.0:
        return float("inf")
    q = float(chdtri(d, delta))            # χ⁻¹_d(1 − δ), the upper-tail inverse (accurate for small δ)
    if reading == "literal" and q < 1.0:
        raise ConfigError(
            f"the literal chi-square reading c = χ⁻¹_{d}(1−δ) = {q:.4g} is below the correct radius "
            f"√χ⁻¹_{d}(1−δ) = {np.sqrt(q):.4g} for δ = {delta}: it would under-state γ2",
            key="relation.chi2_reading", fix="use relation.chi2_reading=sqrt (the correct radius)")
    return float(np.sqrt(q)) if reading == "sqrt" else q


def covering_radius_squared(W: Box, w_hat: np.ndarray, M_tilde=1.0):
    """max over w ∈ W of ‖w − Π_w(w)‖²_M̃, exactly (a rational, python-flint ``fmpq``).

    Π_w is the Euclidean nearest point of Ŵ.  Ŵ must be a product grid of distinct points (what
    :func:`repro.core.abstraction.input_points` makes) or a single point.  Then the nearest point
    is the nearest centre per axis, W splits into boxes on which Π_w is constant (cut at W's
    corners and the exact midpoints between centres), and the convex norm attains its
    maximum over each box at a vertex.  Every quantity is the exact rational value of the
    float inputs.
    """
    w_hat = np.ascontiguousarray(np.atleast_2d(np.asarray(w_hat, float)))
    p = W.dim
    if w_hat.shape[1] != p:
        raise DimensionError(f"Ŵ has dimension {w_hat.shape[1]}, W has {p}", key="abstraction.w")
    Mt = np.ascontiguousarray(_tilde_matrix(M_tilde, p))
    return _covering_radius_squared(W.lo.tobytes(), W.hi.tobytes(), w_hat.shape, w_hat.tobytes(), Mt.tobytes())


@functools.lru_cache(maxsize=256)
def _covering_radius_squared(lo_b: bytes, hi_b: bytes, shape: tuple[int, int], w_b: bytes, Mt_b: bytes):
    """:func:`covering_radius_squared` on the arrays' bytes (memoised: the repair verifies ~800 candidates)."""
    from flint import fmpq

    from repro.relation.exact import q, qmat

    W = Box(np.frombuffer(lo_b), np.frombuffer(hi_b))
    w_hat = np.frombuffer(w_b).reshape(shape)
    p = shape[1]
    Mt = qmat(np.frombuffer(Mt_b).reshape(p, p))
    axes = [np.unique(w_hat[:, k]) for k in range(p)]
    distinct = np.unique(w_hat, axis=0).shape[0]      # a point listed twice is one point: count distinct ones
    if distinct != w_hat.shape[0] or int(np.prod([a.size for a in axes])) != distinct:
        raise RelationError("Ŵ is not a product grid, so the covering radius of R_w is not computed",
                            key="abstraction.w", fix="give Ŵ as a uniform grid of a box")
    cuts, nearest = [], []
    for k, c in enumerate(axes):
        cq = [q(v) for v in c]
        lo, hi = q(W.lo[k]), q(W.hi[k])
        mids = [(a + b) / 2 for a, b in zip(cq[:-1], cq[1:])]
        pts = sorted({lo, hi, *[m for m in mids if lo < m < hi]})
        cuts.append([(pts[0], pts[0])] if len(pts) == 1 else list(zip(pts[:-1], pts[1:])))
        nearest.append(cq)
    worst = fmpq(0)
    for box in itertools.product(*cuts):
        centre = []
        for k, (a, b) in enumerate(box):
            mid = (a + b) / 2
            centre.append(min(nearest[k], key=lambda c: abs(c - mid)))
        for v in itertools.product(*box):
            e = [v[k] - centre[k] for k in range(p)]
            val = sum((e[i] * Mt[i, j] * e[j] for i in range(p) for j in range(p)), fmpq(0))
            if val > worst:
                worst = val
    return worst


def covering_radius(W: Box, w_hat: np.ndarray, M_tilde=1.0) -> float:
    """max over w ∈ W of ‖w − Π_w(w)‖_M̃, with Π_w the Euclidean nearest point of Ŵ, rounded up.

    This is the smallest ε̃ for which (w, Π_w(w)) ∈ R_w holds for every w ∈ W
    (Definition 4.1, eq. (4.10)); the float returned is the smallest float ≥ the exact
    value (:func:`covering_radius_squared`), so that R_w holds with it exactly.

    Returns 0 when W is a single point of Ŵ or when Ŵ = W.

    Examples
    --------
    >>> import numpy as np
    >>> from repro.core.models import Box
    >>> W = Box([-0.6], [0.6])
    >>> round(covering_radius(W, np.arange(-0.55, 0.6, 0.1).reshape(-1, 1)), 6)   # the quadrotor's Ŵ
    0.05
    >>> covering_radius(W, np.array([[-0.3], [0.3]]))
    0.3
    """
    from repro.relation.exact import float_above, fmpq_of_arf, precision, sqrt_ball

    r2 = covering_radius_squared(W, w_hat, M_tilde)
    if r2 == 0:
        return 0.0
    with precision():
        return float_above(fmpq_of_arf(sqrt_ball(r2).upper()))


def effective_eps_tilde(eps_tilde: float | None, W: Box, w_hat: np.ndarray, M_tilde=1.0) -> float:
    """ε̃ of the run: the given value, or the covering radius of Ŵ when ``None``."""
    if eps_tilde is None:
        return covering_radius(W, w_hat, M_tilde)
    value = float(eps_tilde)
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"eps_tilde = {eps_tilde} is not a non-negative number", key="relation.eps_tilde",
                          fix="give ε̃ ≥ 0, or null for the covering radius of Ŵ")
    return value
