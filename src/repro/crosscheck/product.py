"""Explicit, sparse products of the abstraction with the DFA, for external solvers.

The engine (:mod:`repro.core.synthesis`) never writes the transition matrix down.
Storm (:mod:`repro.crosscheck.storm_check`) and paynt (:mod:`repro.crosscheck.game_check`) need it
written down, so this module builds it, row by row, from the same band rule as
the kernel (:class:`~repro.core.abstraction.GaussianGridKernel`), never from the
dense kernel: one home for the explicit rows, shared by both checkers.

Transitions (:func:`band_transitions`)
--------------------------------------
For every row (x̂, û, ŵ), with mean μ = f̂(x̂, û, ŵ) and per-axis noise σ_k, the
successor distribution is split into three parts that add up to one:

* the *kept* cells: the product of the per-axis bands.  Along axis k the band is
  the cells within ``half_k`` cells of the cell holding μ_k, cut to the grid, with
  ``half_k`` from :func:`abstraction.band_truncation` (the kernel's truncation rule,
  called here, not copied; its sliding mode); a cell's probability is the product of its per-axis probabilities
  (:func:`repro.core.abstraction.cell_probabilities`, the kernel's formula).  Optionally,
  entries below a tolerance are dropped too;
* the *exit* mass to φ: :func:`abstraction.outside_mass`, computed from the tails;
* the *dropped* mass: what lies inside the region but outside the kept cells.
  It is computed exactly, without cancellation, as
  ``Σ_k (Π_{j<k} band_j) · tail_k · (Π_{j>k} inside_j)`` where ``inside_k`` is the
  axis' in-region mass, ``band_k`` the mass of its band and ``tail_k`` the in-region
  mass outside its band (at most Q(half·η/σ) per side), plus the entries dropped
  by the tolerance.

Exit and dropped mass are both *failure*: in a product they go to one absorbing
sink, which is losing for robust satisfaction and violating (a goal state) for
worst-case violation.  So the explicit value can only be more conservative than
the exact one, and with the kernel's rule it differs from the engine by at most
the dropped mass per step (at most the abstraction's ``truncation_tolerance``,
1e-12 per row by default).

Products
--------
:func:`product_mdp` (Storm, no adversary, ε = 0) and :func:`product_game`
(paynt, the turn-based game of issue 16) share the layout of their first
states: product state (x̂, q) has index ``x̂ · |Q| + q`` (cell-major, so that the
columns of a row are increasing in the successor cell without sorting), and the
sink is the last state.  DFA states in F are absorbing goal states.  DFA states
that cannot reach F are absorbing and losing in satisfaction (their value is 0
whatever happens); in violation they are played like the live states, since
leaving the region still counts as violation from them.  The states played are
called *active*.

Initial-state convention: the value of product state (x̂, q) is the value after
q has read x̂'s own label, exactly the engine's V_H(x̂, q) (see
:mod:`repro.crosscheck.storm_check`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from repro.core.abstraction import (Abstraction, UniformGrid, axis_cells, band_truncation, cell_probabilities,
                                    outside_mass)
from repro.spec.automata import Spec

#: Rows of the transition table handled at once (bounds the temporary memory).
_ROW_CHUNK = 4096


@dataclass(frozen=True)
class BandTransitions:
    """Sparse rows of T̂(· | x̂, û, ŵ) from the band rule, with the failure mass split off.

    Row ``(x̂ · n_u + û) · n_w + ŵ`` holds the kept cells of (x̂, û, ŵ) in increasing
    flat cell order (C order of the grid's multi-index).

    Attributes
    ----------
    n_x, n_u, n_w
        Cells (φ not included), Player I's inputs Û′ and Player II's inputs Ŵ.
    indptr
        Row pointers, shape ``(n_rows + 1,)``.
    cells, probs
        Flat cell index and probability of every kept entry.
    exit
        Mass to φ of every row (outside the region).
    dropped
        In-region mass of every row outside the kept cells (band tails and
        entries below ``tolerance``).
    tolerance
        Entries below it were dropped (0: only the band rule truncates).
    """

    n_x: int
    n_u: int
    n_w: int
    indptr: np.ndarray
    cells: np.ndarray
    probs: np.ndarray
    exit: np.ndarray
    dropped: np.ndarray
    tolerance: float = 0.0

    @property
    def n_rows(self) -> int:
        """Number of rows, n_x · n_u · n_w."""
        return self.n_x * self.n_u * self.n_w

    @property
    def nnz(self) -> int:
        """Number of kept entries."""
        return int(self.cells.size)

    def row(self, x: int, u: int, w: int) -> int:
        """Index of the row of (x̂, û, ŵ)."""
        return (x * self.n_u + u) * self.n_w + w

    @property
    def failure(self) -> np.ndarray:
        """Mass that counts as failure in every row: exit to φ plus dropped mass."""
        return self.exit + self.dropped

    def row_sums(self) -> np.ndarray:
        """Kept + exit + dropped mass per row (one up to rounding)."""
        kept = np.add.reduceat(self.probs, self.indptr[:-1]) if self.nnz else np.zeros(self.n_rows)
        kept = np.where(np.diff(self.indptr) > 0, kept, 0.0)
        return kept + self.exit + self.dropped

    def dense(self) -> np.ndarray:
        """The kept rows as a dense array ``(n_x, n_u, n_w, n_x)`` (tests and tiny grids only)."""
        out = np.zeros((self.n_rows, self.n_x))
        rows = np.repeat(np.arange(self.n_rows), np.diff(self.indptr))
        out[rows, self.cells] = self.probs
        return out.reshape(self.n_x, self.n_u, self.n_w, self.n_x)


@dataclass(frozen=True)
class _AxisBands:
    """Per-axis bands of a block of means: cells (−1 off the grid), probabilities and masses."""

    cells: np.ndarray    # (N, w) cell index along the axis, −1 where the band leaves the grid
    probs: np.ndarray    # (N, w) cell probabilities (0 where cells == −1)
    band: np.ndarray     # (N,) mass of the band's in-grid cells
    tail: np.ndarray     # (N,) in-region mass outside the band
    inside: np.ndarray   # (N,) in-region mass along the axis


def _axis_bands(grid: UniformGrid, axis: int, mu: np.ndarray, sigma: float, half: int) -> _AxisBands:
    """The band of every mean along one axis, by the kernel's truncation rule.

    The band is the cells within ``half`` (:func:`band_truncation`) of the cell holding
    μ, cut to the grid.  ``tail`` is the in-region mass on either side of it.
    """
    n, eta, lo = grid.shape[axis], float(grid.eta[axis]), float(grid.box.lo[axis])
    hi = float(grid.box.hi[axis])
    centre = axis_cells(mu, lo, eta)
    cells = centre[:, None] + np.arange(-half, half + 1)[None, :]
    on_grid = (cells >= 0) & (cells < n)
    probs = cell_probabilities(lo + eta * cells, lo + eta * (cells + 1), mu[:, None], sigma)
    probs = np.where(on_grid, probs, 0.0)
    first = np.clip(centre - half, 0, n)            # first band cell on the grid
    stop = np.clip(centre + half + 1, 0, n)         # one past the last
    stop = np.maximum(stop, first)
    below = cell_probabilities(np.full_like(mu, lo), lo + eta * first, mu, sigma)
    above = cell_probabilities(lo + eta * stop, np.full_like(mu, hi), mu, sigma)
    inside = cell_probabilities(np.full_like(mu, lo), np.full_like(mu, hi), mu, sigma)
    return _AxisBands(np.where(on_grid, cells, -1), probs, probs.sum(axis=1),
                      np.maximum(below, 0.0) + np.maximum(above, 0.0), inside)


def _combine(grid: UniformGrid, axes: list[_AxisBands], tolerance: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Product of the per-axis bands of a block of means.

    Returns the per-row counts, flat cells, probabilities and dropped mass.
    """
    N = axes[0].probs.shape[0]
    probs = np.ones((N, 1))
    flat = np.zeros((N, 1), dtype=np.int64)
    valid = np.ones((N, 1), dtype=bool)
    for k, ax in enumerate(axes):
        n_k = grid.shape[k]
        probs = (probs[:, :, None] * ax.probs[:, None, :]).reshape(N, -1)
        flat = (flat[:, :, None] * n_k + np.maximum(ax.cells, 0)[:, None, :]).reshape(N, -1)
        valid = (valid[:, :, None] & (ax.cells >= 0)[:, None, :]).reshape(N, -1)
    # in-region mass outside the product band, without cancellation
    dropped = np.zeros(N)
    before = np.ones(N)
    for k, ax in enumerate(axes):
        after = np.ones(N)
        for later in axes[k + 1:]:
            after = after * later.inside
        dropped += before * ax.tail * after
        before = before * ax.band
    keep = valid & (probs > 0)
    if tolerance > 0:
        small = keep & (probs < tolerance)
        dropped += np.where(small, probs, 0.0).sum(axis=1)
        keep &= ~small
    return keep.sum(axis=1), flat[keep], probs[keep], dropped


def band_transitions(abstraction: Abstraction, tolerance: float = 0.0) -> BandTransitions:
    """The sparse transition rows of an abstraction, from the band rule of its kernel.

    Parameters
    ----------
    abstraction
        The abstraction (grid, Û′, Ŵ, noise); its dense kernel is never formed.
    tolerance
        Drop entries below it as well; their mass counts as failure (``dropped``).

    Returns
    -------
    BandTransitions
    """
    grid = abstraction.grid
    half = band_truncation(grid, abstraction.sigma, abstraction.truncation_tolerance).half
    means = abstraction.means().reshape(-1, grid.dim)
    n_rows = means.shape[0]
    counts, cells, probs, dropped = [], [], [], []
    for a in range(0, n_rows, _ROW_CHUNK):
        block = means[a:a + _ROW_CHUNK]
        axes = [_axis_bands(grid, k, block[:, k], float(abstraction.sigma[k]), int(half[k]))
                for k in range(grid.dim)]
        c, f, p, d = _combine(grid, axes, tolerance)
        counts.append(c)
        cells.append(f.astype(np.int32 if grid.size < 2**31 else np.int64))
        probs.append(p)
        dropped.append(d)
    indptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(np.concatenate(counts), out=indptr[1:])
    return BandTransitions(
        n_x=grid.size, n_u=abstraction.u_hat.shape[0], n_w=abstraction.w_hat.shape[0],
        indptr=indptr, cells=np.concatenate(cells), probs=np.concatenate(probs),
        exit=outside_mass(grid, means, abstraction.sigma), dropped=np.concatenate(dropped),
        tolerance=float(tolerance))


def estimate_entries(abstraction: Abstraction, n_active: int) -> int:
    """Upper bound on the entries of a product's band rows (before any tolerance).

    ``n_active`` copies of every row of :func:`band_transitions`, each with the
    full product band and one sink entry; use it to refuse products too large to hold.
    """
    grid = abstraction.grid
    width = int(np.prod(band_truncation(grid, abstraction.sigma, abstraction.truncation_tolerance).width))
    rows = grid.size * abstraction.u_hat.shape[0] * abstraction.w_hat.shape[0]
    return int(n_active) * rows * (width + 1)


# --------------------------------------------------------------------------- explicit models
@dataclass(frozen=True)
class ExplicitModel:
    """A sparse model with row groups: an MDP (one player) or a turn-based stochastic game.

    Attributes
    ----------
    indptr, cols, vals
        The transition matrix in CSR form; rows are choices, columns states.
        Columns are increasing within a row.
    row_groups
        First row of every state's choices, then ``n_rows``: shape ``(n_states + 1,)``.
    player
        Owner of every state (0 = Player I, the controller; 1 = Player II, the adversary).
    goal
        States labelled ``"goal"``: q ∈ F, and the failure sink in violation.
    n_cells, n_q
        Cells of the grid and DFA states; product state (x̂, q) is ``x̂ · n_q + q``.
    sink
        Index of the failure sink (the last state of the products built here).
    steps_per_bellman
        Moves of the model per Bellman step (1 for the MDP, 3 for the game).
    """

    indptr: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    row_groups: np.ndarray
    player: np.ndarray
    goal: np.ndarray
    n_cells: int
    n_q: int
    sink: int
    steps_per_bellman: int

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.row_groups.size - 1)

    @property
    def n_rows(self) -> int:
        """Number of choices (rows of the matrix)."""
        return int(self.indptr.size - 1)

    @property
    def nnz(self) -> int:
        """Number of transitions (non-zero entries)."""
        return int(self.vals.size)

    @property
    def rows(self) -> np.ndarray:
        """Row index of every entry (COO form; allocates nnz integers)."""
        return np.repeat(np.arange(self.n_rows), np.diff(self.indptr))

    def state(self, cell: int, q: int) -> int:
        """Index of product state (x̂, q)."""
        return int(cell) * self.n_q + int(q)

    @property
    def layout(self) -> ProductLayout:
        """The layout of the product states, without the matrix."""
        return ProductLayout(self.n_cells, self.n_q, self.sink)

    def nbytes(self) -> int:
        """Memory of the arrays."""
        return int(sum(a.nbytes for a in (self.indptr, self.cols, self.vals, self.row_groups,
                                          self.player, self.goal)))


@dataclass(frozen=True)
class ProductLayout:
    """Where the product states (x̂, q) and the sink are: enough to read values back."""

    n_cells: int
    n_q: int
    sink: int


@dataclass(frozen=True)
class ProductValues:
    """Values of a product read back into the engine's layout.

    Attributes
    ----------
    V
        Values on the cells, shape ``(|Q|, n_cells)``.
    V_phi
        Values at φ, shape ``(|Q|,)``: 1 for q ∈ F, the failure sink's value for
        the active states, 0 for the others (satisfaction states that cannot reach F).
    """

    V: np.ndarray
    V_phi: np.ndarray


def active_states(spec: Spec) -> np.ndarray:
    """DFA states played in the products: not in F and able to reach F.

    A state that cannot reach F ("dead") is decided in both problems: nothing is
    satisfied any more (satisfaction) and nothing can be violated any more
    (violation), whatever the abstract state does, so it has value 0 exactly — as in
    the engine (:mod:`repro.core.synthesis`).  It is a non-goal self-loop here.
    """
    dfa = spec.dfa
    return dfa.can_reach_accepting() & ~dfa.accepting_mask()


def read_values(model: ExplicitModel | ProductLayout, spec: Spec, flat: np.ndarray) -> ProductValues:
    """Per-state values of a product → :class:`ProductValues` in the engine's layout."""
    flat = np.asarray(flat, dtype=float)
    nq, n_x = model.n_q, model.n_cells
    V = flat[: n_x * nq].reshape(n_x, nq).T.copy()
    active = active_states(spec)
    V_phi = np.where(spec.dfa.accepting_mask(), 1.0, np.where(active, flat[model.sink], 0.0))
    return ProductValues(V, V_phi)


def cell_letters(abstraction: Abstraction, spec: Spec) -> np.ndarray:
    """L(ĥ(x̂)) for every cell, shape ``(n_x,)``."""
    y = abstraction.game.output(abstraction.centers)
    lab = spec.labelling
    letters = lab.label(y if lab.q > 1 else y.reshape(-1))
    if np.any(letters < 0):
        raise ValueError("some cell outputs carry no letter")
    return letters.astype(np.int64)


def _band_rows(T: BandTransitions, rows: np.ndarray, col_of_cell: np.ndarray, sink: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR pieces of the given transition rows, cells mapped to columns, failure mass to ``sink``.

    Returns per-row lengths, columns and values; the sink entry (if its mass is
    positive) comes last in its row, so columns stay increasing when
    ``col_of_cell`` is increasing and below ``sink``.
    """
    starts = T.indptr[rows]
    lens = T.indptr[rows + 1] - starts
    fail = T.failure[rows]
    has_sink = fail > 0
    out_len = lens + has_sink
    out_start = np.zeros(rows.size + 1, dtype=np.int64)
    np.cumsum(out_len, out=out_start[1:])
    total = int(out_start[-1])
    cols = np.empty(total, dtype=col_of_cell.dtype)
    vals = np.empty(total)
    # band entries: position out_start[r] + j  ←  T entry starts[r] + j
    n_band = int(lens.sum())
    offset = np.repeat(out_start[:-1] - np.concatenate(([0], np.cumsum(lens)[:-1])), lens)
    band_pos = np.arange(n_band) + offset
    src = np.arange(n_band) + np.repeat(starts - np.concatenate(([0], np.cumsum(lens)[:-1])), lens)
    cols[band_pos] = col_of_cell[T.cells[src]]
    vals[band_pos] = T.probs[src]
    sink_pos = (out_start[:-1] + lens)[has_sink]
    cols[sink_pos] = sink
    vals[sink_pos] = fail[has_sink]
    return out_len, cols, vals


def _assemble(groups: list[np.ndarray], lengths: list[np.ndarray], cols: list[np.ndarray],
              vals: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate CSR pieces (given in state order) into indptr, cols, vals, row_groups."""
    choices_per_state = np.concatenate(groups)
    row_groups = np.zeros(choices_per_state.size + 1, dtype=np.int64)
    np.cumsum(choices_per_state, out=row_groups[1:])
    lens = np.concatenate(lengths)
    indptr = np.zeros(lens.size + 1, dtype=np.int64)
    np.cumsum(lens, out=indptr[1:])
    return indptr, np.concatenate(cols), np.concatenate(vals), row_groups


def _index_dtype(n_states: int) -> type:
    return np.int32 if n_states < 2**31 else np.int64


def product_mdp(abstraction: Abstraction, spec: Spec, transitions: BandTransitions | None = None,
                tolerance: float = 0.0) -> ExplicitModel:
    """The product MDP D̂ ⊗ A without adversary (|Ŵ| = 1) and with ε = 0.

    States: (x̂, q) at ``x̂ · |Q| + q`` and the failure sink last.  An active
    (x̂, q) has one choice per û ∈ Û′ (in the order of ``abstraction.u_hat``) with
    ``P((x̂′, τ(q, L(ĥ(x̂′)))) | (x̂, q), û) = T̂(x̂′ | x̂, û)`` on the kept cells and
    the exit and dropped mass to the sink.  Other states have a self-loop.
    One Bellman step is one move: the value of ``F<=H "goal"`` at (x̂, q) is V_H(x̂, q).

    Raises
    ------
    ValueError
        If |Ŵ| ≠ 1 (the MDP has no adversary; use :func:`product_game`).
    """
    T = band_transitions(abstraction, tolerance) if transitions is None else transitions
    if T.n_w != 1:
        raise ValueError(f"the product MDP needs a single adversary input, got |Ŵ| = {T.n_w}")
    nq, n_x, n_u = spec.dfa.n_states, T.n_x, T.n_u
    n_states = n_x * nq + 1
    sink = n_states - 1
    dt = _index_dtype(n_states)
    letters = cell_letters(abstraction, spec)
    active = active_states(spec)
    delta = spec.dfa.delta
    # rows of active states, cell by cell: row of (x̂, q, û) reads transition row x̂·n_u + û
    per_q: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for q in np.flatnonzero(active):
        target = (np.arange(n_x) * nq + delta[q, letters]).astype(dt)
        per_q[int(q)] = _band_rows(T, np.arange(n_x * n_u), target, sink)
    groups, lengths, cols, vals = [], [], [], []
    row_start = {q: np.concatenate(([0], np.cumsum(p[0]))) for q, p in per_q.items()}
    for x in range(n_x):
        for q in range(nq):
            if q in per_q:
                out_len, c, v = per_q[q]
                a, b = row_start[q][x * n_u], row_start[q][(x + 1) * n_u]
                groups.append(np.array([n_u]))
                lengths.append(out_len[x * n_u:(x + 1) * n_u])
                cols.append(c[a:b])
                vals.append(v[a:b])
            else:
                groups.append(np.array([1]))
                lengths.append(np.array([1]))
                cols.append(np.array([x * nq + q], dtype=dt))
                vals.append(np.array([1.0]))
    groups.append(np.array([1]))
    lengths.append(np.array([1]))
    cols.append(np.array([sink], dtype=dt))
    vals.append(np.array([1.0]))
    indptr, cols_a, vals_a, row_groups = _assemble(groups, lengths, cols, vals)
    return ExplicitModel(indptr, cols_a, vals_a, row_groups, np.zeros(n_states, dtype=np.int8),
                         _goal_mask(spec, n_x, n_states), n_x, nq, sink, 1)


def _goal_mask(spec: Spec, n_x: int, n_states: int) -> np.ndarray:
    goal = np.zeros(n_states, dtype=bool)
    goal[: n_x * spec.dfa.n_states] = np.tile(spec.dfa.accepting_mask(), n_x)
    goal[n_states - 1] = spec.problem == "violation"
    return goal


def product_game(abstraction: Abstraction, spec: Spec, neighbourhood: np.ndarray,
                 transitions: BandTransitions | None = None, tolerance: float = 0.0) -> ExplicitModel:
    """The turn-based stochastic game of issue 16 on D̂ ⊗ A.

    One Bellman step is three moves:

    1. Player I, in (x̂, q) (state ``x̂ · |Q| + q``), picks û ∈ Û′ and moves to
       the Player-II state (x̂, q, û);
    2. Player II picks ŵ ∈ Ŵ and nature draws x̂′ from T̂(· | x̂, û, ŵ): the
       choice ŵ is that distribution, over the chooser states (x̂′, q), with the
       exit and dropped mass to the failure sink;
    3. Player II, in the chooser state (x̂′, q), picks q′ ∈ Q′_ε(x̂′, q) and moves
       to the Player-I state (x̂′, q′).

    So ``<<0>> Pmax=? [F<=3H "goal"]`` (satisfaction: Player I maximises, Player
    II minimises) or ``<<0>> Pmin=? [F<=3H "goal"]`` (violation) at Player-I
    state (x̂, q) is the operator's V_H(x̂, q) with δ = 0.  The chooser layer is
    kept even where Q′_ε(x̂′, q) is a single state: skipping it would make some
    Bellman steps two moves long and break the uniform bound ``3H``.

    Parameters
    ----------
    abstraction, spec
        The abstraction and the property.
    neighbourhood
        Q′_ε as a mask ``(n_x, |Q|, |Q|)``: ``[x̂′, q, q′]`` ⇔ q′ ∈ Q′_ε(x̂′, q)
        (for example :meth:`Spec.neighbourhood`; tests pass a brute-force one).
    transitions
        The rows of :func:`band_transitions` (built here if omitted).
    tolerance
        Passed to :func:`band_transitions` when ``transitions`` is omitted.

    Returns
    -------
    ExplicitModel
        States: Player-I (x̂, q) for all cells and DFA states, then the Player-II
        states (x̂, q, û) and the chooser states (x̂′, q) of the active q, then the sink.
    """
    T = band_transitions(abstraction, tolerance) if transitions is None else transitions
    nq, n_x, n_u, n_w = spec.dfa.n_states, T.n_x, T.n_u, T.n_w
    nbh = np.asarray(neighbourhood, dtype=bool)
    if nbh.shape != (n_x, nq, nq):
        raise ValueError(f"neighbourhood has shape {nbh.shape}, expected {(n_x, nq, nq)}")
    active = np.flatnonzero(active_states(spec))
    L = active.size
    if L and not np.all(nbh[:, active, :].any(axis=2)):
        raise ValueError("Q′_ε(x̂′, q) is empty for some cell and active q")
    n_one = n_x * nq
    base2 = n_one
    baseC = base2 + n_x * L * n_u
    sink = baseC + n_x * L
    n_states = sink + 1
    dt = _index_dtype(n_states)
    groups, lengths, cols, vals = [], [], [], []
    # Player I: active (x̂, q) → (x̂, q, û); others loop
    ell = np.full(nq, -1)
    ell[active] = np.arange(L)
    x_idx = np.repeat(np.arange(n_x), nq)
    q_idx = np.tile(np.arange(nq), n_x)
    is_active = ell[q_idx] >= 0
    n_choice = np.where(is_active, n_u, 1)
    groups.append(n_choice)
    lengths.append(np.ones(int(n_choice.sum()), dtype=np.int64))
    first2 = base2 + (x_idx * L + np.maximum(ell[q_idx], 0)) * n_u
    one_cols = np.where(np.repeat(is_active, n_choice),
                        np.repeat(first2, n_choice) + _ranks(n_choice),
                        np.repeat(np.arange(n_one), n_choice))
    cols.append(one_cols.astype(dt))
    vals.append(np.ones(one_cols.size))
    # Player II (ŵ + nature): state (x̂, ℓ, û) has n_w choices, rows T.row(x̂, û, ŵ)
    if L:
        for x in range(n_x):
            rows = np.arange(x * n_u * n_w, (x + 1) * n_u * n_w)
            for i in range(L):
                out_len, c, v = _band_rows(T, rows, (baseC + np.arange(n_x) * L + i).astype(dt), sink)
                groups.append(np.full(n_u, n_w))
                lengths.append(out_len)
                cols.append(c)
                vals.append(v)
        # chooser (x̂′, ℓ): one choice per q′ ∈ Q′_ε(x̂′, q_ℓ)
        opts = nbh[:, active, :]                                  # (n_x, L, nq)
        xs, ls, qs = np.nonzero(opts)                             # C order: x, ℓ, q′ increasing
        groups.append(opts.sum(axis=2).ravel())
        lengths.append(np.ones(xs.size, dtype=np.int64))
        cols.append((xs * nq + qs).astype(dt))
        vals.append(np.ones(xs.size))
    groups.append(np.array([1]))
    lengths.append(np.array([1]))
    cols.append(np.array([sink], dtype=dt))
    vals.append(np.array([1.0]))
    indptr, cols_a, vals_a, row_groups = _assemble(groups, lengths, cols, vals)
    player = np.zeros(n_states, dtype=np.int8)
    player[base2:sink] = 1
    return ExplicitModel(indptr, cols_a, vals_a, row_groups, player, _goal_mask(spec, n_x, n_states),
                         n_x, nq, sink, 3)


def _ranks(counts: np.ndarray) -> np.ndarray:
    """0, 1, …, c−1 for every count c, concatenated."""
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    return np.arange(int(counts.sum())) - np.repeat(starts, counts)


# --------------------------------------------------------------------------- to Storm
def to_storm_matrix(model: ExplicitModel, chunk: int = 1 << 20):
    """The transition matrix as a ``stormpy`` sparse matrix with row groups (needs stormpy).

    Entries are fed in chunks of about ``chunk`` so that no Python list of the
    whole matrix is ever built.
    """
    import stormpy.datastructures as ds

    builder = ds.SparseMatrixBuilder[float](
        rows=model.n_rows, columns=model.n_states, entries=model.nnz, force_dimensions=True,
        has_custom_row_grouping=True, row_groups=model.n_states)
    group_starts = model.row_groups[:-1]
    r0 = 0
    while r0 < model.n_rows:
        r1 = int(np.searchsorted(model.indptr, model.indptr[r0] + chunk, side="right"))
        r1 = min(max(r1, r0 + 1), model.n_rows)
        a, b = int(model.indptr[r0]), int(model.indptr[r1])
        rows = np.repeat(np.arange(r0, r1), np.diff(model.indptr[r0:r1 + 1]))
        g0, g1 = np.searchsorted(group_starts, [r0, r1])
        builder.add_next_values(rows.tolist(), model.cols[a:b].tolist(), model.vals[a:b].tolist(),
                                group_starts[g0:g1].tolist())
        r0 = r1
    return builder.build()


def storm_labels(model: ExplicitModel, init_state: int | None = None):
    """``stormpy.models.StateLabeling`` with ``"goal"`` (and ``"init"`` if given)."""
    import stormpy.models as md

    labels = md.StateLabeling(model.n_states)
    labels.add_label("goal")
    for s in np.flatnonzero(model.goal):
        labels.add_label_to_state("goal", int(s))
    labels.add_label("init")
    if init_state is not None:
        labels.add_label_to_state("init", int(init_state))
    return labels


def to_storm(model: ExplicitModel, init_state: int | None = None):
    """A ``stormpy`` ``SparseMdp`` (one player) or ``SparseSmg`` (two players) of the model."""
    import stormpy.models as md

    components = md.SparseModelComponents[float](transition_matrix=to_storm_matrix(model),
                                                 state_labeling=storm_labels(model, init_state))
    if np.any(model.player != 0):
        components.state_player_indications = model.player.astype(int).tolist()
        return md.SparseSmg[float](components)
    return md.SparseMdp[float](components)
