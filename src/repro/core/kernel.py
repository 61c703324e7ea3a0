"""The factorised transition operator Σ_x̂' V(x̂') T̂(x̂'|x̂,û,ŵ) (:class:`GaussianGridKernel`).

The dense kernel is never stored: the expectation is a chain of one-dimensional banded
contractions (one per axis, each over the distinct values the partial means take) in the axis
order of least work, on the bands of :func:`repro.core.truncation.band_truncation`.
"""

from __future__ import annotations

import itertools
import weakref
from dataclasses import dataclass
from typing import Mapping, Sequence

import numba
import numpy as np
from scipy.special import ndtr

from repro.base.immutable import FrozenDict, Sealed
from repro.core.grid import UniformGrid
from repro.core.truncation import (
    DROPPED_MASS_TOLERANCE,
    NDTR_REL,
    U_ROUND,
    BandTruncation,
    band_truncation,
    cell_probabilities,
)
from repro.errors import DimensionError, NoiseError


@numba.njit(parallel=True, cache=True, fastmath=True)
def _contract_level(T, p0, parent, vid, start, probs, k0, out, col0):  # pragma: no cover - compiled
    """out[k − k0, col0:col0+L] = Σ_j probs[vid[k], j] · T[parent[k] − p0, start[vid[k]] + j, :].

    ``T`` is ``(K_parent, n, L)``: the band runs along its middle axis, which is
    clipped into the grid (every index is valid).
    """
    K = out.shape[0]
    L = T.shape[2]
    w = probs.shape[1]
    for kk in numba.prange(K):
        k = k0 + kk
        v = vid[k]
        s = start[v]
        src = T[parent[k] - p0]
        row = out[kk, col0:col0 + L]
        for q in range(L):
            row[q] = 0.0
        j = 0
        while j + 3 < w:
            c0, c1, c2, c3 = probs[v, j], probs[v, j + 1], probs[v, j + 2], probs[v, j + 3]
            a0, a1, a2, a3 = src[s + j], src[s + j + 1], src[s + j + 2], src[s + j + 3]
            for q in range(L):
                row[q] += (c0 * a0[q] + c1 * a1[q]) + (c2 * a2[q] + c3 * a3[q])
            j += 4
        while j < w:
            c = probs[v, j]
            a = src[s + j]
            for q in range(L):
                row[q] += c * a[q]
            j += 1


@numba.njit(parallel=True, cache=True)
def _gather_transposed(T, parents, p0, out):  # pragma: no cover - compiled
    """out[j, g, :] = T[parents[g] − p0, j, :] (the parents of a class side by side)."""
    n = T.shape[1]
    for j in numba.prange(n):
        for g in range(parents.size):
            src = T[parents[g] - p0, j]
            dst = out[j, g]
            for q in range(src.size):
                dst[q] = src[q]


@numba.njit(parallel=True, cache=True, fastmath=True)
def _final_level(T, p0, parent, vid, start, probs, k0, k1, offsets, targets, v_phi, phi_mass,
                 E):  # pragma: no cover - compiled
    """E[b, t] = Σ_j probs[v, j] · T[p, (start[v] + j)·B + b] + v_phi[b] · phi_mass[t].

    For each key k (band v = vid[k], parent p = parent[k] − p0) and each of its
    targets t = targets[offsets[k]:offsets[k+1]]; ``T`` is ``(K_parent, n·B)``.
    """
    B = E.shape[0]
    w = probs.shape[1]
    for kk in numba.prange(k1 - k0):
        k = k0 + kk
        v = vid[k]
        s = start[v]
        src = T[parent[k] - p0, s * B:(s + w) * B]
        pv = probs[v]
        for b in range(B):
            acc = 0.0
            for j in range(w):
                acc += pv[j] * src[j * B + b]
            for r in range(offsets[k], offsets[k + 1]):
                t = targets[r]
                E[b, t] = acc + v_phi[b] * phi_mass[t]


@numba.njit(cache=True, fastmath=True)
def _slide_one(row, s0, P, n, B, pv, acc):  # pragma: no cover - compiled
    """acc[i·B + b] = Σ_j pv[j] · row[(P + s0 + i + j)·B + b] over the cells s0 + i + j in [0, n).

    ``row`` holds the n cells of the parent with P zero cells of padding on each side.
    """
    nB = n * B
    w = pv.size
    for q in range(nB):
        acc[q] = 0.0
    if s0 + P >= 0 and s0 + w - 1 <= P:   # the whole band stays inside the padding
        base = (P + s0) * B
        j = 0
        while j + 3 < w:
            c0, c1, c2, c3 = pv[j], pv[j + 1], pv[j + 2], pv[j + 3]
            a0 = row[base + j * B:base + j * B + nB]
            a1 = row[base + (j + 1) * B:base + (j + 1) * B + nB]
            a2 = row[base + (j + 2) * B:base + (j + 2) * B + nB]
            a3 = row[base + (j + 3) * B:base + (j + 3) * B + nB]
            for q in range(nB):
                acc[q] += (c0 * a0[q] + c1 * a1[q]) + (c2 * a2[q] + c3 * a3[q])
            j += 4
        while j < w:
            c = pv[j]
            a = row[base + j * B:base + j * B + nB]
            for q in range(nB):
                acc[q] += c * a[q]
            j += 1
        return
    for j in range(w):                      # clipped: only the cells inside the grid
        off = s0 + j
        i0 = max(0, -off)
        i1 = min(n, n - off)
        if i1 <= i0:
            continue
        c = pv[j]
        a = row[(P + off + i0) * B:(P + off + i1) * B]
        dst = acc[i0 * B:i1 * B]
        for q in range(dst.size):
            dst[q] += c * a[q]


@numba.njit(parallel=True, cache=True, fastmath=True)
def _final_sliding(T, P, n, p0, parent, vid, start0, probs, k0, k1, offsets, targets, tindex,
                   stride, base, v_phi, phi_mass, E, scratch):  # pragma: no cover - compiled
    """Final level along a shift axis: one band per key slides along its parent row.

    acc[i, b] = Σ_j probs[v, j] · T[p, s0 + i + j, b] over the cells inside the grid
    (a 1-D correlation; cells outside belong to φ), then E[b, t] = acc[tindex, b] +
    v_phi[b] · phi_mass[t] for the targets t of the key.  ``T`` is
    ``(K_parent, (n + 2P)·B)`` (P zero cells each side); ``scratch`` is
    ``(chunks, tile, n·B)``.  With ``stride > 0`` (the targets of key k are
    base[k] + i·stride for i = 0 … n−1) a tile of keys is written row by row, so
    that neighbouring keys write neighbouring entries.
    """
    B = E.shape[0]
    K = k1 - k0
    chunks, tile = scratch.shape[0], scratch.shape[1]
    for ch in numba.prange(chunks):
        a = k0 + (K * ch) // chunks
        z = k0 + (K * (ch + 1)) // chunks
        acc = scratch[ch]
        for t0 in range(a, z, tile):
            t1 = min(t0 + tile, z)
            m = t1 - t0
            for k in range(t0, t1):
                v = vid[k]
                _slide_one(T[parent[k] - p0], start0[v], P, n, B, probs[v], acc[k - t0])
            run = stride > 0
            for k in range(t0, t1 - 1):
                if base[k + 1] != base[k] + 1:
                    run = False
                    break
            if run:                               # the tile's keys write neighbouring entries
                for i in range(n):
                    t = base[t0] + i * stride
                    ph = phi_mass[t:t + m]
                    for b in range(B):
                        e = E[b, t:t + m]
                        col = acc[:m, i * B + b]
                        vb = v_phi[b]
                        for q in range(m):
                            e[q] = col[q] + vb * ph[q]
            elif stride > 0:
                for i in range(n):
                    for k in range(t0, t1):
                        t = base[k] + i * stride
                        for b in range(B):
                            E[b, t] = acc[k - t0, i * B + b] + v_phi[b] * phi_mass[t]
            else:
                for k in range(t0, t1):
                    for r in range(offsets[k], offsets[k + 1]):
                        t = targets[r]
                        i = tindex[r]
                        for b in range(B):
                            E[b, t] = acc[k - t0, i * B + b] + v_phi[b] * phi_mass[t]


# ---------------------------------------------------------------------------- planning
@dataclass
class _Level(Sealed):
    """One axis of the contraction chain.

    Keys are the distinct (value of this axis' mean coordinate, key of the
    previous level) pairs; ``vid`` points into the band tables, which are
    stored once per distinct value (not per key).  Read-only once the kernel is built
    (:meth:`freeze`).
    """

    axis: int
    sliding: bool
    parent: np.ndarray            # (K,) key of the previous level
    vid: np.ndarray               # (K,) row of start/probs
    start: np.ndarray             # (n_values,) first band cell (sliding: of the mean's band at cell 0)
    probs: np.ndarray             # (n_values, width) band probabilities
    child_start: np.ndarray | None = None   # (K_previous + 1,) keys of parent p: child_start[p] … child_start[p+1]
    offsets: np.ndarray | None = None       # final level: targets of key k are targets[offsets[k]:offsets[k+1]]
    targets: np.ndarray | None = None       # final level: flat mean index
    tindex: np.ndarray | None = None        # final sliding level: cell index along the axis of each target
    pad: int = 0                            # final sliding level: zero cells each side of its input rows
    stride: int = 0                         # final sliding level: if > 0, the targets of key k are
                                            # base[k] + i·stride, i = 0 … n−1
    base: np.ndarray | None = None          # final sliding level: first target of each key
    dense: None = None                      # kept for callers that inspected the old engine's tables
    classes: list[tuple[int, np.ndarray, np.ndarray]] | None = None
    # class mode: (first key, parents, vids) per class of parents that share one ordered list
    # of child bands; key first + i·len(parents) + g is (parents[g], vids[i]), so the level
    # is one long-row contraction per class (a GEMM in disguise)

    @property
    def n_keys(self) -> int:
        return int(self.parent.size)

    def freeze(self) -> None:
        """Make every table read-only and the level sealed (the kernel is built)."""
        for name, value in vars(self).items():
            object.__setattr__(self, name, _frozen_in_place(value))
        self._seal()


def _frozen_in_place(value):
    """``value`` read-only: arrays marked in place, lists and tuples as tuples, mappings as FrozenDicts
    (recursively; anything else as it is)."""
    if isinstance(value, np.ndarray):
        _read_only(value)
        return value
    if isinstance(value, list | tuple) and not hasattr(value, "_fields"):
        return tuple(_frozen_in_place(v) for v in value)
    if isinstance(value, dict):
        return FrozenDict({k: _frozen_in_place(v) for k, v in value.items()})
    return value


def _read_only(arr: np.ndarray | None) -> None:
    """Mark a table the kernel built read-only, in place (no copy: the tables are the kernel's own)."""
    if isinstance(arr, np.ndarray):
        arr.setflags(write=False)


@numba.njit(cache=True)
def _varies_along(arr3):  # pragma: no cover - compiled
    """Whether ``arr3[o, j, i]`` differs from ``arr3[o, 0, i]`` anywhere (early exit)."""
    O, J, I = arr3.shape
    for o in range(O):
        for j in range(1, J):
            for i in range(I):
                if arr3[o, j, i] != arr3[o, 0, i]:
                    return True
    return False


def _dependencies(values: np.ndarray, factor_shape: tuple[int, ...]) -> frozenset[int]:
    """Factors (axes of ``factor_shape``) along which ``values`` (flat, C order) varies (exactly)."""
    values = np.ascontiguousarray(values, dtype=float)
    deps = set()
    for f, size in enumerate(factor_shape):
        if size > 1:
            outer = int(np.prod(factor_shape[:f], dtype=np.int64))
            if _varies_along(values.reshape(outer, size, -1)):
                deps.add(f)
    return frozenset(deps)


def _estimated_keys(S_deps: frozenset[int], S_axes: Sequence[int], factor_shape: tuple[int, ...],
                    distinct: Sequence[int], N: int) -> int:
    """Upper estimate of the number of distinct tuples of partial means over a set of axes."""
    by_factors = int(np.prod([factor_shape[f] for f in S_deps], dtype=float)) if S_deps else 1
    by_values = int(np.prod([distinct[k] for k in S_axes], dtype=float))
    return max(1, min(N, by_factors, by_values))


def _chain_cost(order: Sequence[int], sliding_last: bool, n: Sequence[int], width: Sequence[int],
                slide_width: Sequence[int], deps: Sequence[frozenset[int]],
                rest_deps: Mapping[int, frozenset[int]], distinct: Sequence[int],
                rest_distinct: Mapping[int, int], factor_shape: tuple[int, ...], N: int
                ) -> tuple[float, float]:
    """Estimated (multiply-adds + writes, largest intermediate) of one expect call per batch member."""
    cost, peak = 0.0, 0.0
    L = float(np.prod([n[a] for a in order], dtype=float))
    used: frozenset[int] = frozenset()
    axes: list[int] = []
    K_prev = 1
    for i, a in enumerate(order):
        L /= n[a]
        if i == len(order) - 1 and sliding_last:
            # keys: distinct (rest, previous key) pairs; one band slides over the n[a] cells
            by_factors = _estimated_keys(used | rest_deps[a], (), factor_shape, distinct, N)
            K = max(1, min(N, by_factors, K_prev * rest_distinct[a]))
            cost += K * n[a] * (min(slide_width[a], n[a]) + 1) + N
            break
        used = used | deps[a]
        axes.append(a)
        K = _estimated_keys(used, axes, factor_shape, distinct, N)
        K_prev = K
        cost += K * L * (width[a] + 1)
        if i < len(order) - 1:
            peak = max(peak, K * L)
    return cost, peak


def _contraction_order(n: Sequence[int], width: Sequence[int], slide_width: Sequence[int],
                       deps: Sequence[frozenset[int]], rest_deps: Mapping[int, frozenset[int]],
                       distinct: Sequence[int], rest_distinct: Mapping[int, int],
                       factor_shape: tuple[int, ...], N: int) -> tuple[tuple[int, ...], bool]:
    """The axis order (first contracted first) and sliding flag of least estimated cost.

    Ties go to the smaller peak intermediate, then to the order that contracts
    the axes whose mean takes fewest distinct values first.
    """
    dim = len(n)
    heuristic = tuple(sorted(range(dim), key=lambda k: distinct[k]))
    if dim > 7:
        return heuristic, heuristic[-1] in rest_deps
    best = None
    rank = {a: i for i, a in enumerate(heuristic)}
    for order in itertools.permutations(range(dim)):
        for sliding in ((True, False) if order[-1] in rest_deps else (False,)):
            cost, peak = _chain_cost(order, sliding, n, width, slide_width, deps, rest_deps,
                                     distinct, rest_distinct, factor_shape, N)
            key = (cost, peak, not sliding, [rank[a] for a in order])
            if best is None or key < best[0]:
                best = (key, order, sliding)
    return best[1], best[2]


@numba.njit(cache=True)
def _parent_hashes(vid, child_start, weights):  # pragma: no cover - compiled
    """A hash of each parent's ordered list of child bands (and of its length)."""
    n = child_start.size - 1
    h = np.empty(n, dtype=np.int64)
    for p in range(n):
        acc = np.int64(child_start[p + 1] - child_start[p])
        for r in range(child_start[p], child_start[p + 1]):
            acc = acc * np.int64(1000003) + vid[r] * weights[r - child_start[p]]
        h[p] = acc
    return h


@numba.njit(cache=True)
def _class_renumber(parent, vid, child_start, cls, rep, rank, sizes, first_key):  # pragma: no cover - compiled
    """New key ids in class mode, or ok = False if some parent's list differs from its class's.

    Key (p, i-th child) becomes first_key[c] + i·sizes[c] + rank[p], c = cls[p].
    """
    K = parent.size
    new_id = np.empty(K, dtype=np.int64)
    new_parent = np.empty(K, dtype=np.int64)
    new_vid = np.empty(K, dtype=np.int64)
    for p in range(child_start.size - 1):
        c = cls[p]
        q = rep[c]
        if child_start[p + 1] - child_start[p] != child_start[q + 1] - child_start[q]:
            return new_id, new_parent, new_vid, False
        for i in range(child_start[p + 1] - child_start[p]):
            k = child_start[p] + i
            if vid[k] != vid[child_start[q] + i]:
                return new_id, new_parent, new_vid, False
            n = first_key[c] + i * sizes[c] + rank[p]
            new_id[k] = n
            new_parent[n] = p
            new_vid[n] = vid[k]
    return new_id, new_parent, new_vid, True


def _class_mode(level: _Level, n_parent: int) -> np.ndarray | None:
    """Switch a level to class mode if its parents fall into few classes; return the key renumbering.

    A class is a set of parents whose children are the same ordered list of bands
    (for a linear model: the parents that share û and ŵ).  In class mode the
    keys are renumbered class by class, child-major (see :class:`_Level`).
    Returns ``new_id`` (old key → new key), or None when the level is left as it is.
    """
    counts = np.diff(level.child_start)
    if n_parent < _CLASS_MIN_PARENTS or counts.min() < 1:
        return None
    # group parents with identical lists: by a hash, then check every member against its class's first
    weights = np.random.default_rng(0).integers(1, 2**62, size=int(counts.max()), dtype=np.int64) | 1
    _, cls = _group(_parent_hashes(level.vid, level.child_start, weights))
    n_cls = int(cls.max()) + 1
    if n_cls * _CLASS_MIN_PARENTS > n_parent:
        return None
    rep = np.zeros(n_cls, dtype=np.int64)
    rep[cls[::-1]] = np.arange(n_parent)[::-1]               # first parent of each class
    order = np.argsort(cls, kind="stable")                   # parents class by class, ascending
    sizes = np.bincount(cls, minlength=n_cls)
    first_parent = np.zeros(n_cls + 1, dtype=np.int64)
    np.cumsum(sizes, out=first_parent[1:])
    rank = np.empty(n_parent, dtype=np.int64)
    rank[order] = np.arange(n_parent) - first_parent[cls[order]]
    first_key = np.zeros(n_cls + 1, dtype=np.int64)
    np.cumsum(sizes * counts[rep], out=first_key[1:])
    new_id, new_parent, new_vid, ok = _class_renumber(level.parent, level.vid, level.child_start,
                                                      cls, rep, rank, sizes, first_key)
    if not ok:
        return None                                           # a hash collision: leave the level
    classes = [(int(first_key[c]), np.ascontiguousarray(order[first_parent[c]:first_parent[c + 1]]),
                np.ascontiguousarray(level.vid[level.child_start[rep[c]]:level.child_start[rep[c] + 1]]))
               for c in range(n_cls)]
    level.parent, level.vid, level.classes, level.child_start = new_parent, new_vid, classes, None
    return new_id


def _regroup(targets: np.ndarray, offsets: np.ndarray, perm: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists (targets of key k at offsets[k]:offsets[k+1]) with the keys put in order ``perm``."""
    counts = np.diff(offsets)[perm]
    new_offsets = np.zeros(perm.size + 1, dtype=np.int64)
    np.cumsum(counts, out=new_offsets[1:])
    within = np.arange(new_offsets[-1]) - np.repeat(new_offsets[:-1], counts)
    return targets[np.repeat(offsets[:-1][perm], counts) + within], new_offsets


def _group(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct values (ascending) and the id of every entry (same shape as ``values``).

    Ids are ranks among the distinct values, so they do not depend on how ties are sorted.
    """
    flat = values.reshape(-1)
    order = np.argsort(flat)
    srt = flat[order]
    new = np.empty(flat.size, dtype=bool)
    new[:1] = True
    np.not_equal(srt[1:], srt[:-1], out=new[1:])
    ids = np.empty(flat.size, dtype=np.int64)
    ids[order] = np.cumsum(new) - 1
    return srt[new], ids.reshape(values.shape)


def _restrict(values: np.ndarray, factor_shape: tuple[int, ...], deps: frozenset[int]) -> np.ndarray:
    """``values`` (flat, C order of the factors) on its dependencies only: size-1 axes elsewhere."""
    arr = values.reshape(factor_shape)
    return arr[tuple(slice(None) if f in deps else slice(0, 1) for f in range(len(factor_shape)))]


@numba.njit(cache=True)
def _counting_sort(keys, n_keys, perm):  # pragma: no cover - compiled
    """``perm`` stably reordered by ``keys[perm]`` (keys in 0 … n_keys − 1), in O(N + n_keys).

    Returns the offsets ``(n_keys + 1,)`` (the entries of key k are ``out[offsets[k]:offsets[k+1]]``)
    and the reordered ``perm``.
    """
    offsets = np.zeros(n_keys + 1, dtype=np.int64)
    for m in range(perm.size):
        offsets[keys[m] + 1] += 1
    for v in range(n_keys):
        offsets[v + 1] += offsets[v]
    fill = offsets[:-1].copy()
    out = np.empty(perm.size, dtype=np.int64)
    for r in range(perm.size):
        m = perm[r]
        out[fill[keys[m]]] = m
        fill[keys[m]] += 1
    return offsets, out


@numba.njit(cache=True)
def _group_pairs_sorted(a, b, na, nb):  # pragma: no cover - compiled
    """Distinct pairs (a[m], b[m]) in increasing (a, b) order, by two counting sorts (O(N)).

    Returns the pairs' a and b, the id of every entry, and ``first`` (na + 1,):
    the pairs with a = p are ``first[p] … first[p+1] − 1``.
    """
    N = a.size
    order = _counting_sort(a, na, _csr(b, nb)[1])[1]
    ids = np.empty(N, dtype=np.int64)
    pa = np.empty(N, dtype=np.int64)
    pb = np.empty(N, dtype=np.int64)
    first = np.zeros(na + 1, dtype=np.int64)
    K = -1
    last_a, last_b = -1, -1
    for r in range(N):
        m = order[r]
        if a[m] != last_a or b[m] != last_b:
            K += 1
            last_a, last_b = a[m], b[m]
            pa[K] = last_a
            pb[K] = last_b
            first[last_a + 1] += 1
        ids[m] = K
    for v in range(na):
        first[v + 1] += first[v]
    return pa[:K + 1].copy(), pb[:K + 1].copy(), ids, first


@numba.njit(cache=True)
def _csr(key, n_keys):  # pragma: no cover - compiled
    """Counting sort: the entries of each key, ascending (offsets ``(K+1,)``, entries ``(N,)``)."""
    return _counting_sort(key, n_keys, np.arange(key.size))


#: Keys per tile of the sliding final level (their accumulators stay in L1/L2) and
#: the number of chunks of keys its parallel loop splits into.
_SLIDE_TILE_MIN, _SLIDE_TILE_MAX = 32, 512
_SLIDE_CHUNKS = 64
#: Class mode (see :func:`_class_mode`) is tried on levels whose rows are shorter than
#: this (per value function), and taken when the classes average this many parents.
_CLASS_ROW = 64
_CLASS_MIN_PARENTS = 8
#: Parent tables of the last level larger than this are read in order (keys sorted by parent).
_CACHE_BYTES = 16 * 2**20
#: Full intermediate tables above this size (per batch member) switch the
#: contraction to blocks over the keys of the first level that exceeds it.
_FULL_LEVEL_BYTES = 256 * 2**20
#: Target size of the intermediates of one block (all batch members).
_BLOCK_BYTES = 4 * 2**20


def rounding_bound(truncation: BandTruncation, sliding: Sequence[int], mean_scale: np.ndarray,
                   mean_error: np.ndarray | float = 0.0, sigma_rel: float = 0.0) -> float:
    """A bound, for every entry, of |expect(V) − Σ V T̂ − v_phi T̂(φ)| for 0 ≤ V, v_phi ≤ 1.

    Parameters
    ----------
    truncation
        The bands of the kernel (:func:`~repro.core.truncation.band_truncation`).
    sliding
        The axes contracted in sliding mode (their band is 2h + 1 cells, cut to the grid); a
        superset of them gives a larger bound.
    mean_scale
        Per axis, a bound of |μ̃| and of Σ|terms| of the mean coordinate.
    mean_error
        Per axis, a bound of |μ̃ − μ| for the float means μ̃ the kernel was built on against the
        exact means μ of the abstract model's float data (:func:`repro.core.abstraction.mean_error_bound`).
    sigma_rel
        A bound of |σ̃/σ − 1| for the kernel's float σ̃ against the exact σ of the float R.

    Returns
    -------
    float
        The bound: T̂ is the exact Gaussian cell mass, with the exact σ, of the exact mean of
        the abstract model's float data, over the exact cells [lo + jη, lo + (j + 1)η].

    Notes
    -----
    Four sources, added:

    1. the sums: each entry is a nested sum of non-negative products over the band cells
       (at most N = Σ_i (w_i + 2) + 4 roundings on every path, any order, FMA or not, as
       the ``fastmath`` kernels reassociate), so its relative error is ≤ γ_N = Nu/(1 − Nu)
       (Higham, Thm 3.4 and Lemma 3.3), and the entry is ≤ 1 + errors;
    2. the masses: a mass Φ(b) − Φ(a) from ndtr (:data:`NDTR_REL`) is within
       2·NDTR_REL·u·max_{z≤0}(1 + z²)Φ(z) + 5u ≤ (NDTR_REL + 5)u of the exact difference of
       the float arguments, per cell, and T̂(φ) likewise per axis;
    3. the arguments: the float z̃ = fl(fl(ẽ − μ̃)/σ̃) against z = (e − μ)/σ.  With
       D_i = mean_error_i + 16u(mean_scale_i + |edge|_max + η_i) (the mean's error, the edges'
       ẽ = fl(lo + fl(jη)), the cell that holds μ̃, and the sliding bands' mean c_0 + rest,
       which differs from c_i + rest by a few roundings of numbers ≤ |edge|_max), |z̃ − z| ≤
       a + b|z| with a = (D_i/σ̃)(1 + 2σ_rel) and b = σ_rel(1 + 2σ_rel) + 4u (the two roundings
       of z̃ are relative).  Φ moves by at most sup φ·|z̃ − z| between them, and sup_t φ(t)·(a +
       b|t|) ≤ 0.4a + 0.5b + ab (|t|φ(t) ≤ 0.25 and φ(|z|/2)|z| ≤ 0.49 where b|z| matters), so
       each edge moves a mass by at most ``per_edge`` = 0.4a + 0.5b + ab, and a cell by twice
       that (each edge borders two cells);
    4. the truncation: the kernel keeps h_i cells on each side of the cell of μ̃, so a dropped
       cell starts at least h_i·η_i − D_i from the exact μ, whose tail beyond it is at most
       Q((h_iη_i − D_i)/(σ̃(1 + σ_rel))); the excess of that over the truncation's own
       ``side_bound`` (which :attr:`dropped_mass_bound` charges) is added, on both sides of every
       axis that can drop mass.

    A per-axis mass error A_i = w_i(NDTR_REL + 5)u + 2(w_i + 1)·per_edge_i enters a product of
    masses summed over cells as Σ_i A_i·Π_{j≠i}(1 + A_j).  The result is rounded up; it may
    exceed 1 (then it certifies nothing, and the synthesis refuses it).
    """
    tr = truncation
    u = U_ROUND
    dim = tr.dim
    slide = {int(k) for k in sliding}
    width = [max(int(tr.width[k]), 2 * int(tr.half[k]) + 1) if k in slide else int(tr.width[k]) for k in range(dim)]
    edge = np.maximum(np.abs(tr.lo), np.abs(tr.lo + tr.eta * tr.n))
    scale = np.asarray(mean_scale, float)
    err = np.broadcast_to(np.asarray(mean_error, float), (dim,))
    s_rel = float(sigma_rel)
    D = (err + 16.0 * u * (scale + edge + tr.eta)) * (1.0 + 1e-9)
    a = D / tr.sigma * (1.0 + 2.0 * s_rel)
    b = s_rel * (1.0 + 2.0 * s_rel) + 4.0 * u
    per_edge = (0.4 * a + 0.5 * b + a * b) * (1.0 + 1e-9)
    A = np.array([width[k] * (NDTR_REL + 5.0) * u + 2.0 * (width[k] + 1) * per_edge[k] for k in range(dim)])
    masses = float(np.sum(A) * np.prod(1.0 + A))
    phi = float(dim * ((NDTR_REL + 5.0) * u + 2.0 * np.max(per_edge)) * (1.0 + 1e-6))
    N = sum(w + 2 for w in width) + 4
    g = N * u / (1.0 - N * u)
    shift = 0.0
    for k in range(dim):
        if tr.spans(k) and k not in slide:
            continue                                   # the whole axis is kept: nothing dropped
        gap = float(tr.half[k] * tr.eta[k] - D[k])
        z = gap / (float(tr.sigma[k]) * (1.0 + s_rel)) if gap > 0 else 0.0
        tail = 1.0 if gap <= 0 else float(ndtr(-z)) * (1.0 + 1e-9)
        shift += 2.0 * max(0.0, tail - float(tr.side_bound[k]))
    total = (g * (1.0 + masses + phi) + masses + phi + 4 * u + shift) * (1.0 + 1e-3)
    return float(total)



#: Each kernel's work arrays (rewritten in full by every call; freed with the kernel), kept out of the
#: kernel itself, which is read-only once built.
_SCRATCH: "weakref.WeakKeyDictionary[GaussianGridKernel, dict[tuple, np.ndarray]]" = weakref.WeakKeyDictionary()


class GaussianGridKernel(Sealed):
    """Σ_x̂' V(x̂') T̂(x̂' | μ) for many means μ, without the dense kernel.

    Parameters
    ----------
    grid
        The grid of the region of interest.
    means
        Means of the successor distribution, shape ``(N, dim)``, in C order of
        ``factor_shape`` if given.
    sigma
        Standard deviation of the independent Gaussian noise per axis.
    shift
        Optional ``{axis: (index, rest)}``: along a shift axis the mean is
        ``centre_k(index) + rest`` with ``index`` the cell of x̂ along that axis
        (see :func:`shift_axes`); the kernel may then store one band per distinct rest.
    tolerance
        Per-row tolerance on the dropped in-region mass (:func:`band_truncation`).
    factor_shape
        The means as a product of factors (for an abstraction:
        ``(*grid.shape, |Û′|, |Ŵ|)``).  The planning finds, by exact comparison,
        the factors each mean coordinate varies along and works on those only;
        it also steers the contraction order.  Default: one factor of size N.

    Attributes
    ----------
    truncation : BandTruncation
        The bands kept (:func:`band_truncation`).
    dropped_mass_bound : float
        Rigorous upper bound, for every mean, of the in-region probability mass
        that :meth:`expect` leaves out (at most ``tolerance``).
    phi_mass : numpy.ndarray
        T̂(φ | μ) per mean, computed from the tails.
    order : tuple of int
        Axes in the order they are contracted.

    Notes
    -----
    Axes are contracted one at a time.  After contracting the axes of a set S
    the intermediate is indexed by the distinct tuples of partial means
    (μ_k, k ∈ S) — the *keys* — times the cells of the axes not yet
    contracted, so a mean coordinate that does not depend on some state
    coordinate or input is contracted once for all of them.  The order is the
    permutation of least estimated work (multiply-adds and writes per call,
    from the factors each mean coordinate depends on).  Band tables are stored
    once per distinct value of a mean coordinate, never per key.  A level whose
    parents fall into a few classes sharing one list of child bands (for a
    linear model: the parents with the same û, ŵ) runs in *class mode*: the
    parents of a class side by side, one long-row contraction per class.  When
    a full intermediate would exceed 256 MiB per value function, the levels
    from there on are evaluated in blocks of keys or whole classes (each
    block's intermediates ~4 MiB), so memory does not grow with (band
    width)^n.  Work arrays are kept between calls; an instance must not be
    used from two threads at once.  Every output entry is summed by one thread
    in a fixed order: results do not depend on the number of threads.
    """

    def __init__(self, grid: UniformGrid, means: np.ndarray, sigma: np.ndarray,
                 shift: dict[int, tuple[np.ndarray, np.ndarray]] | None = None, *,
                 tolerance: float = DROPPED_MASS_TOLERANCE,
                 factor_shape: Sequence[int] | None = None):
        means = np.asarray(means, dtype=float)
        if means.ndim != 2 or means.shape[1] != grid.dim:
            raise DimensionError(f"means have shape {means.shape}, expected (N, {grid.dim})")
        self.grid = grid
        self.sigma = np.array(sigma, dtype=float)      # its own copy (read-only once built)
        self.n_means = means.shape[0]
        self.shift = shift or {}
        self.factor_shape = tuple(int(f) for f in (factor_shape or (self.n_means,)))
        if int(np.prod(self.factor_shape)) != self.n_means:
            raise DimensionError(f"factor shape {self.factor_shape} does not hold {self.n_means} means")
        self.truncation = band_truncation(grid, self.sigma, tolerance)
        self.mean_abs_max = np.max(np.abs(means), axis=0, initial=0.0)
        self.order, sliding = self._choose_order(means)
        self.levels: list[_Level] = []
        self._build_levels(means, sliding)
        self.dropped_mass_bound = self.truncation.bound(
            [self.order[-1]] if self.levels[-1].sliding else [])
        self.phi_mass = self._outside_mass(means)
        self._check_probabilities()
        self._freeze()

    def _freeze(self) -> None:
        """Once built, the kernel is read-only: its tables cannot be written (in place, no copy: they are the
        kernel's own), its lists and mappings not changed, its attributes not assigned."""
        for level in self.levels:
            level.freeze()
        for name, value in vars(self).items():
            object.__setattr__(self, name, _frozen_in_place(value))
        self._seal()

    # planning ---------------------------------------------------------------
    @property
    def steps(self) -> list[_Level]:
        """The levels of the contraction chain, first contracted first."""
        return self.levels

    def _choose_order(self, means: np.ndarray) -> tuple[tuple[int, ...], bool]:
        tr, dim, fs = self.truncation, self.grid.dim, self.factor_shape
        n = [int(v) for v in tr.n]
        self._deps = [_dependencies(means[:, k], fs) for k in range(dim)]
        self._rest_deps = {k: _dependencies(np.asarray(rest, float).ravel(), fs)
                           for k, (_, rest) in self.shift.items()}
        distinct = [int(np.unique(_restrict(means[:, k], fs, self._deps[k])).size) for k in range(dim)]
        rest_distinct = {k: int(np.unique(_restrict(np.asarray(rest, float).ravel(), fs,
                                                     self._rest_deps[k])).size)
                         for k, (_, rest) in self.shift.items()}
        slide_width = [2 * int(h) + 1 for h in tr.half]
        return _contraction_order(n, [int(w) for w in tr.width], slide_width, self._deps,
                                  self._rest_deps, distinct, rest_distinct, fs, self.n_means)

    def _outside_mass(self, means: np.ndarray) -> np.ndarray:
        """:func:`outside_mass` (bit for bit), each axis' term on the factors its mean depends on."""
        grid, fs = self.grid, self.factor_shape
        log_inside: np.ndarray | float = np.zeros((1,) * len(fs))
        for k in range(grid.dim):
            mu = _restrict(means[:, k], fs, self._deps[k])
            a = (grid.box.lo[k] - mu) / self.sigma[k]
            b = (grid.box.hi[k] - mu) / self.sigma[k]
            outside = ndtr(a) + ndtr(-b)
            with np.errstate(divide="ignore"):
                log_inside = log_inside + np.log1p(-np.minimum(outside, 1.0))
        return -np.expm1(np.broadcast_to(log_inside, fs).reshape(-1))

    def _tables(self, axis: int, values: np.ndarray, sliding: bool) -> tuple[np.ndarray, np.ndarray]:
        """Band start and probabilities for distinct values of one mean coordinate."""
        tr = self.truncation
        if not sliding:
            return tr.band(axis, values)
        # The band of a mean c_i + rest is the band of c_0 + rest moved by i cells (exact in
        # real arithmetic; in floating point the two means differ by rounding only, ~1e-16).
        lo, eta, h = tr.lo[axis], tr.eta[axis], int(tr.half[axis])
        mu0 = (lo + 0.5 * eta) + values
        start0 = tr.cell_of(axis, mu0) - h
        cells = start0[:, None] + np.arange(2 * h + 1)[None, :]
        probs = cell_probabilities(lo + eta * cells, lo + eta * (cells + 1), mu0[:, None],
                                    float(tr.sigma[axis]))
        return start0, np.ascontiguousarray(probs)

    def _build_levels(self, means: np.ndarray, sliding: bool) -> None:
        """Keys, band tables and (last level) target lists along the chosen order.

        Keys are computed on the factors they depend on only (size-1 axes elsewhere),
        so that a level whose keys ignore some state coordinates or inputs costs
        nothing per abstract state.
        """
        order, fs = self.order, self.factor_shape
        parent_of = np.zeros((1,) * len(fs), dtype=np.int64)   # key of the previous level, as a factor function
        n_parent = 1
        L = int(np.prod([self.grid.shape[a] for a in order]))
        self._block_level: int | None = None
        for i, axis in enumerate(order):
            L //= self.grid.shape[axis]
            final = i == len(order) - 1
            slide = final and sliding
            if slide:
                source = _restrict(np.asarray(self.shift[axis][1], float).ravel(), fs, self._rest_deps[axis])
            else:
                source = _restrict(means[:, axis], fs, self._deps[axis])
            values, vid_of = _group(source)
            start, probs = self._tables(axis, values, slide)
            shape = np.broadcast_shapes(parent_of.shape, vid_of.shape)
            if shape == parent_of.shape and n_parent == parent_of.size:
                # every entry has its own parent: the pairs are the parents (one child each)
                key_of = parent_of
                parent = np.arange(n_parent, dtype=np.int64)
                vid = np.empty(n_parent, dtype=np.int64)
                vid[parent_of.reshape(-1)] = np.broadcast_to(vid_of, shape).reshape(-1)
                child_start = np.arange(n_parent + 1, dtype=np.int64)
            else:
                parent, vid, key_of, child_start = _group_pairs_sorted(
                    np.ascontiguousarray(np.broadcast_to(parent_of, shape)).reshape(-1),
                    np.ascontiguousarray(np.broadcast_to(vid_of, shape)).reshape(-1), n_parent, values.size)
                key_of = key_of.reshape(shape)
            level = _Level(axis, slide, parent, vid, np.ascontiguousarray(start, dtype=np.int64),
                           np.ascontiguousarray(probs))
            level.child_start = child_start
            if not final:
                blocked_before = self._block_level is not None
                if not blocked_before and level.n_keys * L * 8 > _FULL_LEVEL_BYTES:
                    self._block_level = i
                next_pads = i + 1 == len(order) - 1 and sliding
                if not blocked_before and not next_pads and L < _CLASS_ROW:
                    new_id = _class_mode(level, n_parent)
                    if new_id is not None:
                        key_of = new_id[key_of]
                parent_of, n_parent = key_of, level.n_keys
                self.levels.append(level)
                continue
            key_of_mean = np.ascontiguousarray(np.broadcast_to(key_of, fs)).reshape(-1)
            self._final_targets(level, key_of_mean, L, n_parent)
            if slide:
                index = np.asarray(self.shift[axis][0], dtype=np.int64).ravel()
                level.tindex = index[level.targets]
                level.stride = self._affine_stride(level, self.grid.shape[axis])
                level.base = np.ascontiguousarray(level.targets[level.offsets[:-1]])
                w = level.probs.shape[1]
                need = np.maximum(0, np.maximum(-level.start, level.start + w - 1))
                need = need[need <= self.grid.shape[axis] + w]
                level.pad = int(need.max()) if need.size else 0
            self.levels.append(level)
        if self._block_level is not None:
            # first descendant, at every level from the blocking level on, of each unit of that
            # level (a key, or a whole class in class mode)
            b = self._block_level
            lvl_b = self.levels[b]
            if lvl_b.classes is not None:
                first = [np.asarray([c[0] for c in lvl_b.classes] + [lvl_b.n_keys], dtype=np.int64)]
            else:
                first = [np.arange(lvl_b.n_keys + 1, dtype=np.int64)]
            for lvl in self.levels[b + 1:]:
                first.append(lvl.child_start[first[-1]])
            self._first = first

    def _final_targets(self, level: _Level, key_of_mean: np.ndarray, row: int, n_parent: int) -> None:
        """Target lists of the last level and the order of its keys.

        Blocked plans, and plans whose last parent table is too large for the cache,
        keep the keys sorted by parent (sequential reads); otherwise the keys follow
        their first target (sequential writes).
        """
        K = level.n_keys
        parent_bytes = n_parent * self.grid.shape[level.axis] * row * 8
        by_parent = self._block_level is not None or parent_bytes > _CACHE_BYTES
        if K == key_of_mean.size:
            level.offsets = np.arange(K + 1, dtype=np.int64)
            if by_parent:    # one key per mean, in key order: the targets are the inverse map
                level.targets = np.empty(K, dtype=np.int64)
                level.targets[key_of_mean] = np.arange(K)
            else:            # one key per mean: put key m on mean m
                level.parent = np.ascontiguousarray(level.parent[key_of_mean])
                level.vid = np.ascontiguousarray(level.vid[key_of_mean])
                level.targets = np.arange(K, dtype=np.int64)
                level.child_start = None
            return
        offsets, targets = _csr(key_of_mean, K)
        if not by_parent:
            perm = np.argsort(targets[offsets[:-1]], kind="stable")
            level.parent, level.vid = level.parent[perm], level.vid[perm]
            targets, offsets = _regroup(targets, offsets, perm)
            level.child_start = None
        level.offsets, level.targets = offsets, targets

    @staticmethod
    def _affine_stride(level: _Level, n: int) -> int:
        """The stride s if every key's targets are t_0 + i·s for the cells i = 0 … n−1 in order, else 0."""
        K = level.n_keys
        if level.offsets[-1] != K * n or not np.all(np.diff(level.offsets) == n):
            return 0
        t = level.targets.reshape(K, n)
        if n == 1:
            return 1
        stride = int(t[0, 1] - t[0, 0])
        ok = (stride > 0 and np.array_equal(level.tindex.reshape(K, n), np.broadcast_to(np.arange(n), (K, n)))
              and np.array_equal(t, t[:, :1] + stride * np.arange(n)[None, :]))
        return stride if ok else 0

    def _check_probabilities(self) -> None:
        """No NaN, negative or >1 probability may reach the operators."""
        for level in self.levels:
            p = level.probs
            if not (np.all(np.isfinite(p)) and np.all(p >= 0) and np.all(p <= 1)):
                raise NoiseError("the abstraction produced cell probabilities outside [0, 1] or NaN",
                                 key="model", fix="check the model for non-finite or huge coefficients")
        if not (np.all(np.isfinite(self.phi_mass)) and np.all((self.phi_mass >= 0) & (self.phi_mass <= 1))):
            raise NoiseError("the abstraction produced an exit probability to φ outside [0, 1]", key="model")

    def rounding_bound(self, mean_scale: np.ndarray, mean_error: np.ndarray | float = 0.0,
                       sigma_rel: float = 0.0) -> float:
        """:func:`rounding_bound` of this kernel's bands (its sliding axis, the largest |μ̃| it holds)."""
        sliding = [self.order[-1]] if self.levels and self.levels[-1].sliding else []
        scale = np.maximum(np.asarray(mean_scale, float), self.mean_abs_max)
        return rounding_bound(self.truncation, sliding, scale, mean_error, sigma_rel)

    # evaluation -------------------------------------------------------------
    @property
    def band_entries(self) -> int:
        """Number of stored band probabilities (the operator's memory, in entries)."""
        return int(sum(level.probs.size for level in self.levels))

    def _widths(self) -> list[int]:
        """Cells along the not yet contracted axes after each level (the row length per batch member)."""
        out, L = [], int(np.prod(self.grid.shape))
        for axis in self.order:
            L //= self.grid.shape[axis]
            out.append(L)
        return out

    def _blocks(self, B: int) -> list[tuple[int, int]]:
        """Ranges of units (keys, or classes) of the blocking level whose intermediates fit the block budget."""
        b = self._block_level
        rows = self._widths()
        caps = [max(1, _BLOCK_BYTES // (8 * B * rows[b + m])) for m in range(len(self._first) - 1)]
        K = self._first[0].size - 1                 # units: keys, or classes in class mode
        plan, k0 = [], 0
        while k0 < K:
            k1 = K
            for first, cap in zip(self._first[:-1], caps):
                k1 = min(k1, int(np.searchsorted(first, first[k0] + cap, side="right")) - 1)
            k1 = max(k1, k0 + 1)
            plan.append((k0, k1))
            k0 = k1
        return plan

    def _contract(self, level: _Level, T: np.ndarray, p0: int, k0: int, k1: int, row: int,
                  B: int, pad: int) -> np.ndarray:
        """Keys k0 … k1 − 1 of a level, rows of ``row·B`` values with ``pad·B`` zeros each side."""
        width = row * B
        out = self._scratch(("out", level.axis), (k1 - k0, width + 2 * pad * B))
        if level.classes is not None:
            # one long-row contraction per class: its parents side by side (pad is 0 here)
            for first, parents, vids in level.classes:
                size = parents.size * vids.size
                if first + size <= k0 or first >= k1:
                    continue
                Tc = self._scratch(("class", level.axis), (T.shape[1], parents.size, T.shape[2]))
                _gather_transposed(T, parents, p0, Tc)
                Tc = Tc.reshape(1, T.shape[1], -1)
                dst = out[first - k0:first - k0 + size].reshape(vids.size, -1)
                _contract_level(Tc, 0, np.zeros(vids.size, dtype=np.int64), vids, level.start,
                                level.probs, 0, dst, 0)
            return out
        if pad:
            out[:, :pad * B] = 0.0
            out[:, pad * B + width:] = 0.0
        _contract_level(T, p0, level.parent, level.vid, level.start, level.probs, k0, out, pad * B)
        return out

    def _scratch(self, name: tuple, shape: tuple[int, ...]) -> np.ndarray:
        """A reusable work array of ``shape`` (one per name; grown when needed, never shrunk).

        Intermediate tables are rewritten in full by every call, so keeping their memory
        saves the page faults of fresh allocations (hundreds of MiB on n-D grids).
        """
        size = int(np.prod(shape))
        buffers = _SCRATCH.setdefault(self, {})     # outside the sealed kernel: it holds no value of it
        buf = buffers.get(name)
        if buf is None or buf.size < size:
            buf = np.empty(size)
            buffers[name] = buf
        return buf[:size].reshape(shape)

    def _final(self, level: _Level, T: np.ndarray, p0: int, k0: int, k1: int, B: int,
               v_phi: np.ndarray, E: np.ndarray) -> None:
        """The last level, written into E (``T`` is ``(K_parent, cells·B)``, padded if sliding)."""
        if level.sliding:
            n = self.grid.shape[level.axis]
            # about 256 KiB of accumulators per tile: long runs of neighbouring writes, and the
            # tile stays in L2 while it is written out
            tile = max(1, min(k1 - k0, _SLIDE_TILE_MAX, max(_SLIDE_TILE_MIN, 2**18 // (8 * n * B))))
            chunks = max(1, min(_SLIDE_CHUNKS, (k1 - k0 + tile - 1) // tile))
            scratch = np.empty((chunks, tile, n * B))
            _final_sliding(T, level.pad, n, p0, level.parent, level.vid, level.start, level.probs,
                           k0, k1, level.offsets, level.targets, level.tindex, level.stride, level.base, v_phi,
                           self.phi_mass, E, scratch)
        else:
            _final_level(T, p0, level.parent, level.vid, level.start, level.probs, k0, k1,
                         level.offsets, level.targets, v_phi, self.phi_mass, E)

    def expect(self, V: np.ndarray, v_phi: np.ndarray) -> np.ndarray:
        """Expected next value for every mean.

        Parameters
        ----------
        V
            Values on the cells, shape ``(B, *grid.shape)`` (a batch of B value functions).
        v_phi
            Value of φ for each batch member, shape ``(B,)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(B, N)``: Σ_kept cells V T̂ + v_phi · T̂(φ | μ).  The dropped mass
            (at most :attr:`dropped_mass_bound` per mean) contributes nothing.
        """
        V = np.asarray(V, dtype=float)
        v_phi = np.ascontiguousarray(v_phi, dtype=float)
        B = V.shape[0]
        rows = self._widths()
        n_levels = len(self.levels)
        pads = [0] * n_levels
        pads[-1] = self.levels[-1].pad            # zero padding of the rows the last level reads
        # axes in contraction order, first contracted outermost, the batch innermost
        T = np.ascontiguousarray(np.transpose(V, (*[1 + a for a in self.order], 0)))
        if n_levels == 1:
            T = self._pad_rows(T.reshape(1, -1), pads[-1] * B)
        else:
            T = T.reshape(1, self.grid.shape[self.order[0]], -1)
        E = np.empty((B, self.n_means))
        full = n_levels - 1 if self._block_level is None else self._block_level
        for i in range(full):
            level = self.levels[i]
            T = self._next_input(i, self._contract(level, T, 0, 0, level.n_keys, rows[i], B,
                                                   pads[i + 1] if i + 1 == n_levels - 1 else 0))
        if self._block_level is None:
            self._final(self.levels[-1], T, 0, 0, self.levels[-1].n_keys, B, v_phi, E)
            return E
        b = self._block_level
        for k0, k1 in self._blocks(B):
            Tb, p0 = T, 0
            for m in range(b, n_levels - 1):
                c0, c1 = int(self._first[m - b][k0]), int(self._first[m - b][k1])
                out = self._contract(self.levels[m], Tb, p0, c0, c1, rows[m], B,
                                     pads[m + 1] if m + 1 == n_levels - 1 else 0)
                Tb, p0 = self._next_input(m, out), c0
            c0, c1 = int(self._first[-1][k0]), int(self._first[-1][k1])
            self._final(self.levels[-1], Tb, p0, c0, c1, B, v_phi, E)
        return E

    def _next_input(self, i: int, out: np.ndarray) -> np.ndarray:
        """The output of level i as the input of level i + 1: ``(K, n, L)``, or flat rows for the last level."""
        if i + 1 == len(self.levels) - 1:
            return out
        return out.reshape(out.shape[0], self.grid.shape[self.order[i + 1]], -1)

    @staticmethod
    def _pad_rows(T: np.ndarray, pad: int) -> np.ndarray:
        if not pad:
            return np.ascontiguousarray(T)
        out = np.zeros((T.shape[0], T.shape[1] + 2 * pad))
        out[:, pad:pad + T.shape[1]] = T
        return out
