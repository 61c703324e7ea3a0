"""A transition model and Bellman operator written from scratch (issue 12).

Nothing here imports :mod:`repro.core.abstraction` or :mod:`repro.core.synthesis`.  The
reference takes from the code under test only the *inputs* of the model: the
game's matrices, the box and cell sizes of the grid and the input points Û′, Ŵ.
Everything else is the mathematics of Section 4.1 written out:

* the mean  μ = A x̂ + B û + E φ(F x̂) + D ŵ  (the model's equation, per point);
* the noise standard deviations  σ_k = √(R Rᵀ)_kk  (R Rᵀ diagonal);
* the cell masses  T̂(j | μ) = Π_k P{a_{j_k} ≤ μ_k + σ_k ς_k ≤ b_{j_k}}  from
  ``scipy.stats.norm`` (each factor computed on the side of the cell away from
  μ_k, so that tails keep their relative accuracy);
* the exit mass  T̂(φ | μ) = 1 − Π_k P{lo_k ≤ μ_k + σ_k ς_k ≤ hi_k};
* cells in C order of the multi-index (axis 0 outermost), φ last.

No band truncation: every cell of the grid gets its mass.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
from scipy.stats import norm

PHI = {"zero": lambda z: 0.0 * np.asarray(z, float), "sin": np.sin, "tanh": np.tanh}


def ref_mean(game, x, u, w) -> np.ndarray:
    """A x + B u + E φ(F x) + D w for one point (the model's equation)."""
    x, u, w = (np.asarray(v, float).ravel() for v in (x, u, w))
    fx = float(game.F[0] @ x)
    return game.A @ x + game.B @ u + game.E[:, 0] * PHI[game.nonlinearity](fx) + game.D @ w


def ref_means(game, X, U, W) -> np.ndarray:
    """Means for all (x̂, û, ŵ) combinations, shape (n_x, n_u, n_w, s), vectorised over points."""
    X, U, W = (np.atleast_2d(np.asarray(v, float)) for v in (X, U, W))
    fx = X @ game.F[0]
    drift = X @ game.A.T + PHI[game.nonlinearity](fx)[:, None] * game.E[:, 0][None, :]
    return drift[:, None, None, :] + (U @ game.B.T)[None, :, None, :] + (W @ game.D.T)[None, None, :, :]


def ref_sigma(game) -> np.ndarray:
    """σ_k = √(R Rᵀ)_kk; the reference refuses correlated noise."""
    cov = game.R @ game.R.T
    assert np.allclose(cov, np.diag(np.diag(cov)), atol=1e-15), "correlated noise"
    return np.sqrt(np.diag(cov))


def ref_edges(grid, axis: int) -> np.ndarray:
    lo, hi, eta = float(grid.box.lo[axis]), float(grid.box.hi[axis]), float(grid.eta[axis])
    n = int(round((hi - lo) / eta))
    return lo + eta * np.arange(n + 1)


def ref_centers(grid) -> np.ndarray:
    """Cell centres in C order (axis 0 outermost)."""
    # the documented rule: lo + (k + ½)η of the decimals lo and η print as, rounded once
    axes = [[float(Fraction(repr(float(grid.box.lo[k]))) + Fraction(repr(float(grid.eta[k]))) * (2 * i + 1) / 2)
             for i in range(ref_edges(grid, k).size - 1)] for k in range(grid.box.lo.size)]
    return np.array(list(itertools.product(*axes)), float).reshape(-1, len(axes))


def interval_mass(a, b, mu, sigma) -> np.ndarray:
    """P{a ≤ μ + σς ≤ b}, from the tail away from μ (broadcasting)."""
    a, b, mu = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float), np.asarray(mu, float))
    above = a >= mu
    up = norm.sf(a, loc=mu, scale=sigma) - norm.sf(b, loc=mu, scale=sigma)
    down = norm.cdf(b, loc=mu, scale=sigma) - norm.cdf(a, loc=mu, scale=sigma)
    return np.where(above, up, down)


def ref_row(grid, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """T̂(· | μ) on the cells (C order) and φ last, shape (n_cells + 1,)."""
    factors, inside = [], 1.0
    for k in range(mu.size):
        e = ref_edges(grid, k)
        factors.append(interval_mass(e[:-1], e[1:], mu[k], sigma[k]))
        inside *= float(interval_mass(e[0], e[-1], mu[k], sigma[k]))
    cells = factors[0]
    for f in factors[1:]:
        cells = np.multiply.outer(cells, f)
    return np.concatenate([np.ravel(cells), [1.0 - inside]])


def ref_phi_mass(grid, means: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """T̂(φ | μ) for many means (last axis = coordinates)."""
    inside = np.ones(means.shape[:-1])
    for k in range(means.shape[-1]):
        e = ref_edges(grid, k)
        inside = inside * interval_mass(e[0], e[-1], means[..., k], sigma[k])
    return 1.0 - inside


def ref_kernel(game, grid, u_hat, w_hat) -> np.ndarray:
    """The dense kernel, shape (n_x, n_u, n_w, n_x + 1), last column φ."""
    X = ref_centers(grid)
    sigma = ref_sigma(game)
    means = ref_means(game, X, u_hat, w_hat)
    lead = means.shape[:-1]
    cells = np.ones(lead + (1,))
    inside = np.ones(lead)
    for k in range(means.shape[-1]):
        e = ref_edges(grid, k)
        mass = interval_mass(e[:-1], e[1:], means[..., k, None], sigma[k])      # (..., n_k)
        cells = (cells[..., :, None] * mass[..., None, :]).reshape(lead + (-1,))
        inside = inside * interval_mass(e[0], e[-1], means[..., k], sigma[k])
    return np.concatenate([cells, (1.0 - inside)[..., None]], axis=-1)


def ref_kernel_of(ab) -> np.ndarray:
    """:func:`ref_kernel` for the inputs of an :class:`~repro.core.abstraction.Abstraction`."""
    return ref_kernel(ab.game, ab.grid, ab.u_hat, ab.w_hat)


# ----------------------------------------------------------------------------- the operator at δ = 0
def ref_operator_tables(T: np.ndarray, centers_y: np.ndarray, spec, eps: float):
    """The operator of Section 5 at δ = 0 by plain loops, keeping every step's table.

    ``T`` is a dense kernel (n_x, n_u, n_w, n_x + 1).  Robust satisfaction:
    V ← max_û min_ŵ Σ V_eff T̂ with V_eff the min over Q'_ε; worst-case violation:
    V ← min_û max_ŵ with the max over Q'_ε; V = 1 on F, φ goes to φ with the
    letter ``spec.sink_letter``.  At δ = 0 the paper's operator and the sound one
    coincide.

    Returns ``(V, tables)``: V_H over the cells and φ, shape (|Q|, n_x + 1), and
    ``tables[k][q, x̂, û, ŵ]``, the value of (û, ŵ) at time k (k = 0 first).
    """
    n_x, n_u, n_w, _ = T.shape
    dfa, lab = spec.dfa, spec.labelling
    nq = dfa.n_states
    sat = spec.problem == "satisfaction"
    acc = set(int(q) for q in dfa.accepting)
    succ = []
    for j in range(n_x + 1):
        if j == n_x:
            letters = [int(spec.sink_letter)]
        else:
            near = lab.letters_near(np.atleast_1d(centers_y[j]), eps)
            letters = [a for a in range(len(lab.letters)) if near[a]]
        succ.append([{int(dfa.delta[q, a]) for a in letters} for q in range(nq)])
    V = np.zeros((nq, n_x + 1))
    for q in acc:
        V[q] = 1.0
    tables = []
    for _ in range(spec.horizon):
        table = np.full((nq, n_x, n_u, n_w), np.nan)
        Vn = np.zeros_like(V)
        for q in range(nq):
            if q in acc:
                Vn[q] = 1.0
                continue
            eff = np.array([(min if sat else max)(V[p, j] for p in succ[j][q]) for j in range(n_x + 1)])
            table[q] = T @ eff
            inner = table[q].min(axis=2) if sat else table[q].max(axis=2)
            Vn[q, :n_x] = inner.max(axis=1) if sat else inner.min(axis=1)
            Vn[q, n_x] = eff[n_x]
        tables.insert(0, table)
        V = Vn
    return V, tables
