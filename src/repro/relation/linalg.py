"""Small linear-algebra helpers shared by the relation modules."""

from __future__ import annotations

import numpy as np

from repro.errors import DimensionError


def _sym(X: np.ndarray) -> np.ndarray:
    return 0.5 * (X + X.T)


def _msqrt(M: np.ndarray) -> np.ndarray:
    """Symmetric square root of a positive semidefinite matrix."""
    w, V = np.linalg.eigh(_sym(M))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _points(pts, dim: int, name: str) -> np.ndarray:
    arr = np.asarray(pts, float)
    if arr.ndim <= 1:
        arr = arr.reshape(-1, dim) if dim == 1 or arr.size % dim == 0 else arr
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise DimensionError(f"{name} must have shape (n, {dim}), got {np.shape(pts)}", key=f"relation.{name}")
    return arr


def _tilde_matrix(M_tilde, p: int) -> np.ndarray:
    Mt = np.asarray(M_tilde, float)
    if Mt.ndim == 0 or Mt.size == 1:
        return float(Mt.reshape(-1)[0]) * np.eye(p)
    return Mt.reshape(p, p)
