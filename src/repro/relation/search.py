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

Why the answer does not depend on the solver's version or the machine
---------------------------------------------------------------------
An interior-point SDP solution is accurate only to the solver's tolerances, and on
these SDPs (log-det with nearly singular optima at small κ) two Clarabel releases
return M that differ by 1e-5 to 1e-1 relative at the same (κ, ε).  A search that
returns the certified ε of the best SDP solution therefore moved by 2.5e-3 between
Clarabel 0.10 and 0.11.  Here every decision is a yes/no at a point of two fixed
grids: κ from :func:`default_kappa_grid` (literal decimals, no transcendental functions) and ε
from :func:`epsilon_grid` (the dyadic floats m·2^e with a fixed number of significant
bits, relative spacing ≤ ``eps_tol``).  The returned ε *is* the grid point, and κ a
dyadic rounding of the midpoint of its admissible interval, so a different SDP
solution changes them only when it flips a decision, i.e. when the smallest ε its M
supports lies within the solver's noise of a grid point.  M, K and L are the SDP's
(rescaled so that M ⪰ CᵀC is tight) and agree between solver releases to the SDP's own
accuracy; the verifier's decision on them is exact.  R̂_r = (PᵀMP)⁻¹PᵀMR is rounded to
:data:`R_R_BITS` significant bits (it is the least-squares optimum, so rounding costs
γ2 only at second order) because the abstraction is built with it.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla
from tqdm.auto import tqdm

from repro.base.progress import progress_enabled
from repro.core.models import Box, Game
from repro.core.reduction import default_R_tilde, reduced_noise
from repro.errors import ConfigError, RelationError
from repro.relation.constraints import input_constraint_alphas, input_feasible_epsilon
from repro.relation.gamma import closed_loop, gamma_terms, slope_values
from repro.relation.linalg import _sym
from repro.relation.noise import effective_eps_tilde
from repro.relation.record import Relation
from repro.relation.sdp import RelationSDP, check_stabilisable
from repro.relation.verify import verify_relation

#: Relative safety factor used to make returned relations strictly valid.
SAFETY = 1e-8
#: Significant bits of the dyadic rounding of κ and of an "optimal" R̂_r.
KAPPA_BITS = R_R_BITS = 12
#: The coarse κ grid's small values (fully actuated games do best at κ → 0); literal decimals.
SMALL_KAPPAS = (1e-5, 7e-5, 5e-4, 3e-3, 2e-2)


def round_significant_bits(x, bits: int):
    """Round to ``bits`` significant bits (ties to even), elementwise; exact and machine-independent."""
    arr = np.asarray(x, float)
    m, e = np.frexp(arr)
    return np.ldexp(np.round(np.ldexp(m, bits)), e - bits)


def epsilon_grid(lo: float, hi: float, rel_tol: float) -> np.ndarray:
    """The dyadic floats m·2^e in [lo, hi] with b significant bits, relative spacing ≤ ``rel_tol``.

    b = ⌈log2(1/rel_tol)⌉ + 1; every value is exact, so the grid is the same on every machine.

    Examples
    --------
    >>> g = epsilon_grid(0.25, 0.5, 0.2)          # 4 significant bits: spacing 1/8 to 1/16
    >>> g.tolist()
    [0.25, 0.28125, 0.3125, 0.34375, 0.375, 0.40625, 0.4375, 0.46875, 0.5]
    """
    if not (0 < lo <= hi and 0 < rel_tol < 1):
        raise ValueError(f"bad ε grid [{lo}, {hi}] with tolerance {rel_tol}")
    bits = int(math.ceil(math.log2(1.0 / rel_tol))) + 1
    e_lo = math.frexp(lo)[1] - 1
    e_hi = math.frexp(hi)[1]
    mant = np.arange(2 ** (bits - 1), 2 ** bits, dtype=float)
    vals = np.concatenate([np.ldexp(mant, e - bits + 1) for e in range(e_lo, e_hi + 1)])
    return vals[(vals >= lo) & (vals <= hi)]


def default_kappa_grid(n_kappa: int) -> np.ndarray:
    """The coarse κ grid: :data:`SMALL_KAPPAS` and n_kappa points uniformly in (0, 1)."""
    uniform = np.arange(1, n_kappa + 1, dtype=float) / (n_kappa + 1)
    return np.unique(np.concatenate([np.asarray(SMALL_KAPPAS, float), uniform]))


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
            safety: float = SAFETY, epsilon: float | None = None) -> dict[str, Any] | None:
    """Turn (M, K, L) into the strictly valid relation with the smallest ε it supports.

    Scales M so that M ⪰ CᵀC is tight (times 1 + safety), takes κ from the
    contraction conditions, ε = γ̃/(1 − √κ) · (1 + safety) and κ strictly between.
    With ``epsilon`` given (a grid point), the relation is certified at that ε instead:
    valid when it is at least the smallest ε the solution supports and input-feasible,
    and κ is the midpoint (in √κ) of its admissible interval, rounded to
    :data:`KAPPA_BITS` significant bits when that stays strictly inside.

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
    eps_need = gam["total"] / (1.0 - np.sqrt(k_act)) * (1.0 + safety) + 1e-15
    eps = eps_need if epsilon is None else float(epsilon)
    eps_in = input_feasible_epsilon(alphas, M, K, L, b_values)
    kappa = ((np.sqrt(k_act) + (1.0 - gam["total"] / eps)) / 2.0) ** 2
    if epsilon is not None:
        k_hi = (1.0 - gam["total"] / eps) ** 2
        k_round = float(round_significant_bits(kappa, KAPPA_BITS))
        if k_act * (1.0 + safety) < k_round < k_hi * (1.0 - safety):
            kappa = k_round
    valid = eps_need <= eps and eps <= eps_in * (1.0 - 1e-12)
    out = {"valid": bool(valid), "M": M, "K": K, "L": L, "epsilon": float(eps), "epsilon_needed": float(eps_need),
           "kappa": float(kappa), "kappa_min": k_act, "gamma": gam, "R_r": R_r, "eps_input": eps_in}
    if not out["valid"]:
        out["reason"] = (f"ε = {eps:.6g} exceeds the input-feasible {eps_in:.6g}" if eps_need <= eps else
                         f"ε = {eps:.6g} is below the {eps_need:.6g} that γ̃ needs")
    return out


def _choose_R_r(reduction, M: np.ndarray, game: Game, rule) -> np.ndarray:
    if isinstance(rule, str):
        if rule == "optimal":
            return game.R.copy() if reduction.is_identity else \
                round_significant_bits(reduced_noise(reduction.P, M, game.R), R_R_BITS)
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
    """Algorithm 1, improved: the smallest ε of a fixed grid with a verified relation.

    For each κ of a grid (``kappa_grid``, default :func:`kappa_grid` of ``n_kappa``),
    then of a finer grid of ``n_refine`` points around the best κ, the smallest ε of
    :func:`epsilon_grid` (relative spacing ≤ ``eps_tol``) whose SDP solution is certified
    (:func:`certify` at that ε) is found by bisection over the grid's indices (see the module
    notes); a κ is skipped after one SDP when it cannot beat the best ε so far.  Ties in ε
    go to the κ met first.  The best candidate is checked by :func:`verify_relation`, whose
    decision is exact; should it fail there, the next best is checked.

    Parameters
    ----------
    game, reduction
        Original game and its reduction (:mod:`repro.core.reduction`).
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
    eps_tol
        Relative spacing of the ε grid: the returned ε is within a factor 1 + eps_tol of the
        smallest ε on this κ grid (for these SDP solutions).
    below_range
        When ε_min already passes, keep bisecting below it (down to ε_min·eps_tol):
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
    >>> from repro.core.abstraction import UniformGrid, input_points
    >>> from repro.core.models import Box, Game
    >>> from repro.core.reduction import identity_reduction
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
    floor = eps_min * eps_tol if below_range else eps_min
    grid_eps = epsilon_grid(floor, eps_max, eps_tol)
    i_min = int(np.searchsorted(grid_eps, eps_min))            # first grid point ≥ ε_min
    passed: dict[tuple[float, int], dict[str, Any]] = {}       # (κ, SDP's ε index) → certified candidate
    best: tuple[int, float] | None = None                      # (grid index of the best ε, its κ)
    log: list[tuple[float, float, str, float | None]] = []

    def evaluate(kappa: float, i: int) -> bool:
        """The SDP at (κ, ε_i); passes when its solution certifies a grid ε ≤ ε_i (that ε is the candidate)."""
        nonlocal best
        eps = float(grid_eps[i])
        res = sdp.solve(kappa, eps)
        if res.M is None:
            log.append((kappa, eps, res.status, None))
            return False
        cert = certify(game, reduction, res.M, res.K, res.L, alphas=alphas, gamma_kwargs=gkw, R_r_rule=R_r)
        need = cert.get("epsilon_needed")
        log.append((kappa, eps, res.status, need))
        if need is None or not need <= eps:
            return False
        j = int(np.searchsorted(grid_eps, need))                # the smallest grid ε ≥ the ε it needs
        cert = certify(game, reduction, res.M, res.K, res.L, alphas=alphas, gamma_kwargs=gkw, R_r_rule=R_r,
                       epsilon=float(grid_eps[j]))
        if not cert["valid"]:
            return False
        passed[(kappa, i)] = dict(cert, sdp_kappa=kappa, sdp_epsilon=eps, sdp_status=res.status, grid_index=j)
        if best is None or j < best[0]:
            best = (j, kappa)
        return True

    def search_kappa(kappa: float) -> None:
        hi = len(grid_eps) - 1 if best is None else best[0] - 1
        if hi < 0 or not evaluate(kappa, hi):
            return
        lo = i_min if hi > i_min else 0
        if evaluate(kappa, lo):
            if not below_range or lo == 0:
                return
            hi, lo = lo, 0
        while hi - lo > 1:                          # invariant: hi passes, lo fails
            mid = (lo + hi) // 2
            if evaluate(kappa, mid):
                hi = mid
            else:
                lo = mid

    grid = np.asarray(kappa_grid, float) if kappa_grid is not None else default_kappa_grid(n_kappa)
    for k in tqdm(grid, desc="Algorithm 1 (κ grid)", disable=not progress_enabled(), leave=False):
        search_kappa(float(k))
    refined: list[float] = []
    h = float(np.max(np.diff(np.sort(grid)))) if grid.size > 1 else 0.0
    for _ in range(refine_rounds if n_refine > 0 and grid.size > 1 else 0):
        if best is None:
            break
        kb = best[1]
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
    order = sorted(passed, key=lambda key: passed[key]["grid_index"])   # stable: ties keep the order of evaluation
    ver = None
    for key in order[:8]:                            # the best first; the exact verifier decides
        cand = passed[key]
        rel = Relation(M=cand["M"], K=cand["K"], L=cand["L"], epsilon=cand["epsilon"], delta=float(delta),
                       kappa=cand["kappa"], R_tilde=Rt, u_prime=u_prime, source=source, R_r=cand["R_r"])
        red = reduction if reduction.is_identity else reduction.with_R_r(cand["R_r"])
        ver = verify_relation(game, red, rel, eta=eta, u_prime_points=u_prime_points, w_hat_points=w_hat_points,
                              x_hat_points=x_hat_points, M_tilde=M_tilde, eps_tilde=eps_tilde,
                              chi2_reading=chi2_reading)
        if ver["valid"]:
            break
    if ver is None or not ver["valid"]:
        raise RelationError(f"no relation found by the SDP passes the exact verification: {ver and ver['failed']}",
                            key="relation.solver", fix="try the other solver or a finer κ grid")
    best_cert = cand
    search = {"n_sdp": sdp.n_solved, "wall_time_s": wall, "sdp_time_s": sdp.time_solving,
              "kappa_grid": grid.tolist(), "kappa_refined": refined, "sdp_kappa": best_cert["sdp_kappa"],
              "sdp_epsilon": best_cert["sdp_epsilon"], "kappa_min": best_cert["kappa_min"],
              "epsilon_needed": best_cert["epsilon_needed"], "eps_grid_tol": float(eps_tol),
              "gamma": best_cert["gamma"], "eps_input": best_cert["eps_input"], "solver": sdp.solver,
              "chi2_reading": chi2_reading, "eps_range": [eps_min, eps_max],
              "below_eps_min": bool(best_cert["epsilon"] < eps_min), "log": log}
    return replace(rel, verification=ver, search=search)
