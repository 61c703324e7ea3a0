"""Model-order reduction of Section 4.1 (eqs. (4.6)-(4.8), Remarks 4.1 and 4.3).

Given an abstraction matrix ``P`` (s × ŝ) with ``x = P x̂``, the reduced game
``D̂_r = (Â_r, B̂_r, Ĉ_r, D̂_r, Ê_r, F̂_r, R̂_r, φ)`` and the matrices G, Q, S
satisfy

    Ĉ_r = C P,          F̂_r = F P,
    E   = P Ê_r − B G,  A P = P Â_r − B Q,  D = P D̂_r − B S,  c = P ĉ_r − B g_c.

The last three are linear in the unknowns and solved by least squares in
``[P, −B]`` (or in ``−B`` alone when the reduced matrix is given); a non-zero
residual means an image condition of Remark 4.1 fails and is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from repro.base.immutable import deep_frozen
from repro.core.models import Box, Game, fixed_matmul, frozen
from repro.errors import ConfigError, DimensionError, RelationError

#: Relative residual above which an equation of (4.6)-(4.8) counts as unsolvable.
IMAGE_TOL = 1e-9

#: Significant bits the solved reduced matrices are rounded to: LAPACK's last bits differ between
#: CPUs (FMA, kernels), and the reduced game is what the abstraction is built on, so it must be
#: the same on every machine.  The rounding (≤ 2⁻⁴⁰ relative) is charged, with the rest of each
#: equation's residual, by the verifier's γ5.
SOLVE_BITS = 40


def machine_independent(X: np.ndarray, bits: int = SOLVE_BITS) -> np.ndarray:
    """Round a solved matrix to ``bits`` significant bits (exact zeros stay zero)."""
    X = np.asarray(X, float)
    m, e = np.frexp(X)
    return np.ldexp(np.round(np.ldexp(m, bits)), e - bits)


@dataclass(frozen=True)
class Reduction:
    """A reduced-order game and the matrices linking it to the original one.

    Parameters
    ----------
    P
        Abstraction matrix, shape (s, ŝ).
    game_r
        The reduced game ``D̂_r`` (its ``B`` is B̂_r, its ``R`` is R̂_r, ...).
    G, Q, S
        Solutions of (4.6), (4.7), (4.8); shapes (m, 1), (m, ŝ), (m, p̂).
    residuals
        Max-abs residuals of (4.4)-(4.8), keyed ``"C"``, ``"F"``, ``"E"``, ``"A"``, ``"D"``, ``"c"``.
    g_c
        The input offset of an affine term, c = P ĉ_r − B g_c (shape (m,)); the interface adds it,
        so the error dynamics of Theorem 4.3 do not see c.  None: 0.
    """

    P: np.ndarray
    game_r: Game
    G: np.ndarray
    Q: np.ndarray
    S: np.ndarray
    residuals: dict
    g_c: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.g_c is None:            # no affine term: the interface adds nothing
            object.__setattr__(self, "g_c", np.zeros(np.shape(self.G)[0]))
        for name in ("P", "G", "Q", "S", "g_c"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, frozen(value))
        object.__setattr__(self, "residuals", deep_frozen(dict(self.residuals)))

    @property
    def is_identity(self) -> bool:
        """True when P is the identity (no reduction)."""
        return self.P.shape[0] == self.P.shape[1] and bool(np.array_equal(self.P, np.eye(self.P.shape[0])))

    def with_R_r(self, R_r: np.ndarray) -> "Reduction":
        """Return a copy whose reduced game uses the noise matrix ``R_r``."""
        R_r = np.asarray(R_r, float).reshape(self.P.shape[1], -1)
        return replace(self, game_r=replace(self.game_r, R=R_r))


def _as2d(value, rows: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim < 2:
        arr = arr.reshape(rows, -1)
    if arr.shape[0] != rows:
        raise DimensionError(f"{name} has {arr.shape[0]} rows, expected {rows}", key=f"reduction.{name}")
    return arr


def image_residual(X: np.ndarray, basis: np.ndarray) -> float:
    """Relative distance of the columns of ``X`` from ``im basis``.

    Returns ``‖X − Π X‖_max / max(1, ‖X‖_max)`` with Π the orthogonal projector on
    the column space of ``basis``.
    """
    X = np.atleast_2d(X)
    if not np.any(X):
        return 0.0
    Z, *_ = np.linalg.lstsq(basis, X, rcond=None)
    return float(np.max(np.abs(basis @ Z - X)) / max(1.0, np.max(np.abs(X))))


def check_image_conditions(A: np.ndarray, B: np.ndarray, D: np.ndarray, E: np.ndarray,
                           P: np.ndarray, tol: float = IMAGE_TOL, c: np.ndarray | None = None) -> dict[str, float]:
    """Check Remark 4.1: im AP, im D, im E ⊆ im P + im B (and c ∈ im P + im B for affine dynamics).

    Returns
    -------
    dict
        Relative residual of each inclusion (keys ``"im AP"``, ``"im D"``, ``"im E"``, and ``"im c"``
        for an affine term).

    Raises
    ------
    RelationError
        Naming the first inclusion that fails.
    """
    PB = np.hstack([P, B])
    res = {"im AP": image_residual(A @ P, PB), "im D": image_residual(D, PB),
           "im E": image_residual(E, PB)}
    if c is not None:
        res["im c"] = image_residual(np.reshape(c, (-1, 1)), PB)
    for name, r in res.items():
        if r > tol:
            raise RelationError(
                f"image condition {name} ⊆ im P + im B of Remark 4.1 fails (relative residual {r:.3e}); "
                "no reduced game exists for this P", key="reduction.P",
                fix="choose P whose columns together with those of B span the missing directions")
    return res


def _solve_pair(P: np.ndarray, B: np.ndarray, rhs: np.ndarray, given: np.ndarray | None,
                name: str, red_name: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Solve ``rhs = P X_r − B Y`` for (X_r, Y); only Y when X_r is given."""
    s_hat = P.shape[1]
    if given is not None:
        target = P @ given - rhs           # = B Y
        Y = machine_independent(np.linalg.lstsq(B, target, rcond=None)[0])
        X_r = given
    else:
        Z = machine_independent(np.linalg.lstsq(np.hstack([P, -B]), rhs, rcond=None)[0])
        X_r, Y = Z[:s_hat], Z[s_hat:]
    resid = float(np.max(np.abs(P @ X_r - B @ Y - rhs), initial=0.0))
    scale = max(1.0, float(np.max(np.abs(rhs), initial=0.0)))
    if resid / scale > IMAGE_TOL:
        raise RelationError(
            f"equation {name} = P·{red_name} − B·(…) has no solution with the given {red_name} "
            f"(residual {resid:.3e}): P·{red_name} − {name} is not in im B",
            key=f"reduction.{red_name}",
            fix=f"leave {red_name} unset so that it is computed, or choose it so that "
                f"P·{red_name} − {name} lies in the image of B")
    return X_r, Y, resid


def reduced_noise(P: np.ndarray, M: np.ndarray, R: np.ndarray) -> np.ndarray:
    """R̂_r = (PᵀMP)⁻¹PᵀMR of eq. (4.17), the M-orthogonal projection of R on im P."""
    P = np.asarray(P, float)
    M = np.asarray(M, float)
    return machine_independent(np.linalg.solve(P.T @ M @ P, P.T @ M @ np.asarray(R, float)))


def default_R_tilde(B: np.ndarray, P: np.ndarray, B_r: np.ndarray) -> np.ndarray:
    """R̃ = (BᵀB)⁻¹BᵀPB̂_r of Remark 4.3 (least-squares fit of PB̂_r by B R̃)."""
    B = np.asarray(B, float)
    return machine_independent(np.linalg.lstsq(B, np.asarray(P, float) @ np.asarray(B_r, float), rcond=None)[0])


def reduce_game(game: Game, P, *, A_r=None, B_r=None, E_r=None, D_r=None, R_r=None, c_r=None,
                U_r: Box | None = None, W_r: Box | None = None, name: str | None = None) -> Reduction:
    """Build the reduced-order game of Section 4.1 for the abstraction matrix ``P``.

    Parameters
    ----------
    game
        The original game.
    P
        Abstraction matrix (s, ŝ); None means the identity.
    A_r, B_r, E_r, D_r
        Reduced matrices to impose; unset ones are computed (least squares in
        ``[P, −B]``). B̂_r defaults to ``B`` when P = I and to ``I_ŝ`` otherwise.
    R_r
        Reduced noise matrix; defaults to (PᵀP)⁻¹PᵀR (eq. (4.17) with M = I).
        Replace it with :func:`reduced_noise` once M is known.
    c_r
        Reduced affine term; unset, it is solved with g_c from c = P ĉ_r − B g_c (c when P = I).
    U_r, W_r
        Input boxes of the reduced game; default to U and W when the dimensions agree.

    Returns
    -------
    Reduction

    Raises
    ------
    RelationError
        When an image condition of Remark 4.1 fails or a given reduced matrix is incompatible.
    """
    s = game.s
    if P is None:
        P = np.eye(s)
    P = _as2d(P, s, "P")
    s_hat = P.shape[1]
    if np.linalg.matrix_rank(P) < s_hat:
        raise RelationError(f"P of shape {P.shape} does not have full column rank", key="reduction.P",
                            fix="use linearly independent columns")
    identity = s_hat == s and np.array_equal(P, np.eye(s))
    if identity:
        A_r = game.A if A_r is None else A_r
        E_r = game.E if E_r is None else E_r
        D_r = game.D if D_r is None else D_r
        c_r = game.c if c_r is None else c_r
    res_img = check_image_conditions(game.A, game.B, game.D, game.E, P,
                                     c=game.c if game.is_affine else None)
    A_r = None if A_r is None else _as2d(A_r, s_hat, "A_r")
    E_r = None if E_r is None else _as2d(E_r, s_hat, "E_r")
    D_r = None if D_r is None else _as2d(D_r, s_hat, "D_r")
    A_r, Q, rA = _solve_pair(P, game.B, game.A @ P, A_r, "A·P", "A_r")
    E_r, G, rE = _solve_pair(P, game.B, game.E, E_r, "E", "E_r")
    D_r, S, rD = _solve_pair(P, game.B, game.D, D_r, "D", "D_r")
    c_given = None if c_r is None else _as2d(np.ravel(c_r), s_hat, "c_r")
    c_r, g_c, rc = _solve_pair(P, game.B, game.c.reshape(-1, 1), c_given, "c", "c_r")
    if B_r is None:
        B_r = game.B if identity else np.eye(s_hat)
    B_r = _as2d(B_r, s_hat, "B_r")
    if R_r is None:
        R_r = game.R if identity else reduced_noise(P, np.eye(s), game.R)
    R_r = _as2d(R_r, s_hat, "R_r")
    C_r = fixed_matmul(game.C, P)           # used as they are (labels, φ's argument): the same everywhere
    F_r = fixed_matmul(game.F, P)
    if U_r is None:
        if B_r.shape[1] != game.m:
            raise ConfigError(f"the reduced game has {B_r.shape[1]} inputs but U has dimension {game.m}",
                              key="reduction.U_r", fix="give the reduced input box U_r")
        U_r = game.U
    if W_r is None:
        if D_r.shape[1] != game.p:
            raise ConfigError("the reduced adversary dimension differs from W", key="reduction.W_r",
                              fix="give the reduced adversary box W_r")
        W_r = game.W
    game_r = Game(A=A_r, B=B_r, C=C_r, D=D_r, E=E_r, F=F_r, R=R_r, U=U_r, W=W_r,
                  nonlinearity=game.nonlinearity, slope_bounds=game.slope_bounds,
                  name=name or f"{game.name}_reduced", c=np.ravel(c_r))
    residuals = {"C": float(np.max(np.abs(game_r.C - game.C @ P))),
                 "F": float(np.max(np.abs(game_r.F - game.F @ P))),
                 "E": rE, "A": rA, "D": rD, "c": rc, **res_img}
    return Reduction(P=P, game_r=game_r, G=G, Q=Q, S=S, residuals=residuals, g_c=np.ravel(g_c))


def identity_reduction(game: Game) -> Reduction:
    """The trivial reduction P = I: Â_r = A, B̂_r = B, R̂_r = R and G = Q = S = 0."""
    return reduce_game(game, np.eye(game.s))
