"""The independent verifier of a relation: every condition of Theorems 4.3 and 4.5 and of R_w.

It imports only the record, the definitions of the two radii and the exact arithmetic, never
the γ terms, the SDP or the search it checks.

Each condition is reported twice: a float ``margin`` (≥ 0 means it holds, as computed in
floating point; for reading) and an exact decision (``exact[name]``), which alone sets
``valid``.  The decisions are taken on the float inputs as given, in rational and ball
arithmetic (:mod:`repro.relation.exact`): a margin of −2.8e-17 or +1e-17 decides nothing.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any, Callable

import numpy as np
import scipy.linalg as sla
from flint import arb, fmpq, fmpq_mat

from repro.core.models import NONLINEARITIES, Box, Game
from repro.core.reduction import default_R_tilde
from repro.relation import exact as X
from repro.relation.linalg import _sym, _tilde_matrix
from repro.relation.noise import chi2_radius as _chi2_radius
from repro.relation.noise import covering_radius, covering_radius_squared
from repro.relation.record import Relation

#: Unit roundoff of float64.
U_ROUND = 2.0 ** -53

def arb_phi(name: str) -> tuple[Callable[[arb], arb], float]:
    """φ of :data:`repro.core.models.NONLINEARITIES` in ball arithmetic, and sup|φ| (for γ5)."""
    phi = NONLINEARITIES[name]
    if phi.arb is None:
        return (lambda a: arb(0)), phi.sup
    return (lambda a: getattr(a, phi.arb)()), phi.sup


def _fast_reject(margin: float, scale: float) -> bool:
    """True when a float margin is so negative that no rounding could make the condition hold."""
    return margin < -X.FAST_REJECT * (1.0 + abs(scale))


def _ball_sum(parts: list[arb]) -> arb:
    out = arb(0)
    for p in parts:
        out += p
    return out


def _up(x):
    return np.nextafter(x, np.inf)


def _gamma_n(n: int) -> float:
    """γ_n = nu/(1 − nu), rounded up."""
    nu = n * U_ROUND
    return float(_up(_up(nu) / (1.0 - nu)))


def _affine_rows_ball(Xp: np.ndarray, W: np.ndarray, Xrad: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Rows of Xp @ Wᵀ as balls (mid, rad) containing the exact products of the float inputs.

    Any summation order, with or without FMA: |fl(Σ x_k w_k) − Σ x_k w_k| ≤ γ_n Σ|x_k w_k|
    (Higham, Thm 3.4), and fl(Σ|x_k||w_k|) ≥ (1 − γ_n) Σ|x_k w_k|.  ``Xrad`` adds the radii of
    uncertain inputs (|W| Xrad, rounded up).  An absolute n·2⁻¹⁰⁶⁰ covers underflow.
    """
    n = max(W.shape[1], 1)
    g = _gamma_n(n + 2)
    mid = Xp @ W.T
    absW = np.abs(W)
    S = np.abs(Xp) @ absW.T
    rad = _up(_up(S * _up(g / (1.0 - g))) * (1.0 + 4 * U_ROUND)) + n * 2.0 ** -1060
    if Xrad is not None:
        rad = _up(rad + _up(_up(Xrad @ absW.T) * (1.0 + g) * (1.0 + 4 * U_ROUND)))
    return mid, rad


def _ball_add(m1, r1, m2, r2):
    mid = m1 + m2
    rad = _up(_up(r1 + r2) + _up(np.abs(mid) * U_ROUND)) + 2.0 ** -1070
    return mid, rad


def input_centre_bounds(game: Game, reduction, x_hat_points) -> tuple[np.ndarray, np.ndarray]:
    """Rigorous bounds (lo_j, hi_j) of min/max over x̂ ∈ X̂ of (Qx̂ + Gφ(FPx̂) + g_c)_j.

    The part of the interface ν that does not depend on x − Px̂ or û (Theorem 4.5, Cd.3).
    Floats with a-priori error bounds for the products, ball arithmetic (arb) for φ.
    Memoised by the content of everything it reads (it does not depend on the relation).
    """
    parts = [np.asarray(a, float) for a in (reduction.P, reduction.Q, reduction.G, game.F, x_hat_points,
                                            reduction.g_c)]
    key = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() + str(a.shape).encode() for a in parts)
                         + repr((game.nonlinearity, game.slope_bounds, game.m, game.s)).encode()).hexdigest()
    hit = _CENTRE_BOUNDS.get(key)
    if hit is None:
        hit = _input_centre_bounds(game, reduction, x_hat_points)
        if len(_CENTRE_BOUNDS) > 64:
            _CENTRE_BOUNDS.clear()
        _CENTRE_BOUNDS[key] = hit
    return hit[0].copy(), hit[1].copy()


_CENTRE_BOUNDS: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def _input_centre_bounds(game: Game, reduction, x_hat_points) -> tuple[np.ndarray, np.ndarray]:
    P = reduction.P
    Xp = np.asarray(x_hat_points, float).reshape(-1, P.shape[1])
    mid, rad = _affine_rows_ball(Xp, np.asarray(reduction.Q, float).reshape(game.m, -1))
    G = np.asarray(reduction.G, float).reshape(game.m, -1)
    if np.any(G != 0) and game.nonlinearity != "zero":
        F = np.asarray(game.F, float).reshape(-1, game.s)
        FP = F @ P
        FP_exact = X.qmat(F) * X.qmat(P)
        a_mid, a_rad = _affine_rows_ball(Xp, FP)
        fl_err = np.array([[X.upper_float(abs(arb(FP_exact[i, j] - X.q(FP[i, j])))) for j in range(FP.shape[1])]
                           for i in range(FP.shape[0])])
        a_rad = _up(a_rad + _up(_up(np.abs(Xp) @ fl_err.T) * (1 + 4 * U_ROUND)))
        phi_fn = arb_phi(game.nonlinearity)[0]
        lip = max(abs(game.slope_bounds[0]), abs(game.slope_bounds[1]))
        uniq, inv = np.unique(a_mid, return_inverse=True)
        with X.precision():
            balls = [phi_fn(arb(float(v))) for v in uniq]
        ph_mid = np.array([float(b.mid()) for b in balls])[inv].reshape(a_mid.shape)
        ph_rad = np.array([X.upper_float(abs(b - arb(float(b.mid())))) for b in balls])[inv].reshape(a_mid.shape)
        ph_rad = _up(ph_rad + _up(a_rad * lip * (1 + 4 * U_ROUND)))
        pm, pr = _affine_rows_ball(ph_mid, G, ph_rad)
        mid, rad = _ball_add(mid, rad, pm, pr)
    g_c = np.ravel(reduction.g_c)
    if np.any(g_c != 0):
        mid, rad = _ball_add(mid, rad, g_c[None, :], np.zeros((1, game.m)))
    hi = np.max(_up(mid + rad), axis=0, initial=-np.inf)
    lo = np.min(np.nextafter(mid - rad, -np.inf), axis=0, initial=np.inf)
    return np.nextafter(lo, -np.inf), _up(hi)


def pair_sum_extremes(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per column j, the min and max over every pair (i, k) of the float sums a[i, j] + b[k, j].

    Rounding to nearest is monotone (x ≤ y ⇒ fl(x) ≤ fl(y)), so fl(a + b) is monotone in each
    argument and its extremes over the pairs are fl(min a + min b) and fl(max a + max b): the
    same floats as the extremes of the (n_a, n_b) table of sums, without the table.  Where that
    argument does not reach, None (the caller sums every pair): a value that is not finite
    (inf − inf is NaN in the table), no pairs, or an extreme equal to zero (the table may hold
    +0 and −0, and which one its min returns is not set by the values).
    """
    if a.shape[0] == 0 or b.shape[0] == 0 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return None
    with np.errstate(over="ignore"):
        lo = np.min(a, axis=0) + np.min(b, axis=0)
        hi = np.max(a, axis=0) + np.max(b, axis=0)
    if np.any(lo == 0) or np.any(hi == 0) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    return lo, hi


def verify_relation(game: Game, reduction, relation: Relation, *, eta, u_prime_points, w_hat_points,
                    x_hat_points, M_tilde=1.0, eps_tilde: float | None = None,
                    chi2_reading: str = "sqrt", centre_bounds: tuple[np.ndarray, np.ndarray] | None = None
                    ) -> dict[str, Any]:
    """Check every condition of Theorems 4.3 and 4.5 and of R_w, with exact decisions.

    Float margins are computed by routes independent of the search: generalized
    eigenvalues for M ⪰ CᵀC, the contractions and γ0, explicit enumeration of every
    (x̂, û) pair, slope b ∈ {b_lo, b_hi, 0} and row of U with the support function
    ε‖M^{-1/2}(K+bL)ᵀa‖ of the ellipsoid for the input constraints (Cd.3), and the
    covering radius of Ŵ in W for R_w (every w ∈ W within ε̃ of Π_w(w)).  Each condition
    is then decided exactly on the float inputs as given (module notes and
    :mod:`repro.relation.exact`): matrix inequalities in rational arithmetic, the γ terms,
    square roots, the χ² quantile and φ as rigorous upper bounds in ball arithmetic.

    The γ terms are those of Definition 4.2 plus γ5, the exact residual of the reduction's
    equations (4.4)–(4.8) in floating point (AP − PÂ_r + BQ, E − PÊ_r + BG, D − PD̂_r + BS,
    c − Pĉ_r + Bg_c and F̂_r − FP), bounded over the region and Ŵ; it is 0 for P = I and for
    every reduction whose equations hold exactly.  The output residual Ĉ_r − CP enlarges the
    ε the labels must use: ``epsilon_output`` ≥ ε + max ‖(Ĉ_r − CP)x̂‖.  The cell box Δ of γ3
    is η/2 plus 8u(|x̂| + η) per axis, the largest offset between a point and the centre of
    the cell that float arithmetic assigns it to.

    R̂_r is the reduction's (set it with ``Reduction.with_R_r``), R̃ the relation's (default
    (BᵀB)⁻¹BᵀPB̂_r).  κ not given: a certified upper bound of the smallest κ that satisfies
    the contraction conditions; κ given below that smallest κ by at most a factor 1 + 1e-6
    (printing precision): that bound, noted in ``notes``.  ``eps_tilde`` None: a rigorous
    upper bound of the covering radius (the smallest ε̃ for which R_w holds).

    Parameters
    ----------
    centre_bounds
        Precomputed :func:`input_centre_bounds` for these ``x_hat_points`` (they do not depend
        on the relation; the repair and the search verify many candidates).

    Returns
    -------
    dict
        ``margins`` (name → float margin), ``exact`` (name → the exact decision),
        ``margin_lower`` (name → a rigorous lower bound of the margin, for scalar conditions),
        ``valid`` (every exact decision holds), ``failed`` (names that do not hold),
        ``decision`` (``"exact"``), ``kappa_used``, ``kappa_min``, ``gamma`` (float estimates),
        ``gamma_upper`` (rigorous upper bounds), ``epsilon_min`` (= γ̃/(1 − √κ_min), the
        smallest ε this M, K, L supports, rounded up), ``epsilon_output``, ``eps_tilde`` and
        ``notes``.

    Examples
    --------
    >>> from repro.framework.testing import counterexample
    >>> game, reduction, relation, ab, spec = counterexample()
    >>> ver = verify_relation(game, reduction, relation, eta=[0.1], u_prime_points=ab.u_hat,
    ...                       w_hat_points=ab.w_hat, x_hat_points=ab.centers)
    >>> ver["valid"], ver["failed"], ver["decision"], round(ver["epsilon_min"], 6)
    (True, [], 'exact', 1.076069)
    """
    M = np.asarray(relation.M, float)
    K = np.asarray(relation.K, float).reshape(game.m, game.s)
    L = None if relation.L is None else np.asarray(relation.L, float).reshape(game.m, game.s)
    eps, delta = float(relation.epsilon), float(relation.delta)
    P = np.asarray(reduction.P, float)
    margins: dict[str, float] = {}
    scales: dict[str, float] = {}         # the size of what each margin compares (for the fast rejection)
    exact: dict[str, bool] = {}
    lower: dict[str, float] = {}
    notes: list[str] = []
    out: dict[str, Any] = {"margins": margins, "exact": exact, "margin_lower": lower, "notes": notes,
                           "decision": "exact"}
    # ---- phase 1: float margins (for reading, and to reject what is far from valid) -----------
    finite = bool(np.all(np.isfinite(M)) and np.all(np.isfinite(K)) and (L is None or np.all(np.isfinite(L)))
                  and math.isfinite(eps) and math.isfinite(delta))
    margins["M_symmetric"] = 0.0 - float(np.max(np.abs(M - M.T))) + 0.0 if finite else -np.inf
    exact["M_symmetric"] = bool(finite and np.array_equal(M, M.T))
    lam_M = np.linalg.eigvalsh(_sym(M)) if finite else np.array([-np.inf])
    margins["M_positive_definite"] = float(lam_M[0])
    margins["epsilon_positive"] = eps if eps > 0 else -1.0
    exact["epsilon_positive"] = bool(eps > 0)
    margins["delta_in_0_1"] = min(delta, 1.0 - delta) if 0.0 <= delta < 1.0 else -1.0
    exact["delta_in_0_1"] = bool(0.0 <= delta < 1.0)
    exact["M_positive_definite"] = bool(exact["M_symmetric"] and not _fast_reject(float(lam_M[0]), 0.0)
                                        and X.is_pd(X.qmat(M)))
    if not (exact["M_positive_definite"] and exact["epsilon_positive"] and exact["delta_in_0_1"]):
        out.update(valid=False, failed=[k for k, v in exact.items() if not v],
                   reason="M is not symmetric positive definite, or ε ≤ 0, or δ ∉ [0, 1): the remaining "
                          "conditions are undefined")
        return out
    m_scale = float(np.max(np.abs(M)))
    margins["M_succeq_CtC"] = float(np.linalg.eigvalsh(_sym(M) - game.C.T @ game.C)[0])
    scales["M_succeq_CtC"] = m_scale
    # R_w (4.10): every w ∈ W within ε̃ of its abstract input Π_w(w)
    W1 = np.asarray(w_hat_points, float).reshape(-1, game.p)
    radius2 = covering_radius_squared(game.W, W1, M_tilde)
    radius = covering_radius(game.W, W1, M_tilde)
    eps_t = radius if eps_tilde is None else float(eps_tilde)
    margins["R_w_covering"] = eps_t - radius
    exact["R_w_covering"] = bool(eps_t >= 0 and X.q(eps_t) * X.q(eps_t) >= radius2)
    # contraction (4.11)
    b_lo, b_hi = game.slope_bounds
    slopes = sorted({float(b_lo), float(b_hi), 0.0}) if L is not None or game.is_nonlinear else [0.0]
    kap_b = {}
    for b in slopes:
        Ab = game.A + game.B @ K + b * ((game.B @ L if L is not None else 0.0) + game.E @ game.F)
        kap_b[b] = float(np.max(sla.eigh(_sym(Ab.T @ M @ Ab), _sym(M), eigvals_only=True)))
    k_min = max(kap_b.values())
    kappa_f = k_min if relation.kappa is None else float(relation.kappa)
    printing = relation.kappa is not None and kappa_f < k_min <= kappa_f * (1.0 + 1e-6)
    kappa = k_min if printing else kappa_f
    for b, kb in kap_b.items():
        margins[f"contraction_b={b:g}"] = kappa - kb
        scales[f"contraction_b={b:g}"] = kappa
    margins["kappa_nonneg"] = kappa
    exact["kappa_nonneg"] = bool(kappa >= 0)
    # γ terms, by routes different from gamma_terms
    Rt = default_R_tilde(game.B, P, reduction.game_r.B) if relation.R_tilde is None else \
        np.asarray(relation.R_tilde, float).reshape(game.m, -1)
    Mt = _tilde_matrix(M_tilde, game.p)
    lam0 = max(0.0, float(sla.eigh(_sym(game.D.T @ M @ game.D), _sym(Mt), eigvals_only=True)[-1]))
    U1 = np.asarray(u_prime_points, float).reshape(-1, reduction.game_r.B.shape[1])
    V1 = (game.B @ Rt - P @ reduction.game_r.B) @ U1.T
    Rres = game.R - P @ reduction.game_r.R
    c = _chi2_radius(relation.delta, game.d, chi2_reading)
    eta = np.atleast_1d(np.asarray(eta, float))
    cell = Box(-eta / 2, eta / 2).vertices() @ P.T
    Wr = np.asarray(w_hat_points, float).reshape(-1, reduction.S.shape[1])
    V4 = (game.B @ reduction.S) @ Wr.T
    gam = {"gamma0": eps_t * np.sqrt(lam0),
           "gamma1": float(np.sqrt(max(0.0, np.max(np.sum(V1 * (M @ V1), axis=0), initial=0.0)))),
           "gamma2": (0.0 if np.all(Rres == 0) else float("inf")) if np.isinf(c) else
           float(c * np.sqrt(max(0.0, np.linalg.eigvalsh(_sym(Rres.T @ M @ Rres))[-1]))),
           "gamma3": float(np.sqrt(np.max(np.einsum("ij,jk,ik->i", cell, M, cell)))),
           "gamma4": float(np.sqrt(max(0.0, np.max(np.sum(V4 * (M @ V4), axis=0), initial=0.0))))}
    gt = sum(gam.values())
    name = "sqrt_kappa_le_1_minus_gamma_over_eps"
    margins[name] = (1.0 - gt / eps) - np.sqrt(max(kappa, 0.0)) if np.isfinite(gt) else -np.inf
    margins["gamma_le_eps"] = eps - gt if np.isfinite(gt) else -np.inf
    scales[name], scales["gamma_le_eps"] = 1.0, eps
    # Theorem 4.5 / (Cd.3): ν(x, x̂, û) ∈ U for all ‖x − Px̂‖_M ≤ ε, by enumeration of pairs
    Xpts = np.asarray(x_hat_points, float).reshape(-1, P.shape[1])
    offset = np.ravel(reduction.g_c)
    base_x = Xpts @ reduction.Q.T + game.phi(Xpts @ (game.F @ P).T) @ reduction.G.T + offset   # (n_x, m)
    base_u = U1 @ Rt.T                                                                          # (n_u, m)
    Minv = np.linalg.inv(M)
    lo, hi = game.U.lo, game.U.hi
    worst = np.inf
    gains = [K + (b * L if L is not None else 0.0) for b in slopes]
    extremes = pair_sum_extremes(base_x, base_u)
    for Gb in gains:
        spread = eps * np.sqrt(np.clip(np.einsum("ij,jk,ik->i", Gb, Minv, Gb), 0.0, None))  # support per coordinate
        for j in range(game.m):
            if extremes is not None:                                       # the same floats, from two pairs
                c_lo, c_hi = extremes[0][j], extremes[1][j]
                worst = min(worst, float(hi[j] - (c_hi + spread[j])), float((c_lo - spread[j]) - lo[j]))
                continue
            centre = base_x[:, j][:, None] + base_u[:, j][None, :]        # every pair (x̂, û)
            worst = min(worst, float(np.min(hi[j] - (centre + spread[j]))),
                        float(np.min((centre - spread[j]) - lo[j])))
    margins["input_constraints"] = worst
    scales["input_constraints"] = float(np.max(np.abs(np.concatenate([lo, hi]))))
    out.update(kappa_min=k_min, gamma=dict(gam, total=gt), chi2_reading=chi2_reading, eps_tilde=eps_t,
               w_covering_radius=radius)
    far = [k for k, m in margins.items() if k in scales and _fast_reject(m, scales[k])]
    if far or not exact["R_w_covering"]:
        # far from valid: no rounding can save it, and the exact phase is skipped (the repair scans
        # hundreds of such candidates); the other conditions keep their float verdicts, unconfirmed
        out.update(valid=False, decision="rejected on float margins far below 0",
                   failed=[k for k in margins if not (exact[k] if k in exact else margins[k] >= 0)],
                   kappa_used=kappa,
                   epsilon_min=float(gt / (1.0 - np.sqrt(k_min)) * (1 + 1e-12)) if k_min < 1 else float("inf"))
        for k in far:
            exact[k] = False
        return out
    # ---- phase 2: the exact decisions --------------------------------------------------------
    qM = X.qmat(M)
    qC = X.qmat(game.C)
    exact["M_succeq_CtC"] = X.is_psd(qM - qC.transpose() * qC)
    qA, qB = X.qmat(game.A), X.qmat(game.B)
    qK = X.qmat(K)
    qEF = X.qmat(game.E.reshape(game.s, -1)) * X.qmat(game.F.reshape(-1, game.s))
    qBL = qB * X.qmat(L) if L is not None else None
    closed = {}
    for b in slopes:
        qAb = qA + qB * qK
        if b != 0.0:
            qAb = qAb + X.q(b) * ((qBL if qBL is not None else fmpq_mat(game.s, game.s)) + qEF)
        closed[b] = qAb.transpose() * qM * qAb
    k_cert = max(X.lambda_max_upper(closed[b], qM, kap_b[b]) for b in slopes) if k_min < 1.0 else None
    qkappa = X.q(kappa_f)
    if relation.kappa is None:
        qkappa = k_cert if k_cert is not None else X.q(k_min)
    elif printing and not all(X.is_psd(qkappa * qM - closed[b]) for b in slopes):
        qkappa = k_cert
        notes.append(f"κ = {kappa_f:.9g} is below the smallest admissible κ_min = {k_min:.9g} by a factor "
                     f"{k_min / kappa_f:.9g} ≤ 1 + 1e-6 (printing precision): a certified κ_min is used")
    kappa = X.float_above(qkappa)
    qkappa = X.q(kappa)
    for b in slopes:
        margins[f"contraction_b={b:g}"] = kappa - kap_b[b]
        exact[f"contraction_b={b:g}"] = X.is_psd(qkappa * qM - closed[b])
    margins["kappa_nonneg"] = kappa
    margins[name] = (1.0 - gt / eps) - np.sqrt(max(kappa, 0.0)) if np.isfinite(gt) else -np.inf
    with X.precision():
        gup = _gamma_upper(game, reduction, qM, M, Rt, Mt, eps_t, lam0, U1, Rres, eta, Wr, Xpts,
                           relation.delta, chi2_reading)
        gt_up = gup["total"]
        if gup.get("gamma5") is not None:
            out["gamma"]["gamma5"] = float(gup["gamma5"].mid())
        qeps = arb(X.q(eps))
        for key, ball in ((name, None if gt_up is None else (arb(1) - gt_up / qeps) - arb(qkappa).sqrt()),
                          ("gamma_le_eps", None if gt_up is None else qeps - gt_up)):
            exact[key] = bool(ball is not None and ball >= 0)
            lower[key] = -np.inf if ball is None else X.lower_float(ball)
        cb = centre_bounds if centre_bounds is not None else input_centre_bounds(game, reduction, Xpts)
        m_ball = _input_margin(game, qM, gains, eps, cb, U1, Rt)
        exact["input_constraints"] = bool(m_ball >= 0)
        lower["input_constraints"] = X.lower_float(m_ball)
        if k_cert is not None and gt_up is not None and arb(1) - arb(k_cert).sqrt() > 0:
            eps_min = X.upper_float(gt_up / (arb(1) - arb(k_cert).sqrt()))
        else:
            eps_min = float("inf")
    failed = [k for k, v in exact.items() if not v]
    out.update(valid=not failed, failed=failed, kappa_used=kappa,
               gamma_upper={k: (None if v is None else X.upper_float(v)) for k, v in gup.items()},
               epsilon_min=float(eps_min), epsilon_output=_epsilon_output(game, reduction, eps, Xpts))
    return out


def _gamma_upper(game: Game, reduction, qM: fmpq_mat, M: np.ndarray, Rt: np.ndarray, Mt: np.ndarray,
                 eps_t: float, lam0: float, U1: np.ndarray, Rres: np.ndarray, eta: np.ndarray,
                 W1: np.ndarray, Xpts: np.ndarray, delta: float, chi2_reading: str) -> dict[str, Any]:
    """Rigorous upper bounds (arb balls whose upper ends bound the true values) of γ0…γ5 and γ̃.

    ``total`` is None when γ2 is infinite (δ = 0 with R ≠ PR̂_r).
    """
    P = np.asarray(reduction.P, float)
    qP = X.qmat(P)
    qD = X.qmat(game.D)
    t0 = X.lambda_max_upper(qD.transpose() * qM * qD, X.qmat(Mt), lam0) if np.any(game.D) else fmpq(0)
    out: dict[str, Any] = {"gamma0": arb(X.q(eps_t)) * arb(t0).sqrt()}
    N1 = X.qmat(game.B) * X.qmat(Rt) - qP * X.qmat(reduction.game_r.B)
    out["gamma1"] = arb(X.quadratic_max(N1.transpose() * qM * N1, X.qpoints(U1))).sqrt()
    qRres = X.qmat(game.R) - qP * X.qmat(reduction.game_r.R)
    rres_zero = all(v == 0 for v in qRres.entries())
    if rres_zero:
        out["gamma2"] = arb(0)
    else:
        c_up = X.chi2_radius_upper(float(delta), game.d, chi2_reading)
        if c_up is None:
            out["gamma2"] = None
        else:
            lam2 = max(0.0, float(np.linalg.eigvalsh(_sym(Rres.T @ M @ Rres))[-1]))
            t2 = X.lambda_max_upper(qRres.transpose() * qM * qRres, X.qscalar_mat(fmpq(1), game.d), lam2)
            out["gamma2"] = c_up * arb(t2).sqrt()
    slack = 8.0 * U_ROUND * (np.max(np.abs(Xpts), axis=0, initial=0.0) + eta)
    half = _up(eta / 2 + slack)
    corners = Box(-half, half).vertices()
    out["gamma3"] = arb(X.quadratic_max(qP.transpose() * qM * qP, X.qpoints(corners))).sqrt()
    BS = X.qmat(game.B) * X.qmat(np.asarray(reduction.S, float).reshape(game.m, -1))
    out["gamma4"] = arb(X.quadratic_max(BS.transpose() * qM * BS, X.qpoints(W1))).sqrt()
    out["gamma5"] = _residual_gamma(game, reduction, qM, qP, Xpts, eta, W1)
    parts = [v for k, v in out.items() if v is not None]
    out["total"] = None if out["gamma2"] is None else _ball_sum(parts)
    return out


def _residual_matrices(game: Game, reduction) -> dict[str, fmpq_mat]:
    """The exact residuals of the reduction's equations (4.4)–(4.8) on the float matrices as given."""
    r = reduction.game_r
    qP = X.qmat(reduction.P)
    s_hat = qP.ncols()
    qB = X.qmat(game.B)
    k = game.F.reshape(-1, game.s).shape[0]
    qgc = X.qmat(np.ravel(reduction.g_c).reshape(-1, 1))
    return {"A·P = P·Â_r − B·Q": X.qmat(game.A) * qP - qP * X.qmat(r.A) + qB * X.qmat(reduction.Q),
            "E = P·Ê_r − B·G": X.qmat(game.E.reshape(game.s, -1)) - qP * X.qmat(r.E.reshape(s_hat, -1))
            + qB * X.qmat(np.asarray(reduction.G, float).reshape(game.m, -1)),
            "D = P·D̂_r − B·S": X.qmat(game.D) - qP * X.qmat(r.D)
            + qB * X.qmat(np.asarray(reduction.S, float).reshape(game.m, -1)),
            "c = P·ĉ_r − B·g_c": X.qmat(np.ravel(game.c).reshape(-1, 1)) - qP * X.qmat(np.ravel(r.c).reshape(-1, 1))
            + qB * qgc,
            "F̂_r = F·P": X.qmat(r.F.reshape(k, -1)) - X.qmat(game.F.reshape(k, -1)) * qP,
            "Ĉ_r = C·P": X.qmat(r.C) - X.qmat(game.C) * qP}


def reduction_residuals(game: Game, reduction) -> dict[str, float]:
    """Max-abs exact residual of each equation of (4.4)–(4.8), rounded up (0.0 means it holds exactly).

    γ5 of :func:`verify_relation` charges what remains to the relation; a caller may refuse
    residuals above a tolerance (``repro.framework.stages.check_problem``).
    """
    out = {}
    for name, R in _residual_matrices(game, reduction).items():
        worst = fmpq(0)
        for v in R.entries():
            worst = max(worst, abs(v))
        out[name] = 0.0 if worst == 0 else X.float_above(worst)
    return out


def _residual_gamma(game: Game, reduction, qM: fmpq_mat, qP: fmpq_mat, Xpts: np.ndarray, eta: np.ndarray,
                    W1: np.ndarray) -> arb | None:
    """γ5: a rigorous bound of ‖ρ(x̂, ŵ)‖_M, the residual of (4.4)–(4.8) in exact arithmetic.

    ρ = (AP − PÂ_r + BQ)x̂ + (E − PÊ_r + BG)φ(FPx̂) + PÊ_r(φ(FPx̂) − φ(F̂_r x̂)) + (D − PD̂_r + BS)ŵ
    + (c − Pĉ_r + Bg_c) is what the error dynamics of the proof of Theorem 4.3 gain when the
    reduction's equations hold only up to rounding.  Bounded by the triangle inequality over
    the box of the cell centres (x̂ enters linearly) and Ŵ.  None when every residual is 0.
    """
    r = reduction.game_r
    s_hat = qP.ncols()
    k = game.F.reshape(-1, game.s).shape[0]
    res = _residual_matrices(game, reduction)
    R_A, R_E, R_D = res["A·P = P·Â_r − B·Q"], res["E = P·Ê_r − B·G"], res["D = P·D̂_r − B·S"]
    r_c, R_F = res["c = P·ĉ_r − B·g_c"], res["F̂_r = F·P"]

    def zero(Z: fmpq_mat) -> bool:
        return all(v == 0 for v in Z.entries())

    if all(zero(Z) for Z in (R_A, R_E, R_D, r_c, R_F)):
        return None
    box_hi = np.max(np.abs(Xpts), axis=0, initial=0.0) + eta
    corners = X.qpoints(Box(-box_hi, box_hi).vertices())
    total = arb(0)
    if not zero(R_A):
        total += arb(X.quadratic_max(R_A.transpose() * qM * R_A, corners)).sqrt()
    phi_bound = arb_phi(game.nonlinearity)[1]
    if not zero(R_E) and phi_bound > 0:
        N = R_E.transpose() * qM * R_E
        t = X.lambda_max_upper(N, X.qscalar_mat(fmpq(1), N.nrows()), float(np.max(np.abs(
            [float(v) for v in N.entries()]))) * N.nrows())
        total += arb(t).sqrt() * arb(phi_bound) * arb(k).sqrt()
    if not zero(R_F) and game.nonlinearity != "zero":
        PE = qP * X.qmat(r.E.reshape(s_hat, -1))
        N = PE.transpose() * qM * PE
        t = X.lambda_max_upper(N, X.qscalar_mat(fmpq(1), N.nrows()), float(np.max(np.abs(
            [float(v) for v in N.entries()]))) * N.nrows())
        lip = max(abs(game.slope_bounds[0]), abs(game.slope_bounds[1]))
        fmax = arb(X.quadratic_max(R_F.transpose() * R_F, corners)).sqrt()       # max ‖R_F x̂‖₂
        total += arb(t).sqrt() * arb(lip) * fmax
    if not zero(R_D):
        total += arb(X.quadratic_max(R_D.transpose() * qM * R_D, X.qpoints(W1))).sqrt()
    if not zero(r_c):
        total += arb((r_c.transpose() * qM * r_c)[0, 0]).sqrt()
    return total


def _epsilon_output(game: Game, reduction, eps: float, Xpts: np.ndarray) -> float:
    """ε + max over the box of the cell centres of ‖(Ĉ_r − CP)x̂‖, rounded up (ε when Ĉ_r = CP exactly)."""
    R_C = _residual_matrices(game, reduction)["Ĉ_r = C·P"]
    if all(v == 0 for v in R_C.entries()):
        return float(eps)
    box_hi = np.max(np.abs(Xpts), axis=0, initial=0.0)
    corners = X.qpoints(Box(-box_hi, box_hi).vertices())
    with X.precision():
        return X.upper_float(arb(X.q(eps)) + arb(X.quadratic_max(R_C.transpose() * R_C, corners)).sqrt())


def _input_margin(game: Game, qM: fmpq_mat, gains: list[np.ndarray], eps: float,
                  centre_bounds: tuple[np.ndarray, np.ndarray], U1: np.ndarray, Rt: np.ndarray) -> arb:
    """A rigorous lower bound of the input-constraint margin of (Cd.3) as a ball.

    min over slopes b, coordinates j and sides of hi_j − max(ν_j), min(ν_j) − lo_j with
    ν_j = (centre)_j + (R̃û)_j ± ε‖M^{-1/2}(K+bL)ᵀe_j‖: the centre part bounded rigorously
    (:func:`input_centre_bounds`), (R̃û)_j and (K+bL)M⁻¹(K+bL)ᵀ exactly.
    """
    c_lo, c_hi = centre_bounds
    qU = X.qpoints(U1)
    qRt = X.qmat(Rt)
    u_part = [[sum((qRt[j, k] * u[k] for k in range(qRt.ncols())), fmpq(0)) for u in qU] for j in range(game.m)]
    qeps = arb(X.q(eps))
    worst: arb | None = None
    for Gb in gains:
        qG = X.qmat(Gb)
        forms = X.inverse_quadratic_forms(qM, [[qG[j, i] for i in range(qG.ncols())] for j in range(game.m)])
        for j in range(game.m):
            spread = qeps * arb(forms[j]).sqrt()
            hi_side = arb(X.q(game.U.hi[j])) - (arb(X.q(c_hi[j])) + arb(max(u_part[j], default=fmpq(0))) + spread)
            lo_side = (arb(X.q(c_lo[j])) + arb(min(u_part[j], default=fmpq(0))) - spread) - arb(X.q(game.U.lo[j]))
            for side in (hi_side, lo_side):
                worst = side if worst is None else worst.min(side)
    return worst if worst is not None else arb(0)
