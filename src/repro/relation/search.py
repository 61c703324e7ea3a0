"""Algorithm 1: establishing a relation, and certifying the smallest ε an SDP solution supports.

:func:`find_relation` runs the κ grid and the bisection on ε over :class:`RelationSDP`
solutions; :func:`certify` turns each solution into the smallest ε it supports.  The
package :mod:`repro.relation` lists the other pieces (γ terms, constraints, verifier).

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

import time
from dataclasses import replace
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla
from tqdm.auto import tqdm

from ..errors import ConfigError, RelationError
from ..models import Box, Game
from ..progress import progress_enabled
from ..reduction import default_R_tilde, reduced_noise
from .constraints import input_constraint_alphas, input_feasible_epsilon
from .gamma import closed_loop, gamma_terms, slope_values
from .linalg import _sym
from .noise import effective_eps_tilde
from .record import Relation
from .sdp import RelationSDP, check_stabilisable
from .verify import verify_relation

#: Relative safety factor used to make returned relations strictly valid.
SAFETY = 1e-8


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
    if isinstance(rule, str):
        if rule == "optimal":
            return game.R.copy() if reduction.is_identity else reduced_noise(reduction.P, M, game.R)
        if rule == "reduction":
            return reduction.game_r.R
        raise ConfigError(f"unknown R_r rule {rule!r}", key="relation.R_r", fix="use 'optimal' or 'reduction'")
    return np.asarray(rule, float).reshape(reduction.P.shape[1], -1)


def find_relation(game: Game, reduction, *, eta, u_prime_points, w_hat_points, x_hat_points,
                  M_tilde=1.0, eps_tilde: float | None = None, delta: float, eps_range: Sequence[float],
                  solver: str = "CLARABEL", chi2_reading: str = "sqrt",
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
    chi2_reading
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

    Examples
    --------
    >>> import numpy as np
    >>> from repro.abstraction import UniformGrid, input_points
    >>> from repro.models import Box, Game
    >>> from repro.reduction import identity_reduction
    >>> game = Game(A=[[0.9]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.1]],
    ...             U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    >>> grid = UniformGrid(Box([-1.0], [1.0]), [0.05])
    >>> rel = find_relation(game, identity_reduction(game), eta=[0.05], delta=0.0, eps_range=[0.01, 0.5],
    ...                     u_prime_points=input_points(Box([-0.5], [0.5]), 0.1, "u"),
    ...                     w_hat_points=np.zeros((1, 1)), x_hat_points=grid.centers(), n_kappa=6, n_refine=2)
    >>> rel.verification["valid"], round(rel.epsilon, 3)
    (True, 0.025)
    """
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
               M_tilde=M_tilde, eps_tilde=eps_tilde, delta=delta, chi2_reading=chi2_reading)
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
                          chi2_reading=chi2_reading)
    if not ver["valid"]:
        raise RelationError(f"the relation found by the SDP fails verification: {ver['failed']}",
                            key="relation.solver", fix="try the other solver or a finer κ grid")
    search = {"n_sdp": sdp.n_solved, "wall_time_s": wall, "sdp_time_s": sdp.time_solving,
              "kappa_grid": grid.tolist(), "kappa_refined": refined, "sdp_kappa": best["sdp_kappa"],
              "sdp_epsilon": best["sdp_epsilon"], "kappa_min": best["kappa_min"],
              "gamma": best["gamma"], "eps_input": best["eps_input"], "solver": sdp.solver,
              "chi2_reading": chi2_reading, "eps_range": [eps_min, eps_max],
              "below_eps_min": bool(best["epsilon"] < eps_min), "log": log}
    return replace(rel, verification=ver, search=search)
