"""The (ε,δ)-approximate probabilistic relation of Section 4 (eq. (4.9)).

    R = {(x, x̂) : (x − P x̂)ᵀ M (x − P x̂) ≤ ε²}

A :class:`Relation` carries everything the synthesis and the controller need:
M, the interface gains K and L, ε, δ, κ, R̃ and the restricted input set Û′.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .models import Box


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
