"""The (ε,δ)-approximate probabilistic relation of Section 4 (eq. (4.9)).

    R = {(x, x̂) : (x − P x̂)ᵀ M (x − P x̂) ≤ ε²}

A :class:`Relation` carries everything the synthesis and the controller need:
M, the interface gains K and L, ε, δ, κ, R̃ and the restricted input set Û′.

This module also establishes and checks relations:

* :func:`gamma_terms` — γ0…γ4 of Definition 4.2, exactly (closed forms and
  maxima over finite sets / box vertices);
* :func:`input_constraint_alphas` — the polytope (4.19)-(4.21) of Theorem 4.5;
* :class:`RelationSDP` — the log-det SDP of Corollary 4.6 (cvxpy, Clarabel or SCS);
* :func:`find_relation` — Algorithm 1 with a κ grid and a bisection on ε,
  returning a strictly valid, verified relation;
* :func:`verify_relation` — an independent numerical check of Theorems 4.3 and 4.5;
* :func:`check_stabilisable` — Corollary 4.4 (PBH test);
* :func:`relation_from_config` — published relations.

Why the search is a bisection on ε for each κ
---------------------------------------------
For fixed κ the LMIs M ⪰ CᵀC (written C M̄ Cᵀ ⪯ I) and the three contraction
LMIs do not involve ε; only the input-constraint LMIs α_i(K̄+bL̄)M̄⁻¹(…)ᵀ ≤ 1/ε²
do.  They never make the SDP infeasible on their own: the contraction LMIs are
homogeneous in (M̄, K̄, L̄), C M̄ Cᵀ ⪯ I survives scaling M̄ down, and scaling
(M̄, K̄, L̄) by t < 1 multiplies the left side of the input LMI by t.  Hence SDP
feasibility is the same for every ε (it is decided by κ alone, cf.
Corollary 4.4), while the *optimal* M̄ of the log-det objective moves with ε
(the input LMIs shrink the feasible set as ε grows).  The test of (4.22),
γ̃(M_ε) ≤ ε(1 − √κ), therefore compares an increasing right side with a left
side that is constant while the input LMIs are inactive and grows once they
bind: it switches from false to true at most once in practice, which is what
the bisection uses.  The bisection is a heuristic for the *search*; every
relation it returns is certified by :func:`certify` and :func:`verify_relation`.

Every SDP solution is turned into the smallest ε it supports: γ̃ and the
largest input-feasible ε both scale with ‖M‖^{1/2}, so M is scaled down until
M ⪰ CᵀC is tight, κ is replaced by the smallest κ satisfying the contraction
conditions, and ε = γ̃/(1 − √κ) (times 1 + 1e-8); the relation is valid when
this ε does not exceed the input-feasible bound.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linprog
from scipy.stats import chi2

from .errors import ConfigError, DimensionError, RelationError
from .models import Box, Game

#: Relative safety factor used to make returned relations strictly valid.
SAFETY = 1e-8
#: Closed vocabulary of SDP outcomes.
SDP_STATUSES = ("optimal", "inaccurate", "infeasible", "unbounded", "error")
#: Readings of the chi-square radius of γ2.
CHI2_READINGS = ("sqrt", "literal")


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


# ---------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------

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


def slope_values(game: Game) -> list[float]:
    """The slopes b ∈ {b_lo, b_hi, 0} of Definition 4.2 (just [0] for a linear game)."""
    b_lo, b_hi = game.slope_bounds
    if not is_nonlinear(game):
        return [0.0]
    return sorted({float(b_lo), float(b_hi), 0.0})


def is_nonlinear(game: Game) -> bool:
    """True when the term E φ(F x) is present and φ has a non-zero slope."""
    return bool(np.any(game.E @ game.F != 0)) and tuple(game.slope_bounds) != (0.0, 0.0)


def closed_loop(game: Game, K: np.ndarray, L: np.ndarray | None, b: float) -> np.ndarray:
    """A_b = A + BK + b(BL + EF)."""
    Lm = np.zeros_like(K) if L is None else L
    return game.A + game.B @ K + b * (game.B @ Lm + game.E @ game.F)


def chi2_radius(delta: float, d: int, reading: str = "sqrt") -> float:
    """Radius c of the noise ball in γ2.

    ``"sqrt"``: c = √χ⁻¹_d(1−δ), so that P{‖ς‖ ≤ c} = 1−δ (correct);
    ``"literal"``: c = χ⁻¹_d(1−δ) as printed in (4.14).  It exists to reproduce the
    paper's ε = 0.1509 for the running example; it is conservative only while
    χ⁻¹_d(1−δ) ≥ √χ⁻¹_d(1−δ), i.e. χ⁻¹_d(1−δ) ≥ 1 (δ ≤ 0.317 for d = 1, δ ≤ 0.607 for
    d = 2), and is refused beyond.  δ = 0 gives ∞.
    """
    if reading not in CHI2_READINGS:
        raise ConfigError(f"unknown chi-square reading {reading!r}", key="relation.chi2_radius",
                          fix=f"use one of {CHI2_READINGS}")
    if not 0.0 <= delta < 1.0:
        raise ConfigError(f"δ = {delta} is not in [0, 1)", key="relation.delta")
    if delta == 0.0:
        return float("inf")
    q = float(chi2.ppf(1.0 - delta, d))
    if reading == "literal" and q < 1.0:
        raise ConfigError(
            f"the literal chi-square reading c = χ⁻¹_{d}(1−δ) = {q:.4g} is below the correct radius "
            f"√χ⁻¹_{d}(1−δ) = {np.sqrt(q):.4g} for δ = {delta}: it would under-state γ2",
            key="relation.chi2_radius", fix="use relation.chi2_radius=sqrt (the correct radius)")
    return float(np.sqrt(q)) if reading == "sqrt" else q


def cell_vertices(eta) -> np.ndarray:
    """Vertices of the cell box Δ = [−η/2, η/2] (one row per vertex)."""
    eta = np.atleast_1d(np.asarray(eta, float))
    return np.array(list(itertools.product(*[(-e / 2, e / 2) for e in eta])), float)


_chi2_radius = chi2_radius  # the verifier's argument `chi2_radius` shadows the function


def covering_radius(W: Box, w_hat: np.ndarray, M_tilde=1.0) -> float:
    """max over w ∈ W of ‖w − Π_w(w)‖_M̃, with Π_w the Euclidean nearest point of Ŵ.

    This is the smallest ε̃ for which (w, Π_w(w)) ∈ R_w holds for every w ∈ W
    (Definition 4.1, eq. (4.10)).  Ŵ must be a product grid (what
    :func:`repro.abstraction.input_points` makes) or a single point.  Then the
    nearest point is the nearest centre per axis, W splits into boxes on which
    Π_w is constant (cut at W's corners and the midpoints between centres), and
    the convex norm attains its maximum over each box at a vertex.

    Returns 0 when W is a single point of Ŵ or when Ŵ = W.
    """
    w_hat = np.atleast_2d(np.asarray(w_hat, float))
    p = W.dim
    if w_hat.shape[1] != p:
        raise DimensionError(f"Ŵ has dimension {w_hat.shape[1]}, W has {p}", key="abstraction.w")
    Mt = _tilde_matrix(M_tilde, p)
    axes = [np.unique(w_hat[:, k]) for k in range(p)]
    if int(np.prod([a.size for a in axes])) != w_hat.shape[0]:
        raise RelationError("Ŵ is not a product grid, so the covering radius of R_w is not computed",
                            key="abstraction.w", fix="give Ŵ as a uniform grid of a box")
    cuts, nearest = [], []
    for k, c in enumerate(axes):
        lo, hi = W.lo[k], W.hi[k]
        mids = 0.5 * (c[1:] + c[:-1])
        pts = np.unique(np.concatenate([[lo, hi], mids[(mids > lo) & (mids < hi)]]))
        if pts.size == 1:                     # a degenerate axis of W
            cuts.append([(pts[0], pts[0])])
        else:
            cuts.append(list(zip(pts[:-1], pts[1:])))
        nearest.append(c)
    worst = 0.0
    for box in itertools.product(*cuts):
        mid = np.array([0.5 * (a + b) for a, b in box])
        centre = np.array([nearest[k][np.argmin(np.abs(nearest[k] - mid[k]))] for k in range(p)])
        for v in itertools.product(*box):
            e = np.asarray(v, float) - centre
            worst = max(worst, float(np.sqrt(max(0.0, e @ Mt @ e))))
    return worst


def effective_eps_tilde(eps_tilde: float | None, W: Box, w_hat: np.ndarray, M_tilde=1.0) -> float:
    """ε̃ of the run: the given value, or the covering radius of Ŵ when ``None``."""
    if eps_tilde is None:
        return covering_radius(W, w_hat, M_tilde)
    value = float(eps_tilde)
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"eps_tilde = {eps_tilde} is not a non-negative number", key="relation.eps_tilde",
                          fix="give ε̃ ≥ 0, or null for the covering radius of Ŵ")
    return value


# ---------------------------------------------------------------------------
# γ terms (Definition 4.2)
# ---------------------------------------------------------------------------

def gamma_terms(game: Game, reduction, M: np.ndarray, *, R_tilde: np.ndarray, eta,
                u_prime_points, w_hat_points, M_tilde, eps_tilde: float, delta: float,
                chi2_reading: str = "sqrt", R_r: np.ndarray | None = None) -> dict[str, float]:
    """γ0…γ4 of Definition 4.2 and their sum γ̃.

    Parameters
    ----------
    game, reduction
        Original game and :class:`~repro.reduction.Reduction` (P, B̂_r, S, R̂_r).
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


# ---------------------------------------------------------------------------
# input constraints (Theorem 4.5)
# ---------------------------------------------------------------------------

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
    g_c = getattr(reduction, "g_c", None)
    return np.zeros(m) if g_c is None else np.ravel(g_c)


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
            key="relation.u_prime", fix="shrink Û′ or the region of interest, or enlarge U")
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


# ---------------------------------------------------------------------------
# Corollary 4.4
# ---------------------------------------------------------------------------

def is_stabilisable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: rank[A − λI, B] = s for every eigenvalue λ of A with |λ| ≥ 1."""
    s = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-12:
            sv = np.linalg.svd(np.hstack([A - lam * np.eye(s), B]), compute_uv=False)
            if sv[s - 1] <= tol * max(1.0, sv[0]):
                return False
    return True


def check_stabilisable(game: Game) -> None:
    """Corollary 4.4: (A + b′EF, B) stabilisable for b′ ∈ {b_lo, b_hi, 0}.

    Raises
    ------
    RelationError
        Naming the slope b′ for which the PBH test fails.
    """
    b_lo, b_hi = game.slope_bounds
    for b in sorted({float(b_lo), float(b_hi), 0.0}):
        if not is_stabilisable(game.A + b * game.E @ game.F, game.B):
            raise RelationError(
                f"(A + b′EF, B) is not stabilisable for b′ = {b:g} (PBH test): by Corollary 4.4 no "
                "M, K, L, ε satisfy (4.11)-(4.12)", key="model.B",
                fix="add actuation on the uncontrollable unstable modes or change the model")


# ---------------------------------------------------------------------------
# the SDP of Corollary 4.6
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SDPResult:
    """Outcome of one SDP solve: status in :data:`SDP_STATUSES` and (M, K, L) when solved."""

    status: str
    kappa: float
    epsilon: float
    M: np.ndarray | None = None
    K: np.ndarray | None = None
    L: np.ndarray | None = None
    solve_time: float = 0.0


class RelationSDP:
    """The SDP of Corollary 4.6, compiled once with κ and 1/ε² as cvxpy parameters.

    Parameters
    ----------
    game
        The original game (A, B, C, E, F and slope bounds).
    alphas
        Rows α_i of (4.21), shape (r, m).
    solver
        ``"CLARABEL"`` (default) or ``"SCS"``.
    """

    def __init__(self, game: Game, alphas: np.ndarray, solver: str = "CLARABEL"):
        import cvxpy as cp
        self.cp = cp
        solver = str(solver).upper()
        if solver not in ("CLARABEL", "SCS"):
            raise ConfigError(f"unknown SDP solver {solver!r}", key="relation.solver",
                              fix="use CLARABEL or SCS")
        self.solver = solver
        self.game = game
        self.b_values = slope_values(game)
        self.nonlinear = is_nonlinear(game)
        s, m = game.s, game.m
        A, B, C, E, F = game.A, game.B, game.C, game.E, game.F
        Mb = cp.Variable((s, s), symmetric=True, name="Mbar")
        Kb = cp.Variable((m, s), name="Kbar")
        Lb = cp.Variable((m, s), name="Lbar") if self.nonlinear else None
        kappa = cp.Parameter(nonneg=True, name="kappa")
        inv_eps2 = cp.Parameter(nonneg=True, name="inv_eps2")
        q = C.shape[0]

        def psd(X):
            return 0.5 * (X + X.T) >> 0

        cons = [psd(cp.bmat([[Mb, Mb @ C.T], [C @ Mb, np.eye(q)]]))]
        for b in self.b_values:
            Gb = Kb + b * Lb if Lb is not None else Kb
            Ab = (A + b * E @ F) @ Mb + B @ Gb
            cons.append(psd(cp.bmat([[Mb, Ab], [Ab.T, kappa * Mb]])))
            for a in np.atleast_2d(alphas):
                row = a.reshape(1, -1) @ Gb
                cons.append(psd(cp.bmat([[cp.reshape(inv_eps2, (1, 1), order="C"), row], [row.T, Mb]])))
        self.problem = cp.Problem(cp.Maximize(cp.log_det(Mb)), cons)
        self.vars = (Mb, Kb, Lb)
        self.params = (kappa, inv_eps2)
        self.n_solved = 0
        self.time_solving = 0.0

    def strictly_infeasible(self, kappa: float, tol: float = 1e-7) -> bool:
        """True when no M̄ ≻ 0 satisfies the contraction LMIs for this κ.

        The log-det SDP is never infeasible in the closed sense (M̄ = 0 is
        feasible); its solvers fail instead when only singular M̄ remain.  This
        auxiliary SDP maximises t with M̄ ⪰ tI, tr M̄ = 1 (the contraction LMIs
        are homogeneous; M ⪰ CᵀC and the input LMIs then hold after scaling).
        """
        cp = self.cp
        g = self.game
        s, m = g.s, g.m
        Mb = cp.Variable((s, s), symmetric=True)
        Kb = cp.Variable((m, s))
        Lb = cp.Variable((m, s)) if self.nonlinear else None
        t = cp.Variable()
        cons = [cp.trace(Mb) == 1, Mb - t * np.eye(s) >> 0]
        for b in self.b_values:
            Gb = Kb + b * Lb if Lb is not None else Kb
            Ab = (g.A + b * g.E @ g.F) @ Mb + g.B @ Gb
            X = cp.bmat([[Mb, Ab], [Ab.T, float(kappa) * Mb]])
            cons.append(0.5 * (X + X.T) >> 0)
        prob = cp.Problem(cp.Maximize(t), cons)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=cp.CLARABEL)
        except Exception:
            return False
        return prob.status in ("optimal", "optimal_inaccurate") and float(t.value) <= tol

    def _solve_raw(self) -> None:
        cp = self.cp
        if self.solver == "SCS":
            self.problem.solve(solver=cp.SCS, eps=1e-7, max_iters=20000)
        else:
            self.problem.solve(solver=cp.CLARABEL)

    def solve(self, kappa: float, epsilon: float) -> SDPResult:
        """Solve for fixed (κ, ε); returns M = M̄⁻¹, K = K̄M, L = L̄M when solved."""
        self.params[0].value = float(kappa)
        self.params[1].value = 1.0 / float(epsilon) ** 2
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._solve_raw()
            raw = self.problem.status
        except Exception:  # solver failure is an outcome, not a crash
            raw = "error"
        dt = time.perf_counter() - t0
        self.n_solved += 1
        self.time_solving += dt
        status = {"optimal": "optimal", "optimal_inaccurate": "inaccurate",
                  "infeasible": "infeasible", "infeasible_inaccurate": "infeasible",
                  "unbounded": "unbounded", "unbounded_inaccurate": "unbounded"}.get(raw, "error")
        if status in ("error", "unbounded") and self.strictly_infeasible(kappa):
            status = "infeasible"
        if status not in ("optimal", "inaccurate"):
            return SDPResult(status, kappa, epsilon, solve_time=dt)
        Mb, Kb, Lb = (v.value if v is not None else None for v in self.vars)
        if Mb is None or not np.all(np.isfinite(Mb)) or np.linalg.eigvalsh(_sym(Mb))[0] <= 0:
            return SDPResult("error", kappa, epsilon, solve_time=dt)
        M = _sym(np.linalg.inv(_sym(Mb)))
        K = Kb @ M
        L = Lb @ M if Lb is not None else None
        return SDPResult(status, kappa, epsilon, M, K, L, dt)


# ---------------------------------------------------------------------------
# certification: the smallest ε an (M, K, L) supports
# ---------------------------------------------------------------------------

def contraction_kappas(game: Game, M: np.ndarray, K: np.ndarray, L: np.ndarray | None,
                       b_values: Sequence[float] | None = None) -> dict[float, float]:
    """Smallest κ_b with A_bᵀMA_b ⪯ κ_b M, per slope (generalized eigenvalues)."""
    b_values = slope_values(game) if b_values is None else b_values
    out = {}
    for b in b_values:
        Ab = closed_loop(game, K, L, b)
        out[float(b)] = float(sla.eigh(_sym(Ab.T @ M @ Ab), _sym(M), eigvals_only=True)[-1])
    return out


def certify(game: Game, reduction, M: np.ndarray, K: np.ndarray, L: np.ndarray | None, *,
            alphas: np.ndarray, gamma_kwargs: dict, R_r_rule: str | np.ndarray = "optimal",
            safety: float = SAFETY) -> dict[str, Any] | None:
    """Turn (M, K, L) into the strictly valid relation with the smallest ε it supports.

    Scales M so that M ⪰ CᵀC is tight (times 1 + safety), takes κ from the
    contraction conditions, ε = γ̃/(1 − √κ) · (1 + safety) and κ strictly between.

    Returns
    -------
    dict or None
        ``M, K, L, epsilon, kappa, gamma, R_r, eps_input`` when valid, else None
        (with the reason in ``"reason"`` of a dict having ``valid`` False).
    """
    b_values = slope_values(game)
    if np.linalg.eigvalsh(_sym(M))[0] <= 0:
        return {"valid": False, "reason": "M is not positive definite"}
    kap = contraction_kappas(game, M, K, L, b_values)
    k_act = max(kap.values())
    if not k_act < 1.0:
        return {"valid": False, "reason": f"contraction κ = {k_act:.4g} ≥ 1"}
    CtC = game.C.T @ game.C
    s_C = float(sla.eigh(_sym(CtC), _sym(M), eigvals_only=True)[-1])
    M = _sym(M * s_C * (1.0 + safety))
    R_r = _choose_R_r(reduction, M, game, R_r_rule)
    gam = gamma_terms(game, reduction, M, R_r=R_r, **gamma_kwargs)
    if not np.isfinite(gam["total"]):
        return {"valid": False, "reason": "γ̃ is infinite (δ = 0 with R ≠ PR̂_r)"}
    eps = gam["total"] / (1.0 - np.sqrt(k_act)) * (1.0 + safety) + 1e-15
    eps_in = input_feasible_epsilon(alphas, M, K, L, b_values)
    kappa = ((np.sqrt(k_act) + (1.0 - gam["total"] / eps)) / 2.0) ** 2
    out = {"valid": bool(eps <= eps_in * (1.0 - 1e-12)), "M": M, "K": K, "L": L, "epsilon": float(eps),
           "kappa": float(kappa), "kappa_min": k_act, "gamma": gam, "R_r": R_r, "eps_input": eps_in}
    if not out["valid"]:
        out["reason"] = f"ε = {eps:.6g} needed by γ̃ exceeds the input-feasible {eps_in:.6g}"
    return out


def _choose_R_r(reduction, M: np.ndarray, game: Game, rule) -> np.ndarray:
    from .reduction import reduced_noise
    if isinstance(rule, str):
        if rule == "optimal":
            return game.R.copy() if reduction.is_identity else reduced_noise(reduction.P, M, game.R)
        if rule == "reduction":
            return reduction.game_r.R
        raise ConfigError(f"unknown R_r rule {rule!r}", key="relation.R_r", fix="use 'optimal' or 'reduction'")
    return np.asarray(rule, float).reshape(reduction.P.shape[1], -1)


# ---------------------------------------------------------------------------
# Algorithm 1
# ---------------------------------------------------------------------------

def find_relation(game: Game, reduction, *, eta, u_prime_points, w_hat_points, x_hat_points,
                  M_tilde=1.0, eps_tilde: float | None = None, delta: float, eps_range: Sequence[float],
                  solver: str = "CLARABEL", chi2_radius: str = "sqrt",
                  kappa_grid: Sequence[float] | None = None, n_kappa: int = 20, n_refine: int = 10,
                  eps_tol: float = 1e-3, R_tilde: np.ndarray | None = None,
                  R_r: str | np.ndarray = "optimal", u_prime: Box | None = None,
                  source: str = "sdp", below_range: bool = True,
                  refine_rounds: int = 2) -> Relation:
    """Algorithm 1, improved: smallest ε (to ``eps_tol``) with a verified relation.

    For each κ of a grid (``kappa_grid``, default ``n_kappa`` points uniformly in
    (0, 1) plus 5 geometric ones in [1e-5, 0.02], since fully actuated games
    do best at κ → 0),
    then of a finer grid of ``n_refine`` points around the best κ, the smallest
    passing ε is found by bisection on ``eps_range`` (see the module notes);
    a κ is skipped after one SDP when it cannot beat the best ε so far.
    Every SDP solution is certified with :func:`certify` and the best one is
    checked with :func:`verify_relation` at zero tolerance.

    Parameters
    ----------
    game, reduction
        Original game and its reduction (:mod:`repro.reduction`).
    eta
        Cell sizes per reduced axis.
    u_prime_points, w_hat_points, x_hat_points
        Arrays (n, m̂), (n, p̂), (n, ŝ) of Û′, Ŵ and the cell centres X̂.
    M_tilde, eps_tilde
        The relation R_w (4.10).
    delta, eps_range
        δ and [ε_min, ε_max].
    solver
        ``"CLARABEL"`` or ``"SCS"``.
    chi2_radius
        ``"sqrt"`` (correct) or ``"literal"`` reading of the radius in γ2.
    R_tilde
        Interface input map; default (BᵀB)⁻¹BᵀPB̂_r (Remark 4.3).
    R_r
        ``"optimal"`` (eq. (4.17) with the found M), ``"reduction"`` or an array.
    refine_rounds
        How many times the κ grid is refined around the best κ (each round
        ``n_refine`` points over the two neighbouring intervals).
    below_range
        When ε_min already passes, keep bisecting below it (down to ``eps_tol``):
        a smaller ε is a tighter relation.  False keeps the search inside the range.

    Returns
    -------
    Relation
        Strictly valid; ``verification`` holds the margins, ``search`` the statistics.

    Raises
    ------
    RelationError
        When the game is not stabilisable, the constraint set is infeasible, or
        no κ, ε in range gives a valid relation.
    """
    from .reduction import default_R_tilde
    t0 = time.perf_counter()
    check_stabilisable(game)
    eps_min, eps_max = map(float, eps_range)
    if not 0 < eps_min < eps_max:
        raise ConfigError(f"eps_range {list(eps_range)} is not an interval of positive numbers",
                          key="relation.eps_range")
    Rt = default_R_tilde(game.B, reduction.P, reduction.game_r.B) if R_tilde is None \
        else np.asarray(R_tilde, float).reshape(game.m, -1)
    alphas = input_constraint_alphas(game, reduction, Rt, x_hat_points, u_prime_points)
    eps_tilde = effective_eps_tilde(eps_tilde, game.W, w_hat_points, M_tilde)
    gkw = dict(R_tilde=Rt, eta=eta, u_prime_points=u_prime_points, w_hat_points=w_hat_points,
               M_tilde=M_tilde, eps_tilde=eps_tilde, delta=delta, chi2_reading=chi2_radius)
    # γ2 = ∞ cannot be repaired by any M: refuse early
    probe = gamma_terms(game, reduction, np.eye(game.s), R_r=_choose_R_r(reduction, np.eye(game.s), game, R_r), **gkw)
    if not np.isfinite(probe["gamma2"]):
        raise RelationError("δ = 0 makes γ2 infinite because R ≠ P R̂_r (a reduction with noise outside im P)",
                            key="relation.delta", fix="use δ > 0, or no reduction (P = I)")
    sdp = RelationSDP(game, alphas, solver)
    best: dict[str, Any] | None = None
    log: list[tuple[float, float, str, float | None]] = []

    def evaluate(kappa: float, eps: float) -> bool:
        nonlocal best
        res = sdp.solve(kappa, eps)
        if res.M is None:
            log.append((kappa, eps, res.status, None))
            return False
        cert = certify(game, reduction, res.M, res.K, res.L, alphas=alphas, gamma_kwargs=gkw, R_r_rule=R_r)
        ok = bool(cert["valid"]) and cert["epsilon"] <= eps
        log.append((kappa, eps, res.status, cert.get("epsilon")))
        if cert["valid"] and (best is None or cert["epsilon"] < best["epsilon"]):
            best = dict(cert, sdp_kappa=kappa, sdp_epsilon=eps, sdp_status=res.status)
        return ok

    floor = eps_tol if below_range else eps_min

    def search_kappa(kappa: float) -> None:
        hi = eps_max if best is None else min(eps_max, best["epsilon"] - eps_tol)
        if hi <= floor or not evaluate(kappa, hi):
            return
        lo = eps_min if hi > eps_min else floor
        if evaluate(kappa, lo):
            if not below_range or lo <= floor:
                return
            hi, lo = lo, floor
        while hi - lo > eps_tol:
            mid = 0.5 * (lo + hi)
            if evaluate(kappa, mid):
                hi = mid
            else:
                lo = mid

    grid = np.asarray(kappa_grid, float) if kappa_grid is not None else \
        np.unique(np.concatenate([np.geomspace(1e-5, 0.02, 5), np.linspace(0.0, 1.0, n_kappa + 2)[1:-1]]))
    from tqdm.auto import tqdm

    from .synthesis import progress_enabled
    for k in tqdm(grid, desc="Algorithm 1 (κ grid)", disable=not progress_enabled(), leave=False):
        search_kappa(float(k))
    refined: list[float] = []
    h = float(np.max(np.diff(np.sort(grid)))) if grid.size > 1 else 0.0
    for _ in range(refine_rounds if n_refine > 0 and grid.size > 1 else 0):
        if best is None:
            break
        kb = best["sdp_kappa"]
        new = [float(k) for k in np.linspace(max(kb - h, 1e-6), min(kb + h, 1 - 1e-6), n_refine + 2)[1:-1]]
        for k in new:
            search_kappa(k)
        refined += new
        h = 2 * h / (n_refine + 1)
    if best is None:
        raise RelationError(
            f"Algorithm 1 found no κ ∈ grid and ε ∈ [{eps_min}, {eps_max}] with γ̃ ≤ ε(1 − √κ) "
            f"({sdp.n_solved} SDPs)", key="relation.eps_range",
            fix="widen eps_range, refine the abstraction (smaller η, ε̃) or shrink Û′")
    wall = time.perf_counter() - t0
    rel = Relation(M=best["M"], K=best["K"], L=best["L"], epsilon=best["epsilon"], delta=float(delta),
                   kappa=best["kappa"], R_tilde=Rt, u_prime=u_prime, source=source, R_r=best["R_r"])
    red = reduction if reduction.is_identity else reduction.with_R_r(best["R_r"])
    ver = verify_relation(game, red, rel, eta=eta, u_prime_points=u_prime_points, w_hat_points=w_hat_points,
                          x_hat_points=x_hat_points, M_tilde=M_tilde, eps_tilde=eps_tilde,
                          chi2_radius=chi2_radius)
    if not ver["valid"]:
        raise RelationError(f"the relation found by the SDP fails verification: {ver['failed']}",
                            key="relation.solver", fix="try the other solver or a finer κ grid")
    search = {"n_sdp": sdp.n_solved, "wall_time_s": wall, "sdp_time_s": sdp.time_solving,
              "kappa_grid": grid.tolist(), "kappa_refined": refined, "sdp_kappa": best["sdp_kappa"],
              "sdp_epsilon": best["sdp_epsilon"], "kappa_min": best["kappa_min"],
              "gamma": best["gamma"], "eps_input": best["eps_input"], "solver": sdp.solver,
              "chi2_radius": chi2_radius, "eps_range": [eps_min, eps_max],
              "below_eps_min": bool(best["epsilon"] < eps_min), "log": log}
    return replace(rel, verification=ver, search=search)


# ---------------------------------------------------------------------------
# the independent verifier
# ---------------------------------------------------------------------------

def verify_relation(game: Game, reduction, relation: Relation, *, eta, u_prime_points, w_hat_points,
                    x_hat_points, M_tilde=1.0, eps_tilde: float | None = None,
                    chi2_radius: str = "sqrt") -> dict[str, Any]:
    """Check every condition of Theorems 4.3 and 4.5 and of R_w numerically, at zero tolerance.

    Computed by routes independent of the search: generalized eigenvalues for
    M ⪰ CᵀC, the contractions and γ0, explicit enumeration of every (x̂, û)
    pair, slope b ∈ {b_lo, b_hi, 0} and row of U with the support function
    ε‖M^{-1/2}(K+bL)ᵀa‖ of the ellipsoid for the input constraints (Cd.3), and
    the covering radius of Ŵ in W for R_w (every w ∈ W within ε̃ of Π_w(w)).
    R̂_r is the reduction's (set it with ``Reduction.with_R_r``), R̃ the
    relation's (default (BᵀB)⁻¹BᵀPB̂_r).  κ not given: the smallest κ that
    satisfies the contraction conditions; κ given below that smallest κ by at
    most a factor 1 + 1e-6 (printing precision): the smallest κ, noted in ``notes``.
    ``eps_tilde`` None: the covering radius (the smallest ε̃ for which R_w holds).

    Returns
    -------
    dict
        ``margins`` (name → margin, ≥ 0 means the condition holds), ``valid``,
        ``failed`` (names with negative margin), ``kappa_used``, ``gamma``,
        ``epsilon_min`` (= γ̃/(1 − √κ_min), the smallest ε this M, K, L supports),
        ``eps_tilde`` and ``notes``.
    """
    from .reduction import default_R_tilde
    M = np.asarray(relation.M, float)
    K = np.asarray(relation.K, float).reshape(game.m, game.s)
    L = None if relation.L is None else np.asarray(relation.L, float).reshape(game.m, game.s)
    eps = float(relation.epsilon)
    P = reduction.P
    margins: dict[str, float] = {}
    notes: list[str] = []
    lam_M = np.linalg.eigvalsh(_sym(M))
    margins["M_positive_definite"] = float(lam_M[0])
    margins["M_symmetric"] = 0.0 - float(np.max(np.abs(M - M.T))) + 0.0
    margins["M_succeq_CtC"] = float(np.linalg.eigvalsh(_sym(M) - game.C.T @ game.C)[0])
    delta = float(relation.delta)
    margins["epsilon_positive"] = eps if eps > 0 else -1.0
    margins["delta_in_0_1"] = min(delta, 1.0 - delta) if 0.0 <= delta < 1.0 else -1.0
    out: dict[str, Any] = {"margins": margins, "notes": notes}
    if not lam_M[0] > 0 or margins["delta_in_0_1"] < 0 or not eps > 0:
        failed = [k for k, v in margins.items() if v < 0 or (k == "M_positive_definite" and not v > 0)]
        out.update(valid=False, failed=failed,
                   reason="M is not positive definite, or ε ≤ 0, or δ ∉ [0, 1): the remaining "
                          "conditions are undefined")
        return out
    # R_w (4.10): every w ∈ W within ε̃ of its abstract input Π_w(w)
    W1 = np.asarray(w_hat_points, float).reshape(-1, game.p)
    radius = covering_radius(game.W, W1, M_tilde)
    eps_t = radius if eps_tilde is None else float(eps_tilde)
    margins["R_w_covering"] = eps_t - radius
    # contraction (4.11)
    b_lo, b_hi = game.slope_bounds
    slopes = sorted({float(b_lo), float(b_hi), 0.0}) if L is not None or is_nonlinear(game) else [0.0]
    kap_b = {}
    for b in slopes:
        Ab = game.A + game.B @ K + b * ((game.B @ L if L is not None else 0.0) + game.E @ game.F)
        kap_b[b] = float(np.max(sla.eigh(_sym(Ab.T @ M @ Ab), _sym(M), eigvals_only=True)))
    k_min = max(kap_b.values())
    kappa = k_min if relation.kappa is None else float(relation.kappa)
    if relation.kappa is not None and kappa < k_min <= kappa * (1.0 + 1e-6):
        notes.append(f"κ = {kappa:.9g} is below the smallest admissible κ_min = {k_min:.9g} by a factor "
                     f"{k_min / kappa:.9g} ≤ 1 + 1e-6 (printing precision): κ_min is used")
        kappa = k_min
    for b, kb in kap_b.items():
        margins[f"contraction_b={b:g}"] = kappa - kb
    margins["kappa_nonneg"] = kappa
    # γ terms, by routes different from gamma_terms
    Rt = default_R_tilde(game.B, P, reduction.game_r.B) if relation.R_tilde is None else \
        np.asarray(relation.R_tilde, float).reshape(game.m, -1)
    Mt = _tilde_matrix(M_tilde, game.p)
    g0 = eps_t * np.sqrt(max(0.0, float(sla.eigh(_sym(game.D.T @ M @ game.D), _sym(Mt),
                                                             eigvals_only=True)[-1])))
    U1 = np.asarray(u_prime_points, float).reshape(-1, reduction.game_r.B.shape[1])
    V1 = (game.B @ Rt - P @ reduction.game_r.B) @ U1.T
    g1 = float(np.sqrt(max(0.0, np.max(np.sum(V1 * (M @ V1), axis=0), initial=0.0))))
    Rres = game.R - P @ reduction.game_r.R
    c = _chi2_radius(relation.delta, game.d, chi2_radius)
    if np.isinf(c):
        g2 = 0.0 if np.all(Rres == 0) else float("inf")
    else:
        g2 = float(c * np.sqrt(max(0.0, np.linalg.eigvalsh(_sym(Rres.T @ M @ Rres))[-1])))
    eta = np.atleast_1d(np.asarray(eta, float))
    cell = Box(-eta / 2, eta / 2).vertices() @ P.T
    g3 = float(np.sqrt(np.max(np.einsum("ij,jk,ik->i", cell, M, cell))))
    W1 = np.asarray(w_hat_points, float).reshape(-1, reduction.S.shape[1])
    V4 = (game.B @ reduction.S) @ W1.T
    g4 = float(np.sqrt(max(0.0, np.max(np.sum(V4 * (M @ V4), axis=0), initial=0.0))))
    gam = {"gamma0": g0, "gamma1": g1, "gamma2": g2, "gamma3": g3, "gamma4": g4}
    gt = sum(gam.values())
    gam["total"] = gt
    margins["sqrt_kappa_le_1_minus_gamma_over_eps"] = (1.0 - gt / eps) - np.sqrt(max(kappa, 0.0)) \
        if np.isfinite(gt) else -np.inf
    margins["gamma_le_eps"] = eps - gt if np.isfinite(gt) else -np.inf
    # Theorem 4.5 / (Cd.3): ν(x, x̂, û) ∈ U for all ‖x − Px̂‖_M ≤ ε, by enumeration of pairs
    X = np.asarray(x_hat_points, float).reshape(-1, P.shape[1])
    fx = X @ (game.F @ P).T
    base_x = X @ reduction.Q.T + game.phi(fx) @ reduction.G.T + _offset(reduction, game.m)   # (n_x, m)
    base_u = U1 @ Rt.T                                                    # (n_u, m)
    Minv = np.linalg.inv(M)
    lo, hi = game.U.lo, game.U.hi
    worst = np.inf
    for b in slopes:
        Gb = K + (b * L if L is not None else 0.0)
        spread = eps * np.sqrt(np.clip(np.einsum("ij,jk,ik->i", Gb, Minv, Gb), 0.0, None))  # support per coordinate
        for j in range(game.m):
            centre = base_x[:, j][:, None] + base_u[:, j][None, :]        # every pair (x̂, û)
            worst = min(worst, float(np.min(hi[j] - (centre + spread[j]))),
                        float(np.min((centre - spread[j]) - lo[j])))
    margins["input_constraints"] = worst
    failed = [k for k, v in margins.items() if not v >= 0]
    eps_min = gt / (1.0 - np.sqrt(max(kap_b.values()))) if max(kap_b.values()) < 1 else np.inf
    out.update(valid=not failed, failed=failed, kappa_used=kappa, kappa_min=max(kap_b.values()),
               gamma=gam, epsilon_min=float(eps_min), chi2_radius=chi2_radius, eps_tilde=eps_t,
               w_covering_radius=radius)
    return out


# ---------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------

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
        raise RelationError("M has non-finite entries", key="relation.M")
    if not np.array_equal(M, M.T):
        raise RelationError(f"M is not symmetric (max |M − Mᵀ| = {np.max(np.abs(M - M.T)):.3g})",
                            key="relation.M", fix="give a symmetric positive definite M")


def relation_from_config(cfg: Mapping, game: Game | None = None, m_hat: int | None = None) -> Relation:
    """Build a published relation from a mapping.

    Keys: ``M`` (s×s), ``K`` (m×s), ``L`` (m×s or null), ``epsilon``, ``delta``,
    ``kappa`` (or null), ``R_tilde`` (m×m̂ or null), ``u_prime`` ``{lo, hi}``
    (or null), ``source``; optional ``R_r``.  With ``game`` (and ``m_hat``, the
    reduced input dimension) every shape is checked against the model; nothing is
    reshaped silently.  :func:`check_relation_numbers` refuses impossible numbers.
    """
    def matrix(name: str, rows: int | None, cols: int | None) -> np.ndarray:
        try:
            arr = np.asarray(cfg[name], float)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"relation.{name} is not a numeric matrix: {exc}", key=f"relation.{name}",
                              fix="give it as a nested list of numbers") from None
        arr = arr.reshape(1, 1) if arr.ndim == 0 else (arr.reshape(1, -1) if arr.ndim == 1 and rows == 1
                                                       else arr)
        if arr.ndim != 2 or (rows is not None and arr.shape[0] != rows) or \
                (cols is not None and arr.shape[1] != cols):
            want = f"({rows if rows is not None else '*'}, {cols if cols is not None else '*'})"
            raise DimensionError(f"relation.{name} has shape {arr.shape}, expected {want}",
                                 key=f"relation.{name}", fix="check the relation against the model's dimensions")
        return arr

    for name in ("M", "K", "epsilon"):
        if cfg.get(name) is None:
            raise ConfigError(f"a published relation needs {name}", key=f"relation.{name}",
                              fix="give M, K, epsilon and delta (or use relation=sdp)")
    s = game.s if game is not None else None
    m = game.m if game is not None else None
    M = matrix("M", s, s)
    s = M.shape[0]
    if M.shape != (s, s):
        raise DimensionError(f"relation.M has shape {M.shape}, expected square", key="relation.M")
    K = matrix("K", m, s)
    L = None if cfg.get("L") is None else matrix("L", K.shape[0], s)
    Rt = None if cfg.get("R_tilde") is None else matrix("R_tilde", K.shape[0], m_hat)
    try:
        eps = float(cfg["epsilon"])
        delta = float(cfg.get("delta", 0.0) if cfg.get("delta") is not None else 0.0)
        kappa = None if cfg.get("kappa") is None else float(cfg["kappa"])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"epsilon, delta and kappa must be numbers: {exc}", key="relation") from None
    check_relation_numbers(eps, delta, kappa, M)
    up = cfg.get("u_prime")
    R_r = None if cfg.get("R_r") is None else matrix("R_r", None, None)
    return Relation(M=M, K=K, L=L, epsilon=eps, delta=delta, kappa=kappa,
                    R_tilde=Rt, u_prime=None if up is None else Box.from_config(up, "relation.u_prime"),
                    source=str(cfg.get("source", "config")), R_r=R_r)


#: The repair scan of :func:`repair_relation` (sizes of change t, 100 per decade).
REPAIR_GRID = np.concatenate([[0.0], np.geomspace(1e-8, 1e-1, 701)])
#: Largest repairs, the size of printing precision: M·(1 + t) with t ≤ 1e-2, M + t·I with
#: t ≤ 0.1·max|M_ij|, ε raised by at most 1 %.
REPAIR_MAX_SCALE, REPAIR_MAX_SHIFT, REPAIR_MAX_EPS = 1e-2, 0.1, 1e-2


def repair_relation(relation: Relation, verify, *, grid: np.ndarray = REPAIR_GRID
                    ) -> tuple[Relation, dict[str, Any]]:
    """The smallest change that makes a relation printed to a few digits verify at zero tolerance.

    Candidates, in order of the size of the change t (scanned, not bisected: validity
    is not monotone in t): M·(1 + t) when the printed M is positive definite, M + t·I
    when it is not (t > −λ_min(M)); for each, the printed ε, else the smallest ε the
    candidate supports (``epsilon_min`` of the verifier, times 1 + 1e-9) when that is
    larger.  ε is never lowered.  Only changes of the size of printing precision are
    tried (:data:`REPAIR_MAX_SCALE`, :data:`REPAIR_MAX_SHIFT` relative to max|M_ij|,
    :data:`REPAIR_MAX_EPS`): a relation that needs more is not a rounding of a valid one.

    Parameters
    ----------
    relation
        The printed relation.
    verify
        ``verify(relation) -> dict`` (:func:`verify_relation` with the run's arrays).

    Returns
    -------
    (Relation, dict)
        The repaired (or, if nothing verifies, the printed) relation with its
        ``verification``, and the record ``{printed_valid, printed_failed, printed_margins,
        epsilon_printed, epsilon, M_scale, M_shift, repaired}``.
    """
    M0 = np.asarray(relation.M, float)
    eps0 = float(relation.epsilon)
    printed = verify(relation)
    record: dict[str, Any] = {"printed_valid": bool(printed["valid"]), "printed_failed": list(printed["failed"]),
                              "printed_margins": {k: float(v) for k, v in printed["margins"].items()},
                              "epsilon_printed": eps0, "epsilon": eps0, "M_scale": 1.0, "M_shift": 0.0,
                              "repaired": False}
    if printed["valid"]:
        return replace(relation, verification=printed), record
    lam = float(np.linalg.eigvalsh(_sym(M0))[0])
    shift = not lam > 0
    unit = float(np.max(np.abs(M0))) if shift else 1.0
    limit = REPAIR_MAX_SHIFT if shift else REPAIR_MAX_SCALE
    for t_rel in grid[grid <= limit]:
        t = t_rel * unit
        if shift and not t > -lam:
            continue
        M_t = M0 + t * np.eye(M0.shape[0]) if shift else M0 * (1.0 + t)
        cand = replace(relation, M=M_t)
        ver = verify(cand)
        if not ver["valid"]:
            need = ver.get("epsilon_min")
            if need is None or not np.isfinite(need) or need * (1 + 1e-9) <= eps0 \
                    or need * (1 + 1e-9) > eps0 * (1 + REPAIR_MAX_EPS):
                continue
            cand = replace(cand, epsilon=float(need * (1 + 1e-9)))
            ver = verify(cand)
            if not ver["valid"]:
                continue
        record.update(epsilon=float(cand.epsilon), M_scale=1.0 if shift else float(1.0 + t),
                      M_shift=float(t) if shift else 0.0, repaired=True)
        return replace(cand, verification=ver), record
    return replace(relation, verification=printed), record


# ---------------------------------------------------------------------------
# the paper's three settings (plain arrays, independent of the abstraction module)
# ---------------------------------------------------------------------------

#: The paper's systems: the experiment that configures each, and Algorithm 1's ε range
#: as the paper states it (Sections 6.2, 4.3 and 6.4).
PAPER_CASES = {"quadrotor": ("quadrotor_psi1", [0.05, 0.4]),
               "running_example": ("running_example_psi", [0.05, 1.0]),
               "comparison": ("compare_haesaert", [0.05, 1.0])}


def paper_case(name: str) -> dict[str, Any]:
    """Game, reduction and abstraction arrays of one of the paper's systems.

    ``name`` is ``"quadrotor"`` (ψ1 region), ``"running_example"`` or ``"comparison"``;
    everything comes from the experiment configs (``conf/``).  Returns a dict with
    ``game``, ``reduction``, ``eta``, ``u_prime_points``, ``w_hat_points``,
    ``x_hat_points``, ``M_tilde``, ``eps_tilde``, ``delta``, ``eps_range``, ``u_prime``
    and ``paper_epsilon``.
    """
    from .abstraction import abstraction_from_config
    from .pipeline import compose_experiment
    from .reduction import reduction_from_config

    if name not in PAPER_CASES:
        raise ConfigError(f"unknown paper case {name!r}", fix=f"use one of {sorted(PAPER_CASES)}")
    experiment, eps_range = PAPER_CASES[name]
    cfg = compose_experiment(experiment)
    rel = cfg["relation"]
    game = Game.from_config(cfg["model"])
    red = reduction_from_config(game, cfg["reduction"])
    u_prime = Box.from_config(rel["u_prime"], "relation.u_prime")
    ab = abstraction_from_config(red.game_r, cfg["abstraction"], u_prime)
    return dict(game=game, reduction=red, eta=ab.grid.eta.tolist(), u_prime_points=ab.u_hat,
                w_hat_points=ab.w_hat, x_hat_points=ab.centers, M_tilde=rel["M_tilde"],
                eps_tilde=rel["eps_tilde"], delta=rel["delta"], eps_range=eps_range, u_prime=u_prime,
                paper_epsilon=rel["epsilon"])
