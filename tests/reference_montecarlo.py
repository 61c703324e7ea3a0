"""The Monte Carlo block kernel of commit 0fd880c, pinned verbatim (issue 25).

``_simulate_block_kernel`` and the compiled helpers it calls, copied unchanged from
``src/repro/controller.py`` at 0fd880c (realisation-outer loop: one trajectory after another).
``tests/test_montecarlo_kernel.py`` runs it beside the current kernel on the same stream blocks
and compares every output array exactly, so that a faster kernel must reproduce the old results
bit for bit.  It reads the same typed tables (``Dynamics``, ``Interface``, ``Tables``) and the
greedy adversary's interval probability ``_gauss_interval`` from the package (pinned to its first,
two-sided formula by ``tests/test_adversaries_exact.py``); Player II's greedy choice is the
full scan of every candidate as it was at 0fd880c, copied here, since the package's
``greedy_choice`` skips the candidates that cannot win.  Nothing else is shared with the code
under test.
"""

# ruff: noqa
from __future__ import annotations

import math

import numba
import numpy as np

from repro.core.adversaries import _gauss_interval


@numba.njit(cache=True)
def greedy_choice(mu_y, q, tables):  # pragma: no cover - compiled
    """Index of the candidate whose predicted outputs ``mu_y[c]`` (n_c, q) maximise the one-step risk."""
    best = 0
    best_r = -1.0
    best_d = np.inf
    for c in range(mu_y.shape[0]):
        risk = 0.0
        dist = np.inf
        for t in range(tables.bad_n[q]):
            pr = 1.0
            d2 = 0.0
            for j in range(mu_y.shape[1]):
                lo = tables.bad_lo[q, t, j]
                hi = tables.bad_hi[q, t, j]
                m = mu_y[c, j]
                pr *= _gauss_interval(m, tables.sig_y[j], lo, hi)
                if m < lo:
                    d2 += (lo - m) ** 2
                elif m > hi:
                    d2 += (m - hi) ** 2
            risk += pr
            dd = math.sqrt(d2)
            if dd < dist:
                dist = dd
        if risk > best_r or (risk == best_r and dist < best_d):
            best = c
            best_r = risk
            best_d = dist
    return best


# ----------------------------------------------------------------------------
# compiled scalar helpers
# ----------------------------------------------------------------------------
@numba.njit(cache=True, inline="always")
def _phi(code, z):  # pragma: no cover - compiled
    if code == 0:
        return 0.0
    if code == 1:
        return math.sin(z)
    return math.tanh(z)


@numba.njit(cache=True)
def _slope(code, fx, fpx, fe, b_lo, b_hi):  # pragma: no cover - compiled
    """b(x, x̂) = (φ(Fx) − φ(FPx̂)) / F(x − Px̂) of (4.15), clamped to [b_lo, b_hi].

    The proof of Theorem 4.3 needs the mean-value slope b ∈ [b_lo, b_hi] with
    φ(Fx) − φ(FPx̂) = b·F(x − Px̂).  As a quotient of differences it loses every digit when
    F(x − Px̂) is small (both φ values are rounded, the difference is not: for
    |F(x − Px̂)| ~ 1e-17 the quotient can be anything).  So it is computed from product forms
    that need no cancellation, with fe = F(x − Px̂) summed directly:
    sin a − sin c = 2 cos((a + c)/2) sin((a − c)/2), i.e. b = cos((a + c)/2)·sin(h)/h with
    h = fe/2; tanh a − tanh c = sinh(a − c)/(cosh a · cosh c), i.e. b = (sinh(fe)/fe)/(cosh a cosh c)
    for |fe| < 1 (above, the quotient has no cancellation to speak of).  Each is within a few
    ulps of the true slope of the floats as computed; the clamp removes the last ulp outside
    [b_lo, b_hi].  What remains, (b − b_true)·BL(x − Px̂), is ~1e-16·‖BL‖ε, far below the margins
    a relation is certified with.
    """
    if code == 0 or fe == 0.0:
        return 0.0
    if code == 1:
        h = 0.5 * fe
        b = math.cos(0.5 * (fx + fpx)) * (math.sin(h) / h)
    elif abs(fe) < 1.0:
        b = (math.sinh(fe) / fe) / (math.cosh(fx) * math.cosh(fpx))
    else:
        b = (math.tanh(fx) - math.tanh(fpx)) / fe
    if b < b_lo:
        b = b_lo
    if b > b_hi:
        b = b_hi
    return b


@numba.njit(cache=True, inline="always")
def _interface(x, xh, uh, itf, F, phicode, out):  # pragma: no cover - compiled
    """out = ν(x, x̂, û) of (4.15), with the offset g_c of an affine term."""
    P, K, L, Q, Rt, G = itf.P, itf.K, itf.L, itf.Q, itf.Rt, itf.G
    s = x.shape[0]
    sh = xh.shape[0]
    m = out.shape[0]
    fe = 0.0
    fx = 0.0
    fpx = 0.0
    for i in range(s):
        px = 0.0
        for j in range(sh):
            px += P[i, j] * xh[j]
        fe += F[0, i] * (x[i] - px)
        fx += F[0, i] * x[i]
        fpx += F[0, i] * px
    phi_px = _phi(phicode, fpx)
    b = _slope(phicode, fx, fpx, fe, itf.slope[0], itf.slope[1])
    for r in range(m):
        acc = 0.0
        for i in range(s):
            px = 0.0
            for j in range(sh):
                px += P[i, j] * xh[j]
            acc += (K[r, i] + b * L[r, i]) * (x[i] - px)
        for j in range(sh):
            acc += Q[r, j] * xh[j]
        for j in range(uh.shape[0]):
            acc += Rt[r, j] * uh[j]
        acc += G[r, 0] * phi_px
        acc += itf.g_c[r]
        out[r] = acc


@numba.njit(cache=True, inline="always")
def _drift(x, u, w, dyn, out):  # pragma: no cover - compiled
    """out = A x + B u + E φ(F x) + D w + c."""
    A, B, E, F, D = dyn.A, dyn.B, dyn.E, dyn.F, dyn.D
    n = A.shape[0]
    fx = 0.0
    for j in range(x.shape[0]):
        fx += F[0, j] * x[j]
    ph = _phi(dyn.phicode, fx)
    for i in range(n):
        acc = 0.0
        for j in range(x.shape[0]):
            acc += A[i, j] * x[j]
        for j in range(u.shape[0]):
            acc += B[i, j] * u[j]
        acc += E[i, 0] * ph
        for j in range(w.shape[0]):
            acc += D[i, j] * w[j]
        acc += dyn.c[i]
        out[i] = acc


@numba.njit(cache=True, inline="always")
def _locate(p, lo, hi, eta, shape):  # pragma: no cover - compiled
    """Flat cell index of p or -1 (the rule of UniformGrid.locate)."""
    flat = 0
    for j in range(p.shape[0]):
        if p[j] == hi[j]:
            idx = shape[j] - 1
        else:
            v = math.floor((p[j] - lo[j]) / eta[j])
            if not (v >= 0 and v < shape[j]):
                return -1
            idx = int(v)
        flat = flat * shape[j] + idx
    return flat


@numba.njit(cache=True, inline="always")
def _label(y, blo, bhi, bloc, bhic, bletter, fallback):  # pragma: no cover - compiled
    """Letter of the output y: the first box that contains it."""
    for b in range(blo.shape[0]):
        ok = True
        for j in range(y.shape[0]):
            v = y[j]
            if bloc[b, j]:
                if not v >= blo[b, j]:
                    ok = False
                    break
            else:
                if not v > blo[b, j]:
                    ok = False
                    break
            if bhic[b, j]:
                if not v <= bhi[b, j]:
                    ok = False
                    break
            else:
                if not v < bhi[b, j]:
                    ok = False
                    break
        if ok:
            return bletter[b]
    return fallback


@numba.njit(cache=True, inline="always")
def _nearest(points, w):  # pragma: no cover - compiled
    """Index of the point nearest to w (Π_w; the first on ties)."""
    best = 0
    bd = np.inf
    for i in range(points.shape[0]):
        d = 0.0
        for j in range(w.shape[0]):
            t = points[i, j] - w[j]
            d += t * t
        if d < bd:
            bd = d
            best = i
    return best


@numba.njit(cache=True, inline="always")
def _mdist(x, xh, P, M):  # pragma: no cover - compiled
    """‖x − P x̂‖_M."""
    s = x.shape[0]
    tot = 0.0
    for i in range(s):
        ei = x[i]
        for l in range(xh.shape[0]):
            ei -= P[i, l] * xh[l]
        for j in range(s):
            ej = x[j]
            for l in range(xh.shape[0]):
                ej -= P[j, l] * xh[l]
            tot += ei * M[i, j] * ej
    return math.sqrt(max(tot, 0.0))


# ----------------------------------------------------------------------------
# one control step and the compiled block kernel
# ----------------------------------------------------------------------------
@numba.njit(cache=True, inline="always")
def _matvec(Mat, v, out):  # pragma: no cover - compiled
    """out = Mat v."""
    for j in range(out.shape[0]):
        acc = 0.0
        for l in range(v.shape[0]):
            acc += Mat[j, l] * v[l]
        out[j] = acc


@numba.njit(cache=True, inline="always")
def _abstract_point(cell, x, centers, Pfit, xh):  # pragma: no cover - compiled
    """x̂ = centre of the cell, or the fallback x̄ = Pfit x when the cell is φ."""
    if cell >= 0:
        for j in range(xh.shape[0]):
            xh[j] = centers[cell, j]
    else:
        _matvec(Pfit, x, xh)


@numba.njit(cache=True, inline="always")
def _related(cell, x, centers, Pfit, xh, P, M, eps):  # pragma: no cover - compiled
    """(x, x̂) ∈ R with x̂ the centre of ``cell``; never at φ."""
    if cell < 0:
        return False
    _abstract_point(cell, x, centers, Pfit, xh)
    return _mdist(x, xh, P, M) <= eps


@numba.njit(cache=True, inline="always")
def _input_fault(u, u_lo, u_hi):  # pragma: no cover - compiled
    for j in range(u.shape[0]):
        if u[j] < u_lo[j] - 1e-9 or u[j] > u_hi[j] + 1e-9:
            return True
    return False


@numba.njit(cache=True, inline="always")
def _track(cell, x, u, w, xn, uh, wh, xh, plant, abstract, tab, mean, vs, xhn):  # pragma: no cover - compiled
    """The coupling of Section 3: the abstract successor cell under the recovered ς."""
    if cell < 0:
        return -1
    _drift(x, u, w, plant, mean)
    for r in range(vs.shape[0]):
        acc = 0.0
        for j in range(x.shape[0]):
            acc += tab.Rpinv[r, j] * (xn[j] - mean[j])
        vs[r] = acc
    _drift(xh, uh, wh, abstract, xhn)
    Rh = abstract.R
    for j in range(xhn.shape[0]):
        acc = xhn[j]
        for r in range(vs.shape[0]):
            acc += Rh[j, r] * vs[r]
        xhn[j] = acc
    return _locate(xhn, tab.g_lo, tab.g_hi, tab.g_eta, tab.g_shape)


@numba.njit(cache=True, inline="always")
def _letter(y, tab):  # pragma: no cover - compiled
    return _label(y, tab.b_lo, tab.b_hi, tab.b_lo_closed, tab.b_hi_closed, tab.b_letter, tab.sink_letter)


@numba.njit(cache=True)
def _greedy_w(x, u, q, plant, tab, greedy, tmp, mu_y):  # pragma: no cover - compiled
    """Player II's greedy move: the predicted outputs of every candidate, then the riskiest one."""
    C = tab.C
    for c in range(greedy.cands.shape[0]):
        _drift(x, u, greedy.cands[c], plant, tmp)
        for r in range(C.shape[0]):
            acc = 0.0
            for j in range(tmp.shape[0]):
                acc += C[r, j] * tmp[j]
            mu_y[c, r] = acc
    return greedy_choice(mu_y, q, greedy)


@numba.njit(cache=True, nogil=True)
def _simulate_block_kernel(x0, cell0, q0, first_index, noise, w_unif, mode, plant, abstract, itf, tab,
                           policy, adversary, tau, accepting, greedy, n_keep,
                           hit_time, faults, phi_time, breach_count, new_breach, related_count,
                           keep_y, keep_u, keep_cell, keep_q):  # pragma: no cover - compiled
    H = noise.shape[0]
    Bn = noise.shape[1]
    d = noise.shape[2]
    s = x0.shape[0]
    sh = tab.centers.shape[1]
    m = tab.u_lo.shape[0]
    p = tab.w_lo.shape[0]
    qdim = tab.C.shape[0]
    R = plant.R
    P, M, Pfit, eps = itf.P, itf.M, itf.Pfit, itf.eps
    centers, u_hat, w_hat = tab.centers, tab.u_hat, tab.w_hat
    w_lo, w_hi = tab.w_lo, tab.w_hi
    x = np.empty(s)
    xn = np.empty(s)
    mean = np.empty(s)
    xh = np.empty(sh)
    xhn = np.empty(sh)
    u = np.empty(m)
    w = np.empty(p)
    y = np.empty(qdim)
    tmp = np.empty(s)
    mu_y = np.empty((greedy.cands.shape[0], qdim))
    vs = np.empty(tab.Rpinv.shape[0])
    for i in range(Bn):
        gi = first_index + i
        keep = gi < n_keep
        for j in range(s):
            x[j] = x0[j]
        cell = cell0
        _matvec(tab.C, x, y)
        q = tau[q0, _letter(y, tab)]
        hit_time[i] = 0 if accepting[q] else -1
        faults[i] = 0
        phi_time[i] = 0 if cell < 0 else -1
        for j in range(p):
            w[j] = w_hat[tab.w0_idx, j]
        related = _related(cell, x, centers, Pfit, xh, P, M, eps)
        if not related:
            breach_count[0] += 1
        if keep:
            for j in range(qdim):
                keep_y[i, 0, j] = y[j]
            keep_cell[i, 0] = cell
            keep_q[i, 0] = q
        for k in range(H):
            undecided = hit_time[i] < 0  # the relation matters only until F is reached
            # Player I: u = ν(x, x̂, ρ_k(x̂, q))
            _abstract_point(cell, x, centers, Pfit, xh)
            ui = policy[k, q, cell] if cell >= 0 else tab.u0_idx
            _interface(x, xh, u_hat[ui], itf, plant.F, plant.phicode, u)
            if _input_fault(u, tab.u_lo, tab.u_hi):
                faults[i] += 1
            # Player II
            if mode == 1:
                for j in range(p):
                    w[j] = w_lo[j] + (w_hi[j] - w_lo[j]) * w_unif[k, i, j]
            elif mode == 2:
                for j in range(p):
                    w[j] = w_lo[j]
            elif mode == 3:
                for j in range(p):
                    w[j] = w_hi[j]
            elif mode == 4:
                for j in range(p):
                    w[j] = w_lo[j] if gi % 2 == 0 else w_hi[j]
            elif mode == 5:
                if cell >= 0:
                    wi = adversary[k, q, cell, ui]
                    for j in range(p):
                        w[j] = w_hat[wi, j]
            elif mode == 6:
                ci = _greedy_w(x, u, q, plant, tab, greedy, tmp, mu_y)
                for j in range(p):
                    w[j] = greedy.cands[ci, j]
            else:
                for j in range(p):
                    w[j] = 0.0
            wh_i = _nearest(w_hat, w)
            # the concrete transition x' = A x + B u + E φ(F x) + D w + c + R ς
            _drift(x, u, w, plant, mean)
            for j in range(s):
                acc = mean[j]
                for r in range(d):
                    acc += R[j, r] * noise[k, i, r]
                xn[j] = acc
            # the controller's update of x̂ (coupling), q and x
            cell = _track(cell, x, u, w, xn, u_hat[ui], w_hat[wh_i], xh, plant, abstract, tab, mean, vs, xhn)
            for j in range(s):
                x[j] = xn[j]
            _matvec(tab.C, x, y)
            q = tau[q, _letter(y, tab)]
            if hit_time[i] < 0 and accepting[q]:
                hit_time[i] = k + 1
            if cell < 0 and phi_time[i] < 0:
                phi_time[i] = k + 1
            was_related = related
            related = _related(cell, x, centers, Pfit, xh, P, M, eps)
            if not related:
                breach_count[k + 1] += 1
            if was_related and undecided:
                related_count[k] += 1
                if not related and cell >= 0:  # an exit to φ is failure in the operator, not a breach
                    new_breach[k] += 1
            if keep:
                for j in range(qdim):
                    keep_y[i, k + 1, j] = y[j]
                for j in range(m):
                    keep_u[i, k, j] = u[j]
                keep_cell[i, k + 1] = cell
                keep_q[i, k + 1] = q
    return 0

