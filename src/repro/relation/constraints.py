"""The input constraints of Theorem 4.5: the polytope (4.19)–(4.21) and the largest ε it admits."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from repro.core.models import Box, Game
from repro.errors import RelationError
from repro.relation.linalg import _points


def box_halfspaces(box: Box) -> tuple[np.ndarray, np.ndarray]:
    """The box as ``A_u u ≤ b_u`` with A_u = [I; −I], b_u = [hi; −lo]."""
    m = box.dim
    return np.vstack([np.eye(m), -np.eye(m)]), np.concatenate([box.hi, -box.lo])


def interface_offsets(game: Game, reduction, R_tilde: np.ndarray, x_hat_points,
                      u_prime_points) -> tuple[np.ndarray, np.ndarray]:
    """The two parts of Qx̂ + R̃û + Gφ(FPx̂) + g_c: rows per x̂ (n_x, m) and per û (n_u, m)."""
    X = _points(x_hat_points, reduction.P.shape[1], "x_hat_points")
    Uh = _points(u_prime_points, R_tilde.shape[1], "u_prime_points")
    fx = X @ (game.F @ reduction.P).T
    part_x = X @ reduction.Q.T + game.phi(fx) @ reduction.G.T + _offset(reduction, game.m)
    part_u = Uh @ R_tilde.T
    return part_x, part_u


def _offset(reduction, m: int) -> np.ndarray:
    """g_c of an affine term (c = P ĉ_r − B g_c): the interface adds it (0 without c)."""
    return np.ravel(reduction.g_c)


def constraint_polytope(game: Game, reduction, R_tilde: np.ndarray, x_hat_points,
                        u_prime_points) -> tuple[np.ndarray, np.ndarray]:
    """Intersection (4.20) of the polytopes (4.19) over all (x̂, û) ∈ X̂ × Û′.

    All polytopes share A_u, so the intersection is ``A_u ū ≤ b̃`` with
    b̃ = min over pairs of b_u − A_u(Qx̂ + R̃û + Gφ(FPx̂)); the minimum over the
    product set separates into a max over x̂ plus a max over û (exact).
    """
    A_u, b_u = box_halfspaces(game.U)
    part_x, part_u = interface_offsets(game, reduction, R_tilde, x_hat_points, u_prime_points)
    worst = np.max(part_x @ A_u.T, axis=0) + np.max(part_u @ A_u.T, axis=0)
    return A_u, b_u - worst


def remove_redundant(A: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Drop rows of ``A z ≤ b`` implied by the others (one LP per row, HiGHS)."""
    from scipy.optimize import linprog     # here, not at the top: `import repro` without it is 0.2-0.5 s shorter

    A = np.asarray(A, float)
    b = np.asarray(b, float)
    # exact duplicates (after normalisation) first: keep the tightest
    keep = list(range(A.shape[0]))
    out = []
    for i in keep:
        dup = False
        for j in out:
            na, nb = np.linalg.norm(A[i]), np.linalg.norm(A[j])
            if na > 0 and nb > 0 and np.allclose(A[i] / na, A[j] / nb, atol=1e-12):
                if b[i] / na < b[j] / nb:
                    out[out.index(j)] = i
                dup = True
                break
        if not dup:
            out.append(i)
    A, b = A[out], b[out]
    kept = list(range(A.shape[0]))
    for i in range(A.shape[0]):
        others = [j for j in kept if j != i]
        if not others:
            continue
        A_ub = np.vstack([A[others], A[i:i + 1]])
        b_ub = np.concatenate([b[others], [b[i] + 1.0]])
        res = linprog(-A[i], A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * A.shape[1], method="highs")
        if res.status == 2:  # infeasible: the whole polytope is empty; keep everything
            return A, b
        if res.status == 0 and -res.fun <= b[i] + tol:
            kept.remove(i)
    return A[kept], b[kept]


def input_constraint_alphas(game: Game, reduction, R_tilde: np.ndarray, x_hat_points,
                            u_prime_points) -> np.ndarray:
    """Rows α_i = Ã_i / b̃_i of (4.21) after removing redundant rows.

    Raises
    ------
    RelationError
        When some b̃_i ≤ 0: no interface gain keeps ν in U even at x = Px̂.
    """
    A, b = constraint_polytope(game, reduction, R_tilde, x_hat_points, u_prime_points)
    if np.any(b <= 0):
        bad = np.flatnonzero(b <= 0).tolist()
        raise RelationError(
            f"the input constraint set (4.20) is infeasible: b̃ has entries ≤ 0 at rows {bad} "
            f"(b̃ = {np.round(b, 6).tolist()}); Qx̂ + R̃û + Gφ(FPx̂) leaves U for some (x̂, û)",
            key="abstraction.u_prime", fix="shrink Û′ or the region of interest, or enlarge U")
    A, b = remove_redundant(A, b)
    return A / b[:, None]


def input_feasible_epsilon(alphas: np.ndarray, M: np.ndarray, K: np.ndarray, L: np.ndarray | None,
                           b_values: Sequence[float]) -> float:
    """Largest ε with α_i (K+bL) M⁻¹ (K+bL)ᵀ α_iᵀ ≤ 1/ε² for all rows and slopes (Thm 4.5)."""
    Minv = np.linalg.inv(M)
    worst = 0.0
    Lm = np.zeros_like(K) if L is None else L
    for b in b_values:
        V = alphas @ (K + b * Lm)
        worst = max(worst, float(np.max(np.einsum("ij,jk,ik->i", V, Minv, V), initial=0.0)))
    return float("inf") if worst <= 0 else 1.0 / np.sqrt(worst)
