"""The SDP of Corollary 4.6 (cvxpy, Clarabel or SCS) and the stabilisability test of Corollary 4.4."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from repro.core.models import Game
from repro.errors import ConfigError, RelationError
from repro.relation.gamma import is_nonlinear, slope_values
from repro.relation.linalg import _sym

#: Closed vocabulary of SDP outcomes.
SDP_STATUSES = ("optimal", "inaccurate", "infeasible", "unbounded", "error")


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
