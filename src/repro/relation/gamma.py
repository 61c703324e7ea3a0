"""γ0…γ4 of Definition 4.2, exactly (closed forms and maxima over finite sets / box vertices),
and the slopes of the nonlinearity they range over."""

from __future__ import annotations

import itertools

import numpy as np

from repro.core.models import Game
from repro.errors import DimensionError
from repro.relation.linalg import _msqrt, _points, _tilde_matrix
from repro.relation.noise import chi2_radius


def slope_values(game: Game) -> list[float]:
    """The slopes b ∈ {b_lo, b_hi, 0} of Definition 4.2 (just [0] for a linear game)."""
    b_lo, b_hi = game.slope_bounds
    if not is_nonlinear(game):
        return [0.0]
    return sorted({float(b_lo), float(b_hi), 0.0})


def is_nonlinear(game: Game) -> bool:
    """True when the term E φ(F x) is present and φ has a non-zero slope (:attr:`Game.is_nonlinear`)."""
    return game.is_nonlinear


def closed_loop(game: Game, K: np.ndarray, L: np.ndarray | None, b: float) -> np.ndarray:
    """A_b = A + BK + b(BL + EF)."""
    Lm = np.zeros_like(K) if L is None else L
    return game.A + game.B @ K + b * (game.B @ Lm + game.E @ game.F)


def cell_vertices(eta) -> np.ndarray:
    """Vertices of the cell box Δ = [−η/2, η/2] (one row per vertex)."""
    eta = np.atleast_1d(np.asarray(eta, float))
    return np.array(list(itertools.product(*[(-e / 2, e / 2) for e in eta])), float)


def gamma_terms(game: Game, reduction, M: np.ndarray, *, R_tilde: np.ndarray, eta,
                u_prime_points, w_hat_points, M_tilde, eps_tilde: float, delta: float,
                chi2_reading: str = "sqrt", R_r: np.ndarray | None = None) -> dict[str, float]:
    """γ0…γ4 of Definition 4.2 and their sum γ̃.

    Parameters
    ----------
    game, reduction
        Original game and :class:`~repro.core.reduction.Reduction` (P, B̂_r, S, R̂_r).
    M
        Weight matrix of the relation.
    R_tilde
        Interface input map R̃ (m, m̂).
    eta
        Cell sizes per reduced axis (Δ = [−η/2, η/2]).
    u_prime_points, w_hat_points
        Arrays (n, m̂) of Û′ and (n, p̂) of Ŵ.
    M_tilde, eps_tilde
        The relation R_w of (4.10).
    delta, chi2_reading
        δ and the chi-square reading (see :func:`chi2_radius`).
    R_r
        R̂_r to use; default the reduction's.

    Returns
    -------
    dict
        ``gamma0`` … ``gamma4`` and ``total``.  γ2 is ∞ when δ = 0 and R ≠ PR̂_r.
    """
    P, Br = reduction.P, reduction.game_r.B
    R_r = reduction.game_r.R if R_r is None else np.asarray(R_r, float)
    Mh = _msqrt(M)
    Mt = _tilde_matrix(M_tilde, game.p)
    g0 = float(eps_tilde) * float(np.linalg.norm(Mh @ game.D @ np.linalg.inv(_msqrt(Mt)), 2))
    U1 = _points(u_prime_points, Br.shape[1], "u_prime_points")
    g1 = float(np.max(np.linalg.norm(U1 @ (game.B @ R_tilde - P @ Br).T @ Mh, axis=1), initial=0.0))
    Rres = game.R - P @ R_r
    spec = float(np.linalg.norm(Mh @ Rres, 2))
    c = chi2_radius(delta, game.d, chi2_reading)
    if np.isinf(c):
        g2 = 0.0 if not np.any(Rres) else float("inf")
    else:
        g2 = c * spec
    V = cell_vertices(eta)
    if V.shape[1] != P.shape[1]:
        raise DimensionError(f"eta has {V.shape[1]} entries, the reduced state has {P.shape[1]}",
                             key="abstraction.eta")
    g3 = float(np.max(np.linalg.norm(V @ P.T @ Mh, axis=1)))
    W1 = _points(w_hat_points, reduction.S.shape[1], "w_hat_points")
    g4 = float(np.max(np.linalg.norm(W1 @ (game.B @ reduction.S).T @ Mh, axis=1), initial=0.0))
    out = {"gamma0": g0, "gamma1": g1, "gamma2": g2, "gamma3": g3, "gamma4": g4}
    out["total"] = float(sum(out.values()))
    return out
