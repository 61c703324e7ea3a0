"""The (ε,δ)-approximate probabilistic relation of Section 4 (eq. (4.9)), as a record.

    R = {(x, x̂) : (x − P x̂)ᵀ M (x − P x̂) ≤ ε²}

A :class:`Relation` carries everything the synthesis and the controller need:
M, the interface gains K and L, ε, δ, κ, R̃ and the restricted input set Û′.
:func:`repro.framework.build.relation_from_config` reads a published one (every shape checked),
:func:`check_relation_numbers` refuses numbers that cannot be a relation, and
:func:`check_M_tilde` and :func:`check_eps_range` refuse the settings of the verifier and of
Algorithm 1 that cannot be used, before any work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from repro.base.immutable import deep_frozen
from repro.core.models import Box, frozen
from repro.errors import ConfigError, RelationError


@dataclass(frozen=True)
class Relation:
    """An (ε,δ)-approximate probabilistic relation and its interface.

    Parameters
    ----------
    M
        Weight matrix of the relation, shape (s, s), positive definite.
    K, L
        Interface gains of (4.15), shape (m, s); ``L`` is None for linear games.
    epsilon, delta
        The relation's ε and δ.
    kappa
        The contraction factor κ of Definition 4.2, None when not known.
    R_tilde
        Input map R̃ of the interface, shape (m, m̂); None means the default.
    u_prime
        The box Û′ that restricts the abstract inputs Û the controller may use.
    source
        Where the relation comes from (``"paper_quadrotor"``, ``"sdp"``, ...).
    verification
        Margins of every condition of Theorems 4.3 and 4.5 and ``valid``, if checked.
    R_r
        The reduced noise matrix R̂_r the relation was established with (eq. (4.17)),
        None when not recorded (then the reduction's R̂_r is meant).
    search
        Statistics of Algorithm 1 (SDPs solved, wall time, κ grid), if searched.
    """

    M: np.ndarray
    K: np.ndarray
    L: np.ndarray | None
    epsilon: float
    delta: float
    kappa: float | None = None
    R_tilde: np.ndarray | None = None
    u_prime: Box | None = None
    source: str = "config"
    verification: dict[str, Any] | None = field(default=None, compare=False)
    R_r: np.ndarray | None = field(default=None, compare=False)
    search: dict[str, Any] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for name in ("M", "K", "L", "R_tilde", "R_r"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, frozen(value))
        for name in ("verification", "search"):     # read-only records (a verdict cannot be edited)
            object.__setattr__(self, name, deep_frozen(getattr(self, name)))

    def distance(self, x: np.ndarray, Px_hat: np.ndarray) -> np.ndarray:
        """‖x − P x̂‖_M for batched points (last axis = coordinates)."""
        e = np.asarray(x, float) - np.asarray(Px_hat, float)
        return np.sqrt(np.einsum("...i,ij,...j->...", e, self.M, e))

    def summary(self) -> dict[str, Any]:
        """The ``relation`` block of results.json."""
        def arr(a):
            return None if a is None else np.asarray(a, float).tolist()
        return {"M": arr(self.M), "K": arr(self.K), "L": arr(self.L),
                "epsilon": float(self.epsilon), "delta": float(self.delta),
                "kappa": None if self.kappa is None else float(self.kappa),
                "R_tilde": arr(self.R_tilde), "source": self.source,
                "verification": self.verification}


def check_relation_numbers(epsilon: float, delta: float, kappa: float | None, M: np.ndarray) -> None:
    """Refuse, before any work, a relation whose numbers cannot be a relation at all.

    δ ∈ [0, 1), ε > 0 and finite, κ ∈ [0, 1) when given, M finite and exactly symmetric.
    (Positive definiteness is checked by the verifier, after the repair of a published
    relation.)

    Raises
    ------
    RelationError
        Naming the key.
    """
    if not (math.isfinite(delta) and 0.0 <= delta < 1.0):
        raise RelationError(f"δ = {delta} is not a probability in [0, 1)", key="relation.delta",
                            fix="give 0 ≤ δ < 1")
    if not (math.isfinite(epsilon) and epsilon > 0):
        raise RelationError(f"ε = {epsilon} is not a positive number", key="relation.epsilon",
                            fix="give ε > 0")
    if kappa is not None and not (math.isfinite(kappa) and 0.0 <= kappa < 1.0):
        raise RelationError(f"κ = {kappa} is not in [0, 1)", key="relation.kappa",
                            fix="give 0 ≤ κ < 1, or null for the smallest admissible κ")
    if not np.all(np.isfinite(M)):
        raise RelationError("M has non-finite entries", key="relation.M",
                            fix="give a symmetric positive definite M of finite numbers")
    if not np.array_equal(M, M.T):
        raise RelationError(f"M is not symmetric (max |M − Mᵀ| = {np.max(np.abs(M - M.T)):.3g})",
                            key="relation.M", fix="give a symmetric positive definite M")


def check_M_tilde(M_tilde: Any, p: int) -> float | np.ndarray:
    """``relation.M_tilde``, the weight M̃ of R_w (eq. (4.10)): a number > 0, or a p × p symmetric
    positive definite matrix (p: the adversary's dimension).

    Returns
    -------
    float or ndarray
        The number, or the matrix as an array.

    Raises
    ------
    RelationError
        Naming ``relation.M_tilde``: not a number or matrix, non-finite, ≤ 0, of the wrong
        shape, not symmetric or not positive definite (the verifier would divide by it).

    Examples
    --------
    >>> check_M_tilde(2, 1)
    2.0
    >>> check_M_tilde(0, 1)
    Traceback (most recent call last):
    ...
    repro.errors.RelationError: [relation.M_tilde] M̃ = 0 is not positive: ‖w − ŵ‖_M̃ needs M̃ ≻ 0 Fix: give relation.M_tilde a number > 0 (default 1) or a 1 × 1 symmetric positive definite matrix
    """
    fix = f"give relation.M_tilde a number > 0 (default 1) or a {p} × {p} symmetric positive definite matrix"
    try:
        arr = np.asarray(M_tilde, dtype=float)
    except (TypeError, ValueError):
        raise RelationError(f"M̃ = {M_tilde!r} is not a number or a matrix", key="relation.M_tilde",
                            fix=fix) from None
    if not np.all(np.isfinite(arr)):
        raise RelationError(f"M̃ = {arr.tolist()} has non-finite entries", key="relation.M_tilde", fix=fix)
    if arr.size == 1:
        value = float(arr.reshape(-1)[0])
        if value <= 0:
            raise RelationError(f"M̃ = {value:g} is not positive: ‖w − ŵ‖_M̃ needs M̃ ≻ 0", key="relation.M_tilde",
                                fix=fix)
        return value
    if arr.shape != (p, p):
        raise RelationError(f"M̃ has shape {arr.shape}, expected ({p}, {p}) (the adversary's dimension)",
                            key="relation.M_tilde", fix=fix)
    if not np.array_equal(arr, arr.T):
        raise RelationError("M̃ is not symmetric", key="relation.M_tilde", fix=fix)
    smallest = float(np.linalg.eigvalsh(arr).min())
    if smallest <= 0:
        raise RelationError(f"M̃ is not positive definite (smallest eigenvalue {smallest:.3g})",
                            key="relation.M_tilde", fix=fix)
    return arr


def check_eps_range(eps_range: Any) -> tuple[float, float]:
    """``relation.eps_range`` of Algorithm 1: ``[lo, hi]`` with 0 < lo < hi < ∞.

    Raises
    ------
    ConfigError
        Naming ``relation.eps_range``.
    """
    fix = "give relation.eps_range=[lo,hi] with 0 < lo < hi, e.g. [0.01,2]"
    try:
        lo, hi = (float(v) for v in eps_range)
    except (TypeError, ValueError):
        raise ConfigError(f"eps_range {eps_range!r} is not a pair [lo, hi] of numbers", key="relation.eps_range",
                          fix=fix) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        what = "reversed" if math.isfinite(lo) and math.isfinite(hi) and 0 < hi < lo else "not 0 < lo < hi < ∞"
        raise ConfigError(f"eps_range [{lo:g}, {hi:g}] is {what}: the search bisects ε in [lo, hi]",
                          key="relation.eps_range", fix=fix)
    return lo, hi
