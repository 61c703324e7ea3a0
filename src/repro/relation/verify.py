"""The independent verifier of a relation: every condition of Theorems 4.3 and 4.5 and of R_w.

It imports only the record and the definitions of the two radii, never the γ terms,
the SDP or the search it checks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla

from ..models import Box, Game
from ..reduction import default_R_tilde
from .linalg import _sym, _tilde_matrix
from .noise import chi2_radius as _chi2_radius
from .noise import covering_radius
from .record import Relation


def _is_nonlinear(game: Game) -> bool:
    return bool(np.any(game.E @ game.F != 0)) and tuple(game.slope_bounds) != (0.0, 0.0)


def verify_relation(game: Game, reduction, relation: Relation, *, eta, u_prime_points, w_hat_points,
                    x_hat_points, M_tilde=1.0, eps_tilde: float | None = None,
                    chi2_reading: str = "sqrt") -> dict[str, Any]:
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

    Examples
    --------
    >>> from repro.testing import counterexample
    >>> game, reduction, relation, ab, spec = counterexample()
    >>> ver = verify_relation(game, reduction, relation, eta=[0.1], u_prime_points=ab.u_hat,
    ...                       w_hat_points=ab.w_hat, x_hat_points=ab.centers)
    >>> ver["valid"], ver["failed"], round(ver["epsilon_min"], 6)
    (True, [], 1.076069)
    """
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
    slopes = sorted({float(b_lo), float(b_hi), 0.0}) if L is not None or _is_nonlinear(game) else [0.0]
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
    c = _chi2_radius(relation.delta, game.d, chi2_reading)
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
    g_c = getattr(reduction, "g_c", None)
    offset = np.zeros(game.m) if g_c is None else np.ravel(g_c)
    base_x = X @ reduction.Q.T + game.phi(fx) @ reduction.G.T + offset   # (n_x, m)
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
               gamma=gam, epsilon_min=float(eps_min), chi2_reading=chi2_reading, eps_tilde=eps_t,
               w_covering_radius=radius)
    return out
