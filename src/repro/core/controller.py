"""The refined controller C̃_ρ of Definition 5.1.

Memory ``(x, x̂, q, w, ŵ)``.  At every control step k the controller

1. (k ≥ 1) updates the abstract state along the coupling of Section 3
   (eq. (3.4)): the noise realisation of the concrete step is recovered from
   the measured transition,

       R ς = x(k) − (A x + B u + E φ(F x) + D w + c)  (x, u, w at time k − 1),
       ς   = R⁺ R ς                                  (least squares; R must have full column rank),

   and the abstract successor under the *same* ς is

       x̂(k) = Π_x(Â_r x̂ + B̂_r û + Ê_r φ(F̂_r x̂) + D̂_r ŵ + ĉ_r + R̂_r ς),   ŵ = Π_w(w),

   mapped to its cell centre, or to φ when it leaves the region (φ is absorbing);
2. updates the DFA state with the concrete output, q(k) = τ(q(k−1), L(C x(k)))
   (q̄0 = τ(q0, L(C x0)));
3. outputs u(k) = ν(x(k), x̂(k), ρ_k(x̂(k), q(k))) with the interface (4.15)

       ν(x, x̂, û) = (K + b(x, x̂) L)(x − P x̂) + Q x̂ + R̃ û + G φ(F P x̂) + g_c,
       b(x, x̂)    = (φ(F x) − φ(F P x̂)) / (F (x − P x̂))   (0 when the denominator is 0).

An input outside U is a fault of the relation (Theorem 4.5, Cd.3): it is
applied as computed and counted, never clipped.

When the abstract state is φ the policy has no entry: the controller then
applies ν(x, x̄, û₀) with x̄ = (PᵀMP)⁻¹PᵀM x (the best-fitting abstract point,
Remark 4.3) and û₀ the input of Û′ nearest 0.  The formal guarantee does not
cover these steps; they are counted as relation breaches.

Two paths share the same compiled arithmetic (so they agree bit for bit):
:meth:`RefinedController.step` for a single trajectory, with its latency
measured per call, and :func:`simulate_block` for many realisations at once.  The
arrays reach the compiled code as typed tables (:class:`Dynamics`, :class:`Interface`,
:class:`Tables`), never as positional tuples.  Player II's strategies are in
:mod:`repro.core.adversaries`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numba
import numpy as np

from repro.core.adversaries import (ADVERSARY_CODES, GreedyTables, empty_greedy_tables, greedy_index, greedy_scratch,
                                    greedy_tables)
from repro.base.immutable import frozen_array, sealed_array
from repro.core.models import NONLINEARITIES
from repro.core.reduction import default_R_tilde
from repro.errors import ConfigError, DimensionError, NoiseError


class Dynamics(NamedTuple):
    """One game's noise-free successor A x + B u + E φ(F x) + D w + c, and its noise map R."""

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    F: np.ndarray
    D: np.ndarray
    c: np.ndarray
    R: np.ndarray
    phicode: int


class Interface(NamedTuple):
    """The relation and interface ν of (4.15): P, M, ε, K, L, Q, R̃, G, g_c, x̄ = Pfit x and [b_lo, b_hi]."""

    P: np.ndarray
    M: np.ndarray
    Pfit: np.ndarray
    K: np.ndarray
    L: np.ndarray
    Q: np.ndarray
    Rt: np.ndarray
    G: np.ndarray
    g_c: np.ndarray
    slope: np.ndarray      # [b_lo, b_hi], the slope bounds of φ the relation was verified for
    eps: float


class Tables(NamedTuple):
    """Everything else the closed loop reads: C, R⁺, the boxes U and W, Û′, Ŵ, the grid, the labels."""

    C: np.ndarray
    Rpinv: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    w_lo: np.ndarray
    w_hi: np.ndarray
    u_hat: np.ndarray
    w_hat: np.ndarray
    centers: np.ndarray
    u0_idx: int
    w0_idx: int
    g_lo: np.ndarray
    g_hi: np.ndarray
    g_eta: np.ndarray
    g_shape: np.ndarray
    b_lo: np.ndarray
    b_hi: np.ndarray
    b_lo_closed: np.ndarray
    b_hi_closed: np.ndarray
    b_letter: np.ndarray
    sink_letter: int

#: Tolerance of the input-constraint check u ∈ U (absolute, per coordinate).
INPUT_TOL = 1e-9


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


@numba.njit(cache=True, error_model="numpy", inline="always")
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
    a relation is certified with.  (For the smallest subnormal fe, h = fe/2 rounds to 0 and
    sin(h)/h is taken as its limit 1.  The numpy error model lets no division raise, so that a
    caller's loop carries no exception path.)
    """
    if code == 0 or fe == 0.0:
        return 0.0
    if code == 1:
        h = 0.5 * fe
        b = math.cos(0.5 * (fx + fpx)) * ((math.sin(h) / h) if h != 0.0 else 1.0)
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
    _nu(x, xh, uh, itf.P, itf.K, itf.L, itf.Q, itf.Rt, itf.G, itf.g_c, itf.slope, F, phicode, out)


@numba.njit(cache=True, inline="always")
def _nu(x, xh, uh, P, K, L, Q, Rt, G, g_c, slope, F, phicode, out):  # pragma: no cover - compiled
    """:func:`_interface` on the arrays themselves (the block kernel hoists them out of its loops)."""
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
    b = _slope(phicode, fx, fpx, fe, slope[0], slope[1])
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
        acc += g_c[r]
        out[r] = acc


@numba.njit(cache=True, inline="always")
def _drift(x, u, w, dyn, out):  # pragma: no cover - compiled
    """out = A x + B u + E φ(F x) + D w + c."""
    _mean(x, u, w, dyn.A, dyn.B, dyn.E, dyn.F, dyn.D, dyn.c, dyn.phicode, out)


@numba.njit(cache=True, inline="always")
def _mean(x, u, w, A, B, E, F, D, c, phicode, out):  # pragma: no cover - compiled
    """:func:`_drift` on the arrays themselves: :func:`_mean_prefix`, then :func:`_mean_finish`."""
    _mean_prefix(x, u, A, B, E, F, phicode, out)
    _mean_finish(out, w, D, c, out)


@numba.njit(cache=True, inline="always")
def _mean_prefix(x, u, A, B, E, F, phicode, out):  # pragma: no cover - compiled
    """out = A x + B u + E φ(F x), summed in this order (the part of the drift before D w)."""
    fx = 0.0
    for j in range(x.shape[0]):
        fx += F[0, j] * x[j]
    ph = _phi(phicode, fx)
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(x.shape[0]):
            acc += A[i, j] * x[j]
        for j in range(u.shape[0]):
            acc += B[i, j] * u[j]
        acc += E[i, 0] * ph
        out[i] = acc


@numba.njit(cache=True, inline="always")
def _mean_finish(pre, w, D, c, out):  # pragma: no cover - compiled
    """out = pre + D w + c, continuing :func:`_mean_prefix`'s sum (``out`` may be ``pre``)."""
    for i in range(pre.shape[0]):
        acc = pre[i]
        for j in range(w.shape[0]):
            acc += D[i, j] * w[j]
        acc += c[i]
        out[i] = acc


@numba.njit(cache=True, inline="always")
def _locate(p, lo, hi, eta, shape):  # pragma: no cover - compiled
    """Flat cell index of p or -1 (the rule of UniformGrid.locate)."""
    # one exit only: an early return in an inlined helper keeps reference counts in the caller's loop
    flat = 0
    outside = False
    for j in range(p.shape[0]):
        if not outside:
            if p[j] == hi[j]:
                idx = shape[j] - 1
            else:
                v = math.floor((p[j] - lo[j]) / eta[j])
                if not (v >= 0 and v < shape[j]):
                    outside = True
                    idx = 0
                else:
                    idx = int(v)
            flat = flat * shape[j] + idx
    return -1 if outside else flat


@numba.njit(cache=True, inline="always")
def _label(y, blo, bhi, bloc, bhic, bletter, fallback):  # pragma: no cover - compiled
    """Letter of the output y: the first box that contains it.

    Written without ``break`` or an early return, as :func:`_locate`: an inlined loop with several
    exits keeps its reference counts inside the caller's loop.
    """
    letter = fallback
    found = False
    for b in range(blo.shape[0]):
        if not found:
            ok = True
            for j in range(y.shape[0]):
                if ok:
                    v = y[j]
                    if bloc[b, j]:
                        ok = v >= blo[b, j]
                    else:
                        ok = v > blo[b, j]
                    if ok:
                        if bhic[b, j]:
                            ok = v <= bhi[b, j]
                        else:
                            ok = v < bhi[b, j]
            if ok:
                letter = bletter[b]
                found = True
    return letter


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
    """u ∉ U (up to ``INPUT_TOL``); no early return, so that the inlined loop keeps no reference counts."""
    bad = False
    for j in range(u.shape[0]):
        if u[j] < u_lo[j] - 1e-9 or u[j] > u_hi[j] + 1e-9:
            bad = True
    return bad


@numba.njit(cache=True, inline="always")
def _track(cell, x, u, w, xn, uh, wh, xh, plant, abstract, tab, mean, vs, xhn):  # pragma: no cover - compiled
    """The coupling of Section 3: the abstract successor cell under the recovered ς."""
    if cell < 0:
        return -1
    _drift(x, u, w, plant, mean)
    ab = abstract
    return _successor(x, xn, mean, uh, wh, xh, tab.Rpinv, ab.A, ab.B, ab.E, ab.F, ab.D, ab.c, ab.R, ab.phicode,
                      tab.g_lo, tab.g_hi, tab.g_eta, tab.g_shape, vs, xhn)


@numba.njit(cache=True, inline="always")
def _successor(x, xn, mean, uh, wh, xh, Rpinv, Ah, Bh, Eh, Fh, Dh, ch, Rh, phicode, g_lo, g_hi, g_eta, g_shape,
               vs, xhn):  # pragma: no cover - compiled
    """The abstract successor cell of x̂ under ς = R⁺(x' − mean), mean = A x + B u + E φ(F x) + D w + c.

    ς = R⁺(x' − mean) (``Rpinv``), then Â x̂ + B̂ û + Ê φ(F̂ x̂) + D̂ ŵ + ĉ + R̂ ς located on the grid
    (−1 = φ); the abstract game's arrays are passed one by one.
    """
    for r in range(vs.shape[0]):
        acc = 0.0
        for j in range(x.shape[0]):
            acc += Rpinv[r, j] * (xn[j] - mean[j])
        vs[r] = acc
    _mean(xh, uh, wh, Ah, Bh, Eh, Fh, Dh, ch, phicode, xhn)
    for j in range(xhn.shape[0]):
        acc = xhn[j]
        for r in range(vs.shape[0]):
            acc += Rh[j, r] * vs[r]
        xhn[j] = acc
    return _locate(xhn, g_lo, g_hi, g_eta, g_shape)


@numba.njit(cache=True, inline="always")
def _letter(y, tab):  # pragma: no cover - compiled
    return _label(y, tab.b_lo, tab.b_hi, tab.b_lo_closed, tab.b_hi_closed, tab.b_letter, tab.sink_letter)


@numba.njit(cache=True, inline="always")
def _greedy_w(x, u, q, A, B, E, F, D, c, phicode, C, cands, bad_lo, bad_hi, bad_n, sig_y, inv_r2, g, lb, risks,
              dists, done, tmp, mu_y, pre):  # pragma: no cover - compiled
    """Player II's greedy move: the predicted outputs of every candidate, then the riskiest one.

    The drift A x + B u + E φ(F x) + D w + c of each candidate w is :func:`_mean`'s sum; its part
    before D w (the same for every candidate, φ included) is summed once into ``pre``, which
    leaves every sum bit for bit as it was; the rest is :func:`_mean_finish` written out on the
    row ``cands[k]`` (a row view in the loop would keep reference counts).  The arrays are the
    fields of the plant, the greedy tables and their scratch, bound once by the kernel.
    """
    _mean_prefix(x, u, A, B, E, F, phicode, pre)
    for k in range(cands.shape[0]):
        for i in range(pre.shape[0]):
            acc = pre[i]
            for j in range(cands.shape[1]):
                acc += D[i, j] * cands[k, j]
            acc += c[i]
            tmp[i] = acc
        for r in range(C.shape[0]):
            acc = 0.0
            for j in range(tmp.shape[0]):
                acc += C[r, j] * tmp[j]
            mu_y[k, r] = acc
    return greedy_index(mu_y, q, bad_lo, bad_hi, bad_n, sig_y, inv_r2, g, lb, risks, dists, done)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _simulate_block_kernel(x0, cell0, q0, first_index, noise, w_unif, mode, plant, abstract, itf, tab,
                           policy, adversary, tau, accepting, greedy, n_keep,
                           hit_time, faults, phi_time, breach_count, new_breach, related_count,
                           keep_y, keep_u, keep_cell, keep_q):  # pragma: no cover - compiled
    """B realisations of the closed loop over H steps, time outermost.

    Every realisation performs the same floating-point operations, in the same order, as when
    the realisations ran one after another (the pinned copy ``tests/reference_montecarlo.py``):
    only the loop order differs.  With the time step outermost, the draws ``noise[k]`` and
    ``w_unif[k]`` are read contiguously and the slices ``policy[k]`` / ``adversary[k]`` stay in
    cache for the whole block, instead of one cache (and TLB) miss per table per step.  The state
    of each realisation (x, the cell of x̂, q, w, related) lives in per-block arrays between steps;
    the concrete mean A x + B u + E φ(F x) + D w + c is computed once per step and shared by the
    transition and the recovery of ς (it was computed twice, with the same operands).
    """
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
    pre = np.empty(s)
    if greedy is not None:      # (greedy is None: numba compiles the kernel without the greedy adversary's code)
        mu_y = np.empty((greedy.cands.shape[0], qdim))
        gwork = greedy_scratch(greedy, greedy.cands.shape[0])
        cands, bad_lo, bad_hi, bad_n, sig_y = greedy.cands, greedy.bad_lo, greedy.bad_hi, greedy.bad_n, greedy.sig_y
        inv_r2, g_g, g_l, g_risk, g_dist, g_done = gwork.inv_r2, gwork.g, gwork.l, gwork.risk, gwork.dist, gwork.done
    vs = np.empty(tab.Rpinv.shape[0])
    # the state of every realisation between two steps
    X = np.empty((Bn, s))
    Wst = np.empty((Bn, p))
    cells = np.empty(Bn, np.int64)
    qs = np.empty(Bn, np.int64)
    rel = np.empty(Bn, np.bool_)
    mh = u_hat.shape[1]
    uh = np.empty(mh)
    wh = np.empty(p)
    u0_idx = tab.u0_idx
    F = plant.F
    phicode = plant.phicode
    A, B, E, D, c = plant.A, plant.B, plant.E, plant.D, plant.c
    iP, iK, iL, iQ, iRt, iG, ig_c, islope = itf.P, itf.K, itf.L, itf.Q, itf.Rt, itf.G, itf.g_c, itf.slope
    Rpinv, g_lo, g_hi, g_eta, g_shape = tab.Rpinv, tab.g_lo, tab.g_hi, tab.g_eta, tab.g_shape
    Ah, Bh, Eh, Fh, Dh, ch, Rh, phih = (abstract.A, abstract.B, abstract.E, abstract.F, abstract.D, abstract.c,
                                        abstract.R, abstract.phicode)
    C, u_lo, u_hi = tab.C, tab.u_lo, tab.u_hi
    blo, bhi, bloc, bhic, blet, sink = (tab.b_lo, tab.b_hi, tab.b_lo_closed, tab.b_hi_closed, tab.b_letter,
                                        tab.sink_letter)
    nk = max(0, min(Bn, n_keep - first_index))      # realisations i < nk are kept
    for i in range(Bn):
        for j in range(s):
            x[j] = x0[j]
        cell = cell0
        _matvec(tab.C, x, y)
        q = tau[q0, _letter(y, tab)]
        hit_time[i] = 0 if accepting[q] else -1
        faults[i] = 0
        phi_time[i] = 0 if cell < 0 else -1
        for j in range(p):
            Wst[i, j] = w_hat[tab.w0_idx, j]
        related = _related(cell, x, centers, Pfit, xh, P, M, eps)
        if not related:
            breach_count[0] += 1
        if i < nk:
            for j in range(qdim):
                keep_y[i, 0, j] = y[j]
            keep_cell[i, 0] = cell
            keep_q[i, 0] = q
        for j in range(s):
            X[i, j] = x[j]
        cells[i] = cell
        qs[i] = q
        rel[i] = related
    for k in range(H):
        pol_k = policy[k]
        for i in range(Bn):
            for j in range(s):
                x[j] = X[i, j]
            for j in range(p):
                w[j] = Wst[i, j]
            cell = cells[i]
            q = qs[i]
            related = rel[i]
            gi = first_index + i
            undecided = hit_time[i] < 0  # the relation matters only until F is reached
            # Player I: u = ν(x, x̂, ρ_k(x̂, q))
            # (_abstract_point written out: a helper with a branch keeps reference counts in the loop)
            if cell >= 0:
                for j in range(sh):
                    xh[j] = centers[cell, j]
                ui = pol_k[q, cell]
            else:
                for j in range(sh):
                    acc = 0.0
                    for r in range(s):
                        acc += Pfit[j, r] * x[r]
                    xh[j] = acc
                ui = u0_idx
            for j in range(mh):
                uh[j] = u_hat[ui, j]
            _nu(x, xh, uh, iP, iK, iL, iQ, iRt, iG, ig_c, islope, F, phicode, u)
            fault = False                     # _input_fault written out
            for j in range(m):
                if u[j] < u_lo[j] - 1e-9 or u[j] > u_hi[j] + 1e-9:
                    fault = True
            if fault:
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
                if greedy is not None:
                    ci = _greedy_w(x, u, q, A, B, E, F, D, c, phicode, C, cands, bad_lo, bad_hi, bad_n, sig_y, inv_r2,
                                   g_g, g_l, g_risk, g_dist, g_done, tmp, mu_y, pre)
                    for j in range(p):
                        w[j] = cands[ci, j]
            else:
                for j in range(p):
                    w[j] = 0.0
            # the concrete transition x' = A x + B u + E φ(F x) + D w + c + R ς
            _mean(x, u, w, A, B, E, F, D, c, phicode, mean)
            for j in range(s):
                acc = mean[j]
                for r in range(d):
                    acc += R[j, r] * noise[k, i, r]
                xn[j] = acc
            # the controller's update of x̂ (coupling), q and x
            if cell >= 0:
                wh_i = _nearest(w_hat, w)
                for j in range(p):
                    wh[j] = w_hat[wh_i, j]
                cell = _successor(x, xn, mean, uh, wh, xh, Rpinv, Ah, Bh, Eh, Fh, Dh, ch, Rh, phih,
                                  g_lo, g_hi, g_eta, g_shape, vs, xhn)
            for j in range(s):
                x[j] = xn[j]
            _matvec(C, x, y)
            q = tau[q, _label(y, blo, bhi, bloc, bhic, blet, sink)]
            if hit_time[i] < 0 and accepting[q]:
                hit_time[i] = k + 1
            if cell < 0 and phi_time[i] < 0:
                phi_time[i] = k + 1
            was_related = related
            related = False                   # _related written out, as above
            if cell >= 0:
                for j in range(sh):
                    xh[j] = centers[cell, j]
                related = _mdist(x, xh, P, M) <= eps
            if not related:
                breach_count[k + 1] += 1
            if was_related and undecided:
                related_count[k] += 1
                if not related and cell >= 0:  # an exit to φ is failure in the operator, not a breach
                    new_breach[k] += 1
            if i < nk:
                for j in range(qdim):
                    keep_y[i, k + 1, j] = y[j]
                for j in range(m):
                    keep_u[i, k, j] = u[j]
                keep_cell[i, k + 1] = cell
                keep_q[i, k + 1] = q
            for j in range(s):
                X[i, j] = x[j]
            for j in range(p):
                Wst[i, j] = w[j]
            cells[i] = cell
            qs[i] = q
            rel[i] = related
    return 0


@numba.njit(cache=True)
def _step_kernel(k, first, cell, q, x_prev, u_prev, ui_prev, w_prev, x, plant, abstract, itf, tab,
                 policy, tau, u_out):  # pragma: no cover - compiled
    """One call of C̃_ρ: memory update with (x(k), w(k−1)), then u(k).  Returns (cell, q, ui)."""
    s = x.shape[0]
    sh = tab.centers.shape[1]
    xh = np.empty(sh)
    y = np.empty(tab.C.shape[0])
    if not first:
        mean = np.empty(s)
        xhn = np.empty(sh)
        vs = np.empty(tab.Rpinv.shape[0])
        _abstract_point(cell, x_prev, tab.centers, itf.Pfit, xh)
        wh_i = _nearest(tab.w_hat, w_prev)
        cell = _track(cell, x_prev, u_prev, w_prev, x, tab.u_hat[ui_prev], tab.w_hat[wh_i], xh,
                      plant, abstract, tab, mean, vs, xhn)
    _matvec(tab.C, x, y)
    q = tau[q, _letter(y, tab)]
    _abstract_point(cell, x, tab.centers, itf.Pfit, xh)
    ui = policy[k, q, cell] if cell >= 0 else tab.u0_idx
    _interface(x, xh, tab.u_hat[ui], itf, plant.F, plant.phicode, u_out)
    return cell, q, ui


# ----------------------------------------------------------------------------
# Python side
# ----------------------------------------------------------------------------
def _f2(a, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(rows if rows is not None else -1, -1 if rows is not None else 1)
    if rows is not None and cols is not None and arr.shape != (rows, cols):
        arr = arr.reshape(rows, cols)
    return np.ascontiguousarray(arr)


def _dynamics(game, phicode: int) -> Dynamics:
    """The compiled kernels' view of a game's drift and noise."""
    c = np.ascontiguousarray
    return Dynamics(A=c(game.A), B=c(game.B), E=c(game.E), F=c(game.F), D=c(game.D),
                    c=c(np.ravel(game.c), dtype=float), R=c(game.R), phicode=int(phicode))


def labelling_boxes(labelling) -> tuple:
    """The labelling as flat box arrays ``(lo, hi, lo_closed, hi_closed, letter)`` for the kernels."""
    lo, hi, loc, hic, letter = [], [], [], [], []
    for a, regions in enumerate(labelling.regions):
        for reg in regions:
            lo.append([s.lo for s in reg.sides])
            hi.append([s.hi for s in reg.sides])
            loc.append([s.lo_closed for s in reg.sides])
            hic.append([s.hi_closed for s in reg.sides])
            letter.append(a)
    q = labelling.q
    return (np.asarray(lo, float).reshape(-1, q), np.asarray(hi, float).reshape(-1, q),
            np.asarray(loc, bool).reshape(-1, q), np.asarray(hic, bool).reshape(-1, q),
            np.asarray(letter, np.int64))


@dataclass
class BlockResult:
    """What :meth:`RefinedController.simulate_block` returns for B realisations.

    ``hit_time[i]``: first k ≤ H with q(k) ∈ F, or −1; ``faults[i]``: steps with
    u ∉ U; ``phi_time[i]``: first k with x̂(k) = φ, or −1; ``breach_count[k]``:
    realisations with (x(k), x̂(k)) ∉ R; ``related_count[k]`` / ``new_breach[k]``:
    transitions k → k+1 taken before F is reached that start related / start related
    and end unrelated with x̂(k+1) ≠ φ (an exit to φ counts as failure in the operator and
    is reported by ``phi_time``);
    ``keep_*``: the kept sample trajectories (outputs, inputs, cells, DFA states).
    """

    hit_time: np.ndarray
    faults: np.ndarray
    phi_time: np.ndarray
    breach_count: np.ndarray
    new_breach: np.ndarray
    related_count: np.ndarray
    keep_y: np.ndarray
    keep_u: np.ndarray
    keep_cell: np.ndarray
    keep_q: np.ndarray


class RefinedController:
    """The controller C̃_ρ of Definition 5.1 for a game, its abstraction and a synthesised policy.

    Parameters
    ----------
    game
        The concrete game D (A, B, E, F, D, R, C, U, W).
    abstraction
        The finite abstraction of the (reduced) game D̂_r: grid, Û′, Ŵ.
    spec
        The property (DFA, labelling, horizon).
    relation
        M, ε, δ, K, L (None for linear games) and R̃ (None: the default of Remark 4.3).
    synthesis
        The :class:`~repro.core.synthesis.SynthesisResult` with the policy ρ (and λ* for ``worst_case``).
    reduction
        Anything with attributes ``P``, ``G``, ``Q`` (a :class:`~repro.core.reduction.Reduction`), or
        None for no reduction (P = I, G = Q = 0).
    R_tilde
        Overrides ``relation.R_tilde``.

    Raises
    ------
    NoiseError
        When R has no full column rank, so ς cannot be recovered from a transition.
    DimensionError
        When the matrices do not fit together.
    """

    def __init__(self, game, abstraction, spec, relation, synthesis, reduction=None, *,
                 R_tilde=None):
        self.game, self.abstraction, self.spec = game, abstraction, spec
        self.relation, self.synthesis = relation, synthesis
        gr = abstraction.game
        s, m, p, d = game.s, game.m, game.p, game.d
        sh = gr.s
        if reduction is None:
            P, G, Q, g_c = np.eye(s), np.zeros((m, 1)), np.zeros((m, sh)), np.zeros(m)
        else:
            P, G, Q = reduction.P, reduction.G, reduction.Q
            g_c = np.ravel(reduction.g_c)
        P = _f2(P, s, sh)
        G = _f2(G, m, 1)
        Q = _f2(Q, m, sh)
        if P.shape != (s, sh):
            raise DimensionError(f"P has shape {P.shape}, expected ({s}, {sh})", key="reduction.P")
        if gr.R.shape[1] != d:
            raise DimensionError(f"R̂_r has {gr.R.shape[1]} noise columns, R has {d}: the coupling "
                                 "feeds the same ς to both", key="reduction.R_r")
        if abstraction.w_hat.shape[1] != p:
            raise DimensionError(f"Ŵ has dimension {abstraction.w_hat.shape[1]}, W has {p}: Π_w needs "
                                 "the same space", key="abstraction.w")
        if np.linalg.matrix_rank(game.R) < d:
            raise NoiseError(f"R of shape {game.R.shape} has no full column rank, so the noise ς "
                             "cannot be recovered from the concrete transition (the coupling of "
                             "Section 3 needs it)", key="model.R",
                             fix="drop the dependent columns of R (an equivalent noise model)")
        Rt = relation.R_tilde if R_tilde is None else R_tilde
        m_hat = abstraction.u_hat.shape[1]
        if Rt is None:
            Rt = default_R_tilde(game.B, P, gr.B)
        Rt = _f2(Rt, m, m_hat)
        K = _f2(relation.K, m, s)
        L = np.zeros((m, s)) if relation.L is None else _f2(relation.L, m, s)
        M = _f2(relation.M, s, s)
        Pfit = np.linalg.solve(P.T @ M @ P, P.T @ M)
        self.P, self.G, self.Q, self.R_tilde, self.K, self.L, self.M = P, G, Q, Rt, K, L, M
        if game.nonlinearity not in NONLINEARITIES:
            raise ConfigError(f"the controller does not know the nonlinearity {game.nonlinearity!r}",
                              key="model.nonlinearity")
        u_hat = np.ascontiguousarray(abstraction.u_hat, float)
        w_hat = np.ascontiguousarray(abstraction.w_hat, float)
        self.u0_idx = int(np.argmin(np.linalg.norm(u_hat, axis=1)))
        self.w0_idx = int(np.argmin(np.linalg.norm(w_hat, axis=1)))
        c = np.ascontiguousarray
        code = int(NONLINEARITIES[game.nonlinearity].code)
        self._plant = _dynamics(game, code)
        self._abstract = _dynamics(gr, code)
        self._itf = Interface(P=c(P), M=c(M), Pfit=c(Pfit), K=c(K), L=c(L), Q=c(Q), Rt=c(Rt), G=c(G),
                              g_c=c(g_c, dtype=float), slope=c(game.slope_bounds, dtype=float),
                              eps=float(relation.epsilon))
        grid = abstraction.grid
        blo, bhi, bloc, bhic, bletter = labelling_boxes(spec.labelling)
        self._tab = Tables(C=c(game.C), Rpinv=c(np.linalg.pinv(game.R)), u_lo=c(game.U.lo), u_hi=c(game.U.hi),
                           w_lo=c(game.W.lo), w_hi=c(game.W.hi), u_hat=u_hat, w_hat=w_hat,
                           centers=c(abstraction.centers, dtype=float), u0_idx=self.u0_idx, w0_idx=self.w0_idx,
                           g_lo=c(grid.box.lo), g_hi=c(grid.box.hi), g_eta=c(grid.eta),
                           g_shape=np.asarray(grid.shape, np.int64), b_lo=blo, b_hi=bhi, b_lo_closed=bloc,
                           b_hi_closed=bhic, b_letter=bletter, sink_letter=int(spec.sink_letter))
        self._tau = np.ascontiguousarray(spec.dfa.delta, np.int64)
        self._accepting = spec.dfa.accepting_mask()
        self.policy = sealed_array(np.ascontiguousarray(synthesis.policy))    # read-only, as numba types it
        if self.policy.shape[0] < spec.horizon:
            raise DimensionError(f"the policy has {self.policy.shape[0]} steps, the horizon is "
                                 f"{spec.horizon}", key="spec.horizon")
        expected = (spec.dfa.n_states, abstraction.grid.size)
        if self.policy.shape[1:] != expected:
            raise DimensionError(f"the policy has shape {self.policy.shape}, expected (H, {expected[0]}, "
                                 f"{expected[1]}) for this spec and grid", key="synthesis")
        if self.policy.size and (self.policy.min() < 0 or self.policy.max() >= u_hat.shape[0]):
            raise DimensionError(f"the policy holds input indices outside Û′ (|Û′| = {u_hat.shape[0]}): it "
                                 "was synthesised for another abstraction", key="synthesis",
                                 fix="re-synthesise (a stale cache entry would be a bug: please report it)")
        adv = synthesis.adversary
        if adv is not None and adv.size and (adv.shape[1:] != (*expected, u_hat.shape[0])
                                             or adv.min() < 0 or adv.max() >= w_hat.shape[0]):
            raise DimensionError("the adversary table λ* does not fit Ŵ and Û′ of this abstraction",
                                 key="synthesis")
        self._greedy: GreedyTables | None = None
        self.reset_stats()
        self._state: dict[str, Any] | None = None

    # ------------------------------------------------------------------ helpers
    @property
    def horizon(self) -> int:
        """H."""
        return int(self.spec.horizon)

    def reset_stats(self) -> None:
        """Clear the latency record."""
        self.latencies: list[float] = []

    def initial_cell(self, x0) -> int:
        """The cell of x̂0 = Π_x((PᵀMP)⁻¹PᵀM x0) (Remark 4.3), −1 for φ."""
        xb = self._itf.Pfit @ np.asarray(x0, float)
        return int(self.abstraction.grid.locate(xb)[0])

    def interface(self, x, x_hat, u_hat) -> np.ndarray:
        """ν(x, x̂, û) of (4.15) for one point (x̂ and û as vectors)."""
        out = np.empty(self.game.m)
        _interface(np.ascontiguousarray(x, float), np.ascontiguousarray(x_hat, float),
                   np.ascontiguousarray(u_hat, float), self._itf, self._plant.F, self._plant.phicode, out)
        return out

    def label(self, y) -> int:
        """L(y) with the compiled labelling (same as ``spec.labelling.label``)."""
        return int(_letter(np.atleast_1d(np.asarray(y, float)), self._tab))

    def related(self, x, cell: int) -> bool:
        """(x, x̂) ∈ R, i.e. ‖x − P x̂‖_M ≤ ε (False for φ)."""
        if cell < 0:
            return False
        return bool(_mdist(np.asarray(x, float), self.abstraction.centers[cell], self.P, self.M)
                    <= self.relation.epsilon)

    # ------------------------------------------------------------ single path
    def reset(self, x0, cell0: int | None = None) -> None:
        """Start a trajectory at x0 with x̂0 in ``cell0`` (default: :meth:`initial_cell`)."""
        x0 = np.ascontiguousarray(x0, dtype=float).reshape(self.game.s)
        cell = self.initial_cell(x0) if cell0 is None else int(cell0)
        self._state = self._memory(x0, cell)
        self.latencies = []

    def _memory(self, x0: np.ndarray, cell: int) -> dict[str, Any]:
        """The controller's memory before its first step: x0, the cell of x̂0, q0, û0, u = 0, no faults."""
        return dict(k=0, x=x0.copy(), cell=int(cell), q=int(self.spec.dfa.initial), ui=self.u0_idx,
                    u=np.zeros(self.game.m), faults=0)

    def _step_args(self, st: Mapping[str, Any], x, w_prev) -> tuple:
        """The arguments of the compiled step for the memory ``st`` (see :meth:`step`); the output u is the last."""
        k = st["k"]
        x = np.ascontiguousarray(x, dtype=float).reshape(self.game.s)
        first = k == 0
        if first:
            w = np.zeros(self.game.p)
            q_prev = int(self.spec.dfa.initial)
        else:
            if w_prev is None:
                raise ValueError("step(x, w_prev) needs Player II's previous input for k >= 1")
            w = np.ascontiguousarray(w_prev, dtype=float).reshape(self.game.p)
            q_prev = st["q"]
        u = np.empty(self.game.m)
        return (k, first, st["cell"], q_prev, st["x"], st["u"], st["ui"], w, x,
                self._plant, self._abstract, self._itf, self._tab, self.policy, self._tau, u)

    def step_signatures(self) -> dict[str, tuple]:
        """The numba argument types of :meth:`step`'s compiled calls (the same at every step and state).

        ``"step"``: the controller's step kernel; ``"input_fault"``: the check of u against U.
        """
        x0 = np.zeros(self.game.s)
        args = self._step_args(self._memory(x0, 0), x0, None)
        return {"step": tuple(_step_kernel.typeof_pyval(a) for a in args),
                "input_fault": tuple(_input_fault.typeof_pyval(a) for a in (args[-1], self._tab.u_lo, self._tab.u_hi))}

    def step(self, x, w_prev=None) -> np.ndarray:
        """One control step: measure x(k) (and w(k−1) for k ≥ 1), return u(k).

        At k = 0, ``x`` is x0 and q̄0 = τ(q0, L(C x0)).  For k ≥ 1 the memory is
        updated with the measured x(k) and Player II's w(k−1): ŵ = Π_w(w), the
        noise ς recovered from the transition, x̂(k) the abstract successor, and
        q(k) = τ(q(k−1), L(C x(k))).  The input may lie outside U (a fault of the
        relation); it is returned as computed and counted in :attr:`faults`.
        The wall time of every call is appended to :attr:`latencies` (seconds).
        """
        t0 = time.perf_counter()
        st = self._state
        if st is None:
            raise RuntimeError("call reset(x0) first")
        k = st["k"]
        if k >= self.policy.shape[0]:
            raise IndexError(f"the policy ends at the horizon {self.policy.shape[0]}")
        args = self._step_args(st, x, w_prev)
        x, u = args[8], args[-1]           # x(k) as the kernel reads it, and the output u(k)
        cell, q, ui = _step_kernel(*args)
        fault = bool(_input_fault(u, self._tab.u_lo, self._tab.u_hi))
        st.update(k=k + 1, x=x, cell=int(cell), q=int(q), ui=int(ui), u=u,
                  faults=st["faults"] + int(fault))
        self.latencies.append(time.perf_counter() - t0)
        return u.copy()

    def step_tables(self) -> dict[str, Any]:
        """Every array and number :meth:`step` reads, by name (what an exported controller carries).

        ``plant_*`` and ``abstract_*`` are the concrete and the abstract (reduced) dynamics
        (A, B, E, F, D, c, R); the rest are the fields of the interface and of the tables, the
        DFA's τ, its accepting mask and initial state, the policy and the code of φ.
        """
        out: dict[str, Any] = {}
        for prefix, dyn in (("plant_", self._plant), ("abstract_", self._abstract)):
            out.update({prefix + k: v for k, v in dyn._asdict().items() if k != "phicode"})
        out.update({k: v for k, v in self._itf._asdict().items() if k != "eps"})
        out.update(self._tab._asdict())
        out.update(epsilon=self._itf.eps, phicode=self._plant.phicode, tau=self._tau, accepting=self._accepting,
                   q_initial=int(self.spec.dfa.initial), policy=self.policy)
        return out

    @property
    def memory(self) -> dict[str, Any]:
        """The current memory: time, x, the cell of x̂ (−1 = φ), q, the û index, faults so far."""
        return dict(self._state or {})

    @property
    def faults(self) -> int:
        """Input-constraint faults of the current trajectory."""
        return int((self._state or {}).get("faults", 0))

    # ------------------------------------------------------------ vectorised path
    def greedy_tables(self) -> GreedyTables:
        """Candidates (Ŵ ∪ vertices of W), bad output boxes per q and the output σ (see adversaries)."""
        if self._greedy is None:
            self._greedy = greedy_tables(self.game, self.abstraction, self.spec)
        return self._greedy

    def simulator(self, adversary: str = "uniform") -> "BlockSimulator":
        """A lean, picklable :class:`BlockSimulator` for one Player II strategy."""
        if adversary not in ADVERSARY_CODES:
            raise ConfigError(f"unknown adversary {adversary!r}", key="validation.adversary",
                              fix=f"use one of {sorted(ADVERSARY_CODES)}")
        mode = ADVERSARY_CODES[adversary]
        if not self.game.has_adversary:
            mode = 0
        p = self.game.p
        if mode == 5:
            if self.synthesis.adversary is None:
                raise ConfigError("the worst_case adversary needs the synthesis' λ* table",
                                  key="validation.adversary", fix="synthesize with store_adversary=True")
            adv = sealed_array(np.ascontiguousarray(self.synthesis.adversary))
        else:
            adv = frozen_array(np.zeros((1, 1, 1, 1), dtype=np.int8))   # read-only as λ* is: one kernel for both
        greedy = self.greedy_tables() if mode == 6 else empty_greedy_tables(p, self.game.q)
        return BlockSimulator(mode=mode, adversary=adversary, q0=int(self.spec.dfa.initial),
                              dims=(self.game.s, self.game.m, p, self.game.d, self.game.q),
                              plant=self._plant, abstract=self._abstract, itf=self._itf, tab=self._tab,
                              tau=self._tau, accepting=self._accepting, policy=self.policy, adv=adv,
                              greedy=greedy)

    def simulate_block(self, x0, cell0: int, noise: np.ndarray, w_unif: np.ndarray | None = None,
                       adversary: str = "uniform", first_index: int = 0,
                       n_keep: int = 0) -> BlockResult:
        """Run B realisations in one compiled loop (see :meth:`BlockSimulator.run`)."""
        return self.simulator(adversary).run(x0, cell0, noise, w_unif, first_index, n_keep)


@dataclass
class BlockSimulator:
    """The compiled vectorised path of C̃_ρ in closed loop with D, for one Player II strategy.

    Holds only arrays (the policy, the λ* table when needed, the matrices), so it
    pickles cheaply to worker processes.  Build it with :meth:`RefinedController.simulator`.
    """

    mode: int
    adversary: str
    q0: int
    dims: tuple
    plant: Dynamics
    abstract: Dynamics
    itf: Interface
    tab: Tables
    tau: np.ndarray
    accepting: np.ndarray
    policy: np.ndarray
    adv: np.ndarray
    greedy: GreedyTables

    def run(self, x0, cell0: int, noise: np.ndarray, w_unif: np.ndarray | None = None,
            first_index: int = 0, n_keep: int = 0) -> BlockResult:
        """Run B realisations for H = noise.shape[0] steps.

        Parameters
        ----------
        x0, cell0
            Initial concrete state and the cell of x̂0 (−1 = φ).
        noise
            Standard-normal ς, shape ``(H, B, d)``.
        w_unif
            Uniform(0, 1) samples for the ``uniform`` adversary, shape ``(H, B, p)``.
        first_index
            Global index of the first realisation (``extremes`` alternates on it:
            even realisations get W.lo, odd ones W.hi, constant in time).
        n_keep
            Sample trajectories are kept for global indices below ``n_keep``.
        """
        args, res = self.kernel_args(x0, cell0, noise, w_unif, first_index, n_keep)
        _simulate_block_kernel(*args)
        return res

    def kernel_args(self, x0, cell0: int, noise: np.ndarray, w_unif: np.ndarray | None = None,
                    first_index: int = 0, n_keep: int = 0) -> tuple[tuple, BlockResult]:
        """The arguments of the compiled kernel for :meth:`run`, and the result it fills in."""
        s, m, p, d, qd = self.dims
        noise = np.ascontiguousarray(noise, dtype=float)
        H, Bn, dn = noise.shape
        if dn != d or H > self.policy.shape[0]:
            raise DimensionError(f"noise has shape {noise.shape}; expected (≤{self.policy.shape[0]}, B, {d})")
        if w_unif is None or self.mode != 1:
            w_unif = np.zeros((1, 1, p))
        elif w_unif.shape != (H, Bn, p):
            raise DimensionError(f"w_unif has shape {w_unif.shape}, expected {(H, Bn, p)}")
        nk = int(min(max(n_keep - first_index, 0), Bn))
        res = BlockResult(hit_time=np.empty(Bn, np.int64), faults=np.empty(Bn, np.int64),
                          phi_time=np.empty(Bn, np.int64), breach_count=np.zeros(H + 1, np.int64),
                          new_breach=np.zeros(H, np.int64), related_count=np.zeros(H, np.int64),
                          keep_y=np.zeros((nk, H + 1, qd)), keep_u=np.zeros((nk, H, m)),
                          keep_cell=np.zeros((nk, H + 1), np.int64), keep_q=np.zeros((nk, H + 1), np.int64))
        args = (np.ascontiguousarray(x0, float).reshape(s), int(cell0), self.q0,
                int(first_index), noise, np.ascontiguousarray(w_unif, float), self.mode,
                self.plant, self.abstract, self.itf, self.tab, self.policy, self.adv, self.tau,
                self.accepting, self.greedy if self.mode == 6 else None, int(first_index + nk),
                res.hit_time, res.faults, res.phi_time, res.breach_count,
                res.new_breach, res.related_count, res.keep_y, res.keep_u,
                res.keep_cell, res.keep_q)
        return args, res

    def kernel_signature(self) -> tuple:
        """The numba argument types of the kernel call of :meth:`run` (the same for every x0, H, B).

        They depend on the tables' dtypes, dimensions and flags, not on their contents or sizes.
        """
        s, m, p, d, qd = self.dims
        args, _ = self.kernel_args(np.zeros(s), 0, np.zeros((1, 1, d)), np.zeros((1, 1, p)), 0, 1)
        return tuple(_simulate_block_kernel.typeof_pyval(a) for a in args)
