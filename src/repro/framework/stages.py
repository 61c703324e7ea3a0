"""The stages of a run up to the synthesis, and what they share with the tasks.

    model ─► reduction ─► spec ─► checks before work (settings, memory, budgets)
          ─► relation (published and repaired, or Algorithm 1; verified at zero tolerance)
          ─► abstraction ─► synthesis with its sound certificate ─► initial state

Every stage is a plain function call on the values of the previous ones (:func:`build_setup`,
:func:`synthesis_stage`, :func:`initial_state`); :mod:`repro.tasks.experiment` composes them into a
run, :mod:`repro.api` into the Python API.
"""

from __future__ import annotations

import math
import resource
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any, Iterator, Mapping

import numpy as np
from flint import fmpq, fmpq_mat

from repro.base.immutable import deep_frozen
from repro.base.schemas import CacheSchema, RelationSchema, SolverSchema, SynthesisSchema
from repro.core.abstraction import Abstraction, band_widths, cells_along
from repro.core.models import Box, Game
from repro.core.precompile import Precompile, monte_carlo_jobs
from repro.core.reduction import Reduction
from repro.core.synthesis import SynthesisResult, check_rounding_charge, synthesize
from repro.core.truncation import gamma_n
from repro.errors import ConfigError, InitialStateError, RelationError, ReproError, SpecError
from repro.framework.build import (
    AbstractionInputs,
    Built,
    RunConfig,
    budget_from_config,
    build_objects,
    group,
    relation_from_config,
)
from repro.framework.cache import cached, content_key
from repro.framework.config import plain_config
from repro.relation import Relation
from repro.relation import exact as X
from repro.relation.record import check_eps_range, check_M_tilde
from repro.spec.automata import Labelling, Spec

GIB = 2.0 ** 30
BYTES_PER_ENTRY = 4  # the paper stores single-precision floats


_plain = plain_config


@dataclass
class Timer:
    """Wall time per stage, in seconds."""

    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the enclosed block under ``name``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0


@dataclass
class InitialState:
    """The abstract initial state of a run and the guarantees at it."""

    x0: np.ndarray
    cell: int
    x0_hat: np.ndarray
    q0_bar: int
    value: float
    projection_cell: int
    projection_value: float | None
    best_cell: int
    best_value: float
    related_cells: int


def project_initial(x0: np.ndarray, reduction: Reduction, relation: Relation) -> np.ndarray:
    """(PᵀMP)⁻¹PᵀM x0: the x̂ minimising ‖x0 − P x̂‖_M (Remark 4.2)."""
    P, M = reduction.P, relation.M
    return np.linalg.solve(P.T @ M @ P, P.T @ M @ x0)


#: How far (in cell sizes) round-off may put the projection of a point of the closed region outside it.
SNAP_CELLS = 1e-9


def snap_to_region(x_hat: np.ndarray, abstraction: Abstraction) -> np.ndarray:
    """A point within :data:`SNAP_CELLS` cell sizes outside the closed region, moved onto its boundary.

    The projection (PᵀMP)⁻¹PᵀM x0 of an x0 on the region's boundary can land a few ulps
    outside it (a point on the closed boundary is inside).  The cell chosen this way is only
    a candidate: whether it is related to x0 is checked exactly afterwards.
    """
    box, eta = abstraction.grid.box, abstraction.grid.eta
    slack = SNAP_CELLS * eta
    near = np.all((x_hat >= box.lo - slack) & (x_hat <= box.hi + slack))
    return np.clip(x_hat, box.lo, box.hi) if near else x_hat


@dataclass(frozen=True)
class InitialCells:
    """Where a run starts, before any value is known: x̂0's cell, q̄0 and the related cells."""

    x0: np.ndarray
    cell: int
    q0_bar: int
    projection_cell: int
    related: np.ndarray


def exact_output(game: Game, x: np.ndarray) -> list[fmpq]:
    """h(x) = C x in exact rational arithmetic (no rounding).

    Parameters
    ----------
    game
        The concrete game (its output matrix C).
    x
        A state, shape ``(s,)``; finite.

    Returns
    -------
    list of fmpq
        The q coordinates of C x, each float entry of C and x taken as its exact rational.
    """
    qC, qx = X.qmat(game.C), X.qmat(np.asarray(x, float).reshape(-1, 1))
    y = qC * qx
    return [y[k, 0] for k in range(y.nrows())]


def _side_holds(side, y: fmpq) -> bool:
    """y ∈ the interval ``side``, decided exactly, open and closed ends as :meth:`Interval.contains`."""
    if not math.isinf(side.lo):
        lo = X.q(side.lo)
        if y < lo or (y == lo and not side.lo_closed):
            return False
    elif side.lo > 0:               # (+inf, …): holds nothing
        return False
    if not math.isinf(side.hi):
        hi = X.q(side.hi)
        if y > hi or (y == hi and not side.hi_closed):
            return False
    elif side.hi < 0:
        return False
    return True


def exact_label(labelling: Labelling, y: list[fmpq]) -> int:
    """The letter L(y) of an exact rational output y, the membership of every box decided exactly.

    The same sets as :meth:`repro.spec.automata.Labelling.label` (each end compared as the
    exact rational of its float, open and closed ends respected), but on the exact y rather
    than on a rounded one: fl(0.1 + 0.2) = 0.30000000000000004 lies in [0.30000000000000004, 2],
    the exact 0.1 + 0.2 of the two floats does not.

    Parameters
    ----------
    labelling
        The property's labelling L.
    y
        An output, q exact rationals (:func:`exact_output`).

    Returns
    -------
    int
        The index of the letter whose set holds y.

    Raises
    ------
    SpecError
        If no letter holds y (the letters partition R^q, checked when the labelling is built,
        so this does not happen).
    """
    lab = labelling
    if len(y) != lab.q:
        raise SpecError(f"an output with {len(y)} coordinates for a labelling of {lab.q}", key="spec.labels")
    hit = -1
    for i, regions in enumerate(lab.regions):
        if any(all(_side_holds(side, y[k]) for k, side in enumerate(r.sides)) for r in regions):
            hit = i                         # the last letter that holds y, as Labelling.label
    if hit < 0:
        raise SpecError(f"no letter labels the output {[int(v.p) / int(v.q) for v in y]}", key="spec.labels",
                        fix="extend a letter to cover it, or add a letter `else`")
    return hit


def initial_dfa_state(x0: np.ndarray, game: Game, spec: Spec) -> int:
    """q̄0 = τ(q0, L(h(x0))), with the letter decided exactly (one home for every task).

    L(h(x0)) is :func:`exact_label` of :func:`exact_output`: the exact C x0 of the float entries
    of C and x0, compared exactly with the ends of the label sets.  A rounded fl(C x0) could land
    on the other side of an end and certify a run that has already reached (or left) the goal.
    :func:`initial_cells` and the unbounded record at x0 (:mod:`repro.tasks.unbounded`) both use it.

    Returns
    -------
    int
        The index of q̄0 in ``spec.dfa.states``.
    """
    letter = exact_label(spec.labelling, exact_output(game, x0))
    return int(spec.dfa.delta[spec.dfa.initial, letter])


#: Cells per block of the float pre-filter of :func:`related_cells` (bounds its temporaries).
RELATED_BLOCK = 1 << 16

#: Relative band around ε² inside which relatedness is always decided in rational arithmetic,
#: beyond the rigorous float error bound (which alone would suffice).
RELATED_BAND = 1e-6


def squared_distance_exact(x0: np.ndarray, centre: np.ndarray, P: np.ndarray, M: np.ndarray) -> fmpq:
    """(x0 − P c)ᵀ M (x0 − P c) in exact rational arithmetic on the floats x0, c, P, M (an ``fmpq``)."""
    e = X.qmat(np.asarray(x0, float).reshape(-1, 1)) - X.qmat(P) * fmpq_mat(
        [[X.q(float(v))] for v in np.asarray(centre, float).ravel()])
    return (e.transpose() * X.qmat(M) * e)[0, 0]


def related_cells(x0: np.ndarray, centers: np.ndarray, P: np.ndarray, M: np.ndarray, epsilon: float,
                  exact_cells: tuple[int, ...] = ()) -> np.ndarray:
    """The mask of the cells whose centre c satisfies ‖x0 − P c‖_M ≤ ε, decided exactly.

    The decision is (x0 − P c)ᵀ M (x0 − P c) ≤ ε² on the exact rationals of the floats x0, c,
    P, M and ε.  For speed (grids of ~10⁶ cells) the squared distance is first computed in
    floats with a rigorous bound on its error: Pc by any summation order, FMA or not,
    within γ_n |c||P|ᵀ (Higham, Thm 3.4), the subtraction within u|e|, the quadratic form
    within γ_{s²+2s+2} |e|ᵀ|M||e|, and the error of e carried through as rᵀ|M|(2|e| + r); this
    bound (doubled, to cover its own rounding) plus :data:`RELATED_BAND` · ε² is the band
    inside which a cell is decided in rational arithmetic.  Outside it the float verdict is
    the exact one.  A non-finite float distance is decided exactly too.  The cells in
    ``exact_cells`` (the chosen x̂0, the projection) are always decided exactly.

    Parameters
    ----------
    x0
        The concrete initial state, shape ``(s,)``.
    centers
        The cell centres x̂, shape ``(N, n)``.
    P, M, epsilon
        The reduction's P (``(s, n)``), the relation's M (``(s, s)``) and ε.
    exact_cells
        Cell indices decided in rational arithmetic whatever their float distance (indices
        outside ``range(N)``, such as -1 for "outside the region", are ignored).

    Returns
    -------
    numpy.ndarray
        Boolean mask of shape ``(N,)``: True exactly where (x0 − P x̂)ᵀ M (x0 − P x̂) ≤ ε².
    """
    x0 = np.asarray(x0, float)
    centers = np.asarray(centers, float)
    P, M = np.asarray(P, float), np.asarray(M, float)
    s, n = P.shape
    eps = float(epsilon)
    eps2 = eps * eps
    g_pc = gamma_n(n + 1)
    g_quad = gamma_n(s * s + 2 * s + 2)
    absP, absM = np.abs(P), np.abs(M)
    tiny = (s * s + s * n + 4) * 2.0 ** -1000          # underflow of the products
    related = np.zeros(centers.shape[0], dtype=bool)
    undecided: list[np.ndarray] = []
    with np.errstate(over="ignore", invalid="ignore"):
        for start in range(0, centers.shape[0], RELATED_BLOCK):
            c = centers[start:start + RELATED_BLOCK]
            e = x0 - c @ P.T
            d2 = np.einsum("bi,ij,bj->b", e, M, e)
            ae = np.abs(e)
            r = g_pc * (np.abs(c) @ absP.T) + 2.0 ** -52 * ae
            bound = (g_quad * np.einsum("bi,ij,bj->b", ae, absM, ae)
                     + np.einsum("bi,ij,bj->b", r, absM, 2.0 * ae + r))
            band = 2.0 * bound + RELATED_BAND * eps2 + tiny
            far = np.abs(d2 - eps2) > band                # False for NaN: decided exactly
            related[start:start + c.shape[0]] = far & (d2 < eps2)
            undecided.append(start + np.flatnonzero(~far))
    cells = set(np.concatenate(undecided).tolist()) if undecided else set()
    cells |= {int(k) for k in exact_cells if 0 <= int(k) < centers.shape[0]}
    eps2_q = X.q(eps) ** 2
    for k in sorted(cells):
        related[k] = squared_distance_exact(x0, centers[k], P, M) <= eps2_q
    return related


def initial_cells(x0: np.ndarray, x0_hat: np.ndarray | None, game: Game, abstraction: Abstraction,
                  reduction: Reduction, relation: Relation, spec: Spec) -> InitialCells:
    """Check the initial state and locate x̂0 (cheap: call it before the synthesis).

    x̂0 is the cell of Π_x((PᵀMP)⁻¹PᵀM x0), or the cell of ``x0_hat`` when it is pinned;
    q̄0 = τ(q0, L(h(x0))); every cell whose centre x̂ satisfies ‖x0 − P x̂‖_M ≤ ε is related.

    What the certificate rests on is decided exactly, on the exact rationals of the floats:

    * the letter L(h(x0)) of q̄0, from the exact C x0 (:func:`initial_dfa_state`);
    * relatedness, (x0 − P x̂)ᵀ M (x0 − P x̂) ≤ ε², for the chosen x̂0, the projection's cell
      and every cell of ``related`` (:func:`related_cells`: a float pre-filter with a rigorous
      error bound, rationals near the boundary).

    Where x̂0 lies (the float projection, its snap onto the region, the cell of a pinned
    ``x0_hat``) is a choice, not a decision: any cell is a sound start once its relatedness
    to x0 is decided exactly, which it is.

    Raises
    ------
    InitialStateError
        If x0 or x0_hat has the wrong dimension or a non-finite coordinate, or the chosen
        x̂0 is outside the region or not related to x0 (exactly: ‖x0 − P x̂0‖²_M > ε²).
    """
    if x0.shape != (game.s,):
        raise InitialStateError(f"x0 has {x0.size} coordinates, the model has {game.s} states",
                                key="initial.x0", fix=f"give x0 (initial.x0) {game.s} coordinates")
    if not np.all(np.isfinite(x0)):
        raise InitialStateError(f"x0 = {x0.tolist()} has a non-finite coordinate", key="initial.x0",
                                fix="give x0 (initial.x0) finite coordinates (no nan, inf)")
    if x0_hat is not None:
        x0_hat = np.asarray(x0_hat, float)
        if x0_hat.shape != (abstraction.grid.dim,) or not np.all(np.isfinite(x0_hat)):
            raise InitialStateError(f"x0_hat = {x0_hat.tolist()} is not a point of the abstract state space "
                                    f"(dimension {abstraction.grid.dim})", key="initial.x0_hat",
                                    fix=f"give {abstraction.grid.dim} finite coordinates, or null for Π_x")
    grid, centers = abstraction.grid, abstraction.centers
    proj = snap_to_region(project_initial(x0, reduction, relation), abstraction)
    proj_cell = int(grid.locate(proj)[0])
    chosen = proj if x0_hat is None else x0_hat
    key = "initial.x0" if x0_hat is None else "initial.x0_hat"
    cell = int(grid.locate(chosen)[0])
    if cell < 0:
        raise InitialStateError(f"the abstract initial state {np.round(chosen, 6).tolist()} lies "
                                "outside the region of interest", key=key,
                                fix="pick x0 inside the region abstraction.region (mapped by P)")
    related = related_cells(x0, centers, reduction.P, relation.M, relation.epsilon,
                            exact_cells=(cell, proj_cell))
    if not related[cell]:
        d2 = squared_distance_exact(x0, centers[cell], reduction.P, relation.M)
        raise InitialStateError(
            f"x0 is not related to the abstract state {centers[cell].tolist()}: "
            f"‖x0 − P x̂0‖_M = {math.sqrt(int(d2.p) / int(d2.q)):.17g} > ε = {relation.epsilon!r} "
            "(decided exactly)", key=key,
            fix="choose x0_hat in a cell whose centre is within ε of x0 (or null for Π_x)")
    q0_bar = initial_dfa_state(x0, game, spec)
    return InitialCells(x0, cell, q0_bar, proj_cell, related)


def initial_state(x0: np.ndarray, x0_hat: np.ndarray | None, game: Game, abstraction: Abstraction,
                  reduction: Reduction, relation: Relation, spec: Spec,
                  result: SynthesisResult) -> InitialState:
    """Choose x̂0, compute q̄0 = τ(q0, L(h(x0))) and the guarantees (see :func:`initial_cells`).

    The best guarantee is taken over every related cell: all of them are sound starts.  q̄0 and
    the relatedness of x̂0, of the projection's cell (``projection_value`` is None when it is not
    related) and of every candidate of the best guarantee are decided exactly.
    """
    at = initial_cells(x0, x0_hat, game, abstraction, reduction, relation, spec)
    values = result.V[at.q0_bar]
    candidates = np.flatnonzero(at.related)
    pick = np.argmax if result.problem == "satisfaction" else np.argmin
    best = int(candidates[pick(values[candidates])])
    proj = at.projection_cell
    return InitialState(
        x0=x0, cell=at.cell, x0_hat=abstraction.centers[at.cell], q0_bar=at.q0_bar,
        value=float(values[at.cell]), projection_cell=proj,
        projection_value=float(values[proj]) if proj >= 0 and at.related[proj] else None,
        best_cell=best, best_value=float(values[best]), related_cells=int(at.related.sum()))


def relation_verify_kwargs(cfg: RelationSchema | Mapping, points: Abstraction | AbstractionInputs
                           ) -> dict[str, Any]:
    """The arrays and settings the verifier checks a relation against (one home).

    ``points``: the abstraction, or its inputs before it is built (the grid, Û′ and Ŵ).
    """
    rs = group(RelationSchema, cfg, "relation")
    M_tilde = check_M_tilde(rs.M_tilde, points.w_hat.shape[1])
    return dict(eta=points.grid.eta, u_prime_points=points.u_hat,
                w_hat_points=points.w_hat, x_hat_points=points.centers, M_tilde=M_tilde,
                eps_tilde=None if rs.eps_tilde is None else float(rs.eps_tilde),
                chi2_reading=str(rs.chi2_reading or RelationSchema.chi2_reading))


def build_relation(cfg: RelationSchema | Mapping, game: Game, reduction: Reduction,
                   points: Abstraction | AbstractionInputs, solver: str | None = None,
                   u_prime: Box | None = None) -> Relation:
    """The relation of the run: published (``M`` given, not yet verified) or found by Algorithm 1.

    ``solver`` is the ``solver`` group's choice; ``relation.solver`` overrides it.  Algorithm 1 uses
    ``relation.R_tilde`` as the interface's input map R̃ when it is given (default (BᵀB)⁻¹BᵀPB̂_r,
    Remark 4.3), and ``relation.R_r`` as R̂_r (``optimal``, ``reduction`` or a matrix).
    """
    rs = group(RelationSchema, cfg, "relation")
    if rs.M is not None:
        return replace(relation_from_config(rs, game, reduction.game_r.m), u_prime=u_prime)
    if rs.eps_range is None:
        raise ConfigError("a relation config needs either M (published) or eps_range (Algorithm 1)",
                          key="relation", fix="use relation=paper_* or relation=sdp")
    from repro.relation import find_relation
    eps_range = check_eps_range(rs.eps_range)
    return find_relation(
        game, reduction, **relation_verify_kwargs(rs, points), delta=float(rs.delta),
        eps_range=list(eps_range), solver=str(rs.solver or solver or SolverSchema.name),
        kappa_grid=rs.kappa_grid, n_kappa=int(rs.n_kappa), n_refine=int(rs.n_refine), eps_tol=float(rs.eps_tol),
        R_r="optimal" if rs.R_r is None else rs.R_r, u_prime=u_prime,
        R_tilde=None if rs.R_tilde is None else np.asarray(rs.R_tilde, float))


def is_published(relation: Relation) -> bool:
    """A relation printed in the paper (``source: paper_*``), repaired before use if needed."""
    return str(relation.source).startswith("paper_")


#: Largest exact residual of an equation of (4.4)–(4.8), relative to the size of its terms, that a
#: problem accepts; the verifier's γ5 charges what remains (least squares leaves ~1e-16).
REDUCTION_TOL = 1e-9

_GAME_FIELDS = ("A", "B", "C", "D", "E", "F", "c")


def check_problem(game: Game, reduction: Reduction, abstraction: Abstraction, relation: Relation) -> None:
    """Refuse pieces of a problem that do not belong together, naming the mismatch.

    The verifier reads the concrete game and the reduction; the Bellman operator and the
    controller read ``abstraction.game``.  So the abstraction must be built on the reduced game
    with the relation's R̂_r, and the reduction must be one of this game: each equation of
    (4.4)–(4.8) holds up to :data:`REDUCTION_TOL` (relative) in exact arithmetic.

    Raises
    ------
    RelationError
        Naming the piece and what differs.
    """
    from repro.relation import reduction_residuals

    if reduction.P.shape[0] != game.s:
        raise RelationError(f"the reduction's P has {reduction.P.shape[0]} rows, the game {game.s} states",
                            key="reduction.P", fix="reduce this game (repro.reduce_game(game, P))")
    scale = max([1.0] + [float(np.max(np.abs(np.asarray(getattr(game, f), float)), initial=0.0))
                         for f in ("A", "B", "D", "E", "C", "F", "c")])
    for name, residual in reduction_residuals(game, reduction).items():
        if residual > REDUCTION_TOL * scale:
            raise RelationError(
                f"the reduction is not one of this game: its equation {name} of (4.4)–(4.8) has an exact "
                f"residual of {residual:.3g}", key="reduction",
                fix="build the reduction from this game (repro.reduce_game(game, P)); do not edit its matrices")
    r_game, a_game = reduction.game_r, abstraction.game
    R_expected = r_game.R if relation.R_r is None else np.asarray(relation.R_r, float).reshape(r_game.R.shape[0], -1)
    if relation.R_r is not None and not np.array_equal(R_expected, r_game.R):
        raise RelationError(
            f"the relation was established with R̂_r = {np.round(R_expected, 6).tolist()}, the reduction has "
            f"R̂_r = {np.round(r_game.R, 6).tolist()}", key="relation.R_r",
            fix="use reduction.with_R_r(relation.R_r) and build the abstraction on its game_r")
    mismatched = [f for f in _GAME_FIELDS if not np.array_equal(np.asarray(getattr(a_game, f), float),
                                                                 np.asarray(getattr(r_game, f), float))]
    if not np.array_equal(np.asarray(a_game.R, float), np.asarray(R_expected, float)):
        mismatched.append("R")
    if not (np.array_equal(a_game.U.lo, r_game.U.lo) and np.array_equal(a_game.U.hi, r_game.U.hi)):
        mismatched.append("U")
    if not (np.array_equal(a_game.W.lo, r_game.W.lo) and np.array_equal(a_game.W.hi, r_game.W.hi)):
        mismatched.append("W")
    if (a_game.nonlinearity, tuple(a_game.slope_bounds)) != (r_game.nonlinearity, tuple(r_game.slope_bounds)):
        mismatched.append("nonlinearity")
    if mismatched:
        raise RelationError(
            f"the abstraction is not built on the reduced game of this problem: {', '.join(mismatched)} differ",
            key="abstraction", fix="build the abstraction on reduction.game_r (with the relation's R̂_r)")


#: Verifications and repairs by content (a cache of the computation, never a token of trust).
_VERIFIED: dict[str, tuple[Relation, dict[str, Any] | None]] = {}


def _verification_key(game: Game, reduction: Reduction, relation: Relation, kw: Mapping) -> str:
    parts = [relation.M, relation.K, relation.L, float(relation.epsilon), float(relation.delta),
             None if relation.kappa is None else float(relation.kappa), relation.R_tilde, relation.R_r,
             relation.u_prime, str(relation.source)]
    return content_key("verification", game, reduction, parts, dict(kw))


def _repaired(relation: Relation, verify, key: str, cache_cfg: CacheSchema | Mapping | None
              ) -> tuple[Relation, dict[str, Any]]:
    """:func:`repro.relation.repair_relation`, cached by content; a cached result is re-verified."""
    from repro.relation import repair_relation

    def compute() -> Relation:
        rel, record = repair_relation(replace(relation, verification=None), verify)
        return replace(rel, search={"repair": record})

    if cache_cfg is None:
        rel = compute()
    else:
        rel, hit = cached("repair", key, compute, cache_cfg, kind="Relation")
        if hit:
            rel = replace(rel, verification=verify(rel))
            if not rel.verification["valid"] and (rel.search or {}).get("repair", {}).get("repaired"):
                rel = compute()                        # a cached repair that no longer verifies: redo it
    record = dict((rel.search or {}).get("repair") or {})
    return replace(rel, search=relation.search), record


def verified_relation(cfg: RelationSchema | Mapping, game: Game, reduction: Reduction,
                      points: Abstraction | AbstractionInputs, relation: Relation, require_verified: bool = True,
                      cache_cfg: CacheSchema | Mapping | None = None) -> tuple[Relation, dict[str, Any] | None]:
    """Verify a relation at zero tolerance, every time; repair a published one that fails as printed.

    A ``verification`` the relation already carries is never trusted: the exact verifier runs
    on this game, reduction and abstraction (its result is memoised by the content of all it
    reads).  Returns the relation to use (its ``verification`` is that relation's) and the
    repair record (None when the relation is not a published one).  The repair of a published
    relation (a scan of hundreds of candidates) is cached on disk by content (``cache_cfg``);
    a cached repair is verified again before it is used.

    Raises
    ------
    RelationError
        When the relation does not verify (after repair for a published one) and
        ``relation.allow_unverified`` is not set: with the failed conditions and margins.
        ``require_verified=False`` (tasks that check the engine and certify nothing, such as
        ``game_check``) records the verdict and goes on without a warning.
    """
    from repro.relation import verify_relation

    rs = group(RelationSchema, cfg, "relation")
    kw = relation_verify_kwargs(rs, points)

    def verify(rel: Relation) -> dict[str, Any]:
        return verify_relation(game, reduction, rel, **kw)

    key = _verification_key(game, reduction, relation, kw)
    hit = _VERIFIED.get(key)
    if hit is not None:
        relation, repair = replace(hit[0], search=relation.search), hit[1]
    else:
        repair = None
        if is_published(relation):
            relation, repair = _repaired(relation, verify, key, cache_cfg)
        else:
            relation = replace(relation, verification=verify(relation))
        if len(_VERIFIED) > 256:
            _VERIFIED.clear()
        _VERIFIED[key] = (replace(relation, search=None), repair)
        # the repaired relation carries its own verification: given again (a Problem of this setup), a hit
        _VERIFIED.setdefault(_verification_key(game, reduction, relation, kw), (replace(relation, search=None), repair))
    ver = relation.verification or {}
    if not ver.get("valid") and require_verified:
        margins = ver.get("margins", {})
        failed = ", ".join(f"{k} ({margins.get(k, float('nan')):.3g})" for k in ver.get("failed", []))
        msg = f"the relation ({relation.source}) does not verify: failed {failed or ver.get('reason')}"
        closest = (repair or {}).get("closest_attempt")
        if repair is not None:
            msg += " as printed, and no repair of printing size verifies"
            if closest:
                msg += (f" (closest: M changed by {closest['t']:.3g} with ε raised to {closest['epsilon']:.4g} "
                        "still fails " + ", ".join(f"{k} ({v:.3g})" for k, v in closest["margins"].items()) + ")")
        if not bool(rs.allow_unverified):
            raise RelationError(msg + "; no guarantee can be given", key="relation",
                                fix="fix the relation (or use relation=sdp); relation.allow_unverified=true "
                                    "runs anyway and reports value_unverified instead of a guarantee")
        warnings.warn(msg + ": relation.allow_unverified=true, so the run reports value_unverified "
                      "and no guarantee", UserWarning, stacklevel=2)
    return relation, repair


def peak_rss_gib() -> float:
    """Peak resident memory of this process so far, in GiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / GIB


def memory_gib(abstraction: Abstraction, spec: Spec) -> dict[str, float]:
    """Dense kernel and policy memory as the paper counts them (4 bytes per entry)."""
    policy_entries = abstraction.n_states * spec.dfa.n_states * spec.horizon
    return {"dense_kernel": abstraction.dense_kernel_entries() * BYTES_PER_ENTRY / GIB,
            "policy": policy_entries * BYTES_PER_ENTRY / GIB}


def unreduced_sizes(cfg: Mapping) -> dict[str, int]:
    """Grid sizes of the abstraction built without reduction (``unreduced`` block)."""
    def count(box: Mapping, eta, key: str) -> int:
        lo, hi = np.asarray(box["lo"], float), np.asarray(box["hi"], float)
        steps = np.broadcast_to(np.asarray(eta, float), lo.shape)
        return math.prod(cells_along(a, b, e, key) for a, b, e in zip(lo, hi, steps))
    return {"states": count(cfg["region"], cfg["eta"], "unreduced.eta") + 1,
            "inputs": count(cfg["u"], cfg["u"]["eta"], "unreduced.u.eta"),
            "adversary_inputs": count(cfg["w"], cfg["w"]["eta"], "unreduced.w.eta")}


def unreduced_memory_gib(cfg: Mapping) -> float:
    """Dense kernel memory without reduction, |X̂|²·|Û|·|Ŵ| at 4 bytes (Section 6.1)."""
    n = unreduced_sizes(cfg)
    return n["states"] ** 2 * n["inputs"] * n["adversary_inputs"] * BYTES_PER_ENTRY / GIB


@dataclass(frozen=True)
class Setup:
    """Game, reduction, property, verified relation and abstraction of one run (read-only).

    ``repair`` is the repair record of a published relation (None otherwise);
    ``verified`` tells whether the relation verifies at zero tolerance (only
    ``relation.allow_unverified`` lets an unverified one through).
    """

    game: Game
    reduction: Reduction
    spec: Spec
    relation: Relation
    abstraction: Abstraction
    cache_hits: Mapping[str, bool] = field(default_factory=dict)
    repair: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "cache_hits", deep_frozen(dict(self.cache_hits)))
        object.__setattr__(self, "repair", None if self.repair is None else deep_frozen(dict(self.repair)))

    @property
    def verified(self) -> bool:
        """The relation verifies at zero tolerance."""
        return bool((self.relation.verification or {}).get("valid"))


def build_setup(cfg: RunConfig | Mapping | Built, timer: Timer | None = None, require_verified: bool = True
                ) -> Setup:
    """The stages up to the abstraction: the run's objects, the relation, the abstraction.

    ``cfg`` is the run's :class:`~repro.framework.build.RunConfig` (a composed config is validated
    into one here), or its :class:`~repro.framework.build.Built` objects.  The relation is the
    published one (verified at zero tolerance, repaired if it fails as printed) or Algorithm 1's
    (cached by content, verified), both checked on the grid and input points of the
    ``abstraction`` block; R̂_r follows the relation (eq. (4.17)) and the abstraction is then
    built once, on the reduced game with it.  Stages are timed under ``model``, ``relation`` and
    ``abstraction``.  ``require_verified=False``: see :func:`verified_relation`.
    """
    from repro.framework.cache import fingerprint

    timer = timer or Timer()
    with timer.stage("model"):
        built = cfg if isinstance(cfg, Built) else build_objects(cfg)
    run, game, reduction, spec = built.run, built.game, built.reduction, built.spec
    u_prime, points = built.u_prime, built.inputs
    check_before_work(built)
    hits: dict[str, bool] = {}
    with timer.stage("relation"):
        if run.relation.M is not None:
            relation = build_relation(run.relation, game, reduction, points, u_prime=u_prime)
        else:  # Algorithm 1: cached by the content of everything it reads
            search = {k: v for k, v in dict(run.plain.get("relation") or {}).items() if k != "allow_unverified"}
            key = content_key("relation", fingerprint(game), fingerprint(reduction),
                              fingerprint(points.grid), points.u_hat, points.w_hat, search,
                              run.plain.get("solver"))
            relation, hits["relation"] = cached(
                "relation", key, lambda: build_relation(run.relation, game, reduction, points, run.solver.name,
                                                        u_prime),
                run.cache, kind="Relation")
        if relation.R_r is not None:
            reduction = reduction.with_R_r(relation.R_r)
        relation, repair = verified_relation(run.relation, game, reduction, points, relation, require_verified,
                                             cache_cfg=run.cache)
    with timer.stage("abstraction"):
        abstraction = points.build(reduction.game_r)     # on the R̂_r of the relation (eq. (4.17))
    warn_label_gaps(spec, abstraction)
    check_problem(game, reduction, abstraction, relation)
    return Setup(game, reduction, spec, relation, abstraction, hits, repair)


def check_before_work(built: Built) -> None:
    """Every check that needs no heavy work: Monte Carlo settings, memory and work budgets.

    Raises
    ------
    ReproError
        Naming the key (``validation.*``, ``executor.*``, ``resources.*``, the sizes' keys).
    """
    from repro.core.resources import check_memory, check_monte_carlo
    from repro.core.validation import check_settings

    run = built.run
    val = run.validation
    mc = bool(val.enabled) and run.task != "game_check"
    store = bool(run.synthesis.store_adversary)
    if mc:
        check_settings(val, run.executor, store_adversary=store)
    pts = built.inputs
    check_memory(run_sizes(built.reduction.game_r, pts.grid, pts.u_hat, pts.w_hat, built.spec, built.game),
                 built.budget, store_adversary=store, block_size=int(val.block_size), with_monte_carlo=mc)
    if mc:
        check_monte_carlo(int(val.n_runs), built.spec.horizon, built.budget)


def run_sizes(game_r: Game, grid, u_hat: np.ndarray, w_hat: np.ndarray, spec: Spec, game: Game):
    """The sizes that drive a run's memory (:class:`repro.core.resources.Sizes`)."""
    from repro.core.resources import Sizes

    dfa = spec.dfa
    return Sizes(cells=grid.size, inputs=u_hat.shape[0], adversary_inputs=w_hat.shape[0],
                 state_dim=grid.dim, dfa_states=dfa.n_states,
                 live_states=int((dfa.can_reach_accepting() & ~dfa.accepting_mask()).sum()),
                 horizon=spec.horizon, band_widths=band_widths(game_r, grid), noise_dim=game.d,
                 adversary_dim=game.p)


def check_abstraction_memory(abstraction: Abstraction, spec: Spec, run: RunConfig, *,
                             with_monte_carlo: bool = False, game: Game | None = None) -> None:
    """The memory check of :func:`check_before_work` for an abstraction that is already built."""
    from repro.core.resources import check_memory

    sizes = run_sizes(abstraction.game, abstraction.grid, abstraction.u_hat, abstraction.w_hat, spec,
                      game or abstraction.game)
    check_memory(sizes, budget_from_config(run.resources), store_adversary=bool(run.synthesis.store_adversary),
                 block_size=int(run.validation.block_size), with_monte_carlo=with_monte_carlo)


def output_range(abstraction: Abstraction) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box of the outputs ĥ(x̂) = Ĉ_r x̂ over the region of interest (interval arithmetic)."""
    C = abstraction.game.C
    box = abstraction.grid.box
    lo = np.minimum(C * box.lo, C * box.hi).sum(axis=1)
    hi = np.maximum(C * box.lo, C * box.hi).sum(axis=1)
    return lo, hi


def warn_label_gaps(spec: Spec, abstraction: Abstraction) -> None:
    """Warn when ``else`` absorbs a bounded gap between the other letters inside the region."""
    gaps = spec.labelling.gaps(*output_range(abstraction))
    if gaps:
        name = spec.labelling.letters[spec.labelling.rest]
        warnings.warn(f"[spec.labels] the letter {name!r} (else) also labels the bounded set(s) "
                      f"{', '.join(gaps)} between the other letters, inside the outputs the region "
                      "can produce; if that is not intended, give those outputs a letter",
                      UserWarning, stacklevel=2)


@dataclass
class Certificate:
    """The synthesis results of a run.

    Attributes
    ----------
    result
        The run's operator (``synthesis.operator``): its policy and adversary drive the
        controller, ``values.npz``, ``policy.npz`` and the Monte Carlo.
    sound
        The sound operator's values *for that policy*: ``result`` itself when the run's
        operator is sound or δ = 0 (the two operators then coincide), else the sound
        evaluation of the paper operator's policy.  ``guarantee`` comes from here.
    paper
        The paper operator's values (eqs. (5.9)/(5.17)) when δ > 0, else None:
        ``guarantee_paper_operator``, valid under Assumption 5.2 only.
    """

    result: SynthesisResult
    sound: SynthesisResult
    paper: SynthesisResult | None


def label_epsilon(relation: Relation) -> float:
    """The ε that sizes Q'_ε: the relation's, widened by the reduction's output residual (Ĉ_r − CP)
    when its equation holds only up to rounding (the verifier's ``epsilon_output``)."""
    out = (relation.verification or {}).get("epsilon_output")
    return float(relation.epsilon) if out is None else max(float(relation.epsilon), float(out))


def notice_compiling() -> None:
    """"compiling kernels (first run only)…" on stdout when numba compiles a kernel (not when it loads one)."""
    from repro.base.progress import compile_notice

    compile_notice()


def synthesis_stage(setup: Setup, syn_cfg: SynthesisSchema | Mapping, cache_cfg: CacheSchema | Mapping | None,
                    hits: dict[str, bool] | None = None) -> Certificate:
    """Synthesise with ``synthesis.operator`` and compute the sound certificate (cached by content)."""
    from repro.core.operators import operator_named
    from repro.framework.cache import fingerprint

    syn = group(SynthesisSchema, syn_cfg, "synthesis")
    op = operator_named(str(syn.operator))
    notice_compiling()
    store = bool(syn.store_adversary)
    ab, spec, rel = setup.abstraction, setup.spec, setup.relation
    hits = {} if hits is None else hits
    eps = label_epsilon(rel)
    # σ and the centres are derived from the init fields, and hashed too: the key holds what the kernel reads
    base = (fingerprint(ab), ab.sigma, ab.centers, fingerprint(spec), eps, float(rel.delta))
    share = float(syn.max_rounding_share)
    # the certificate (the sound operator) charges the rounding: a cached result is refused as a computed one
    check_rounding_charge(ab.rounding_bound, spec.horizon, share)

    def compute(op: str, keep: bool, policy: np.ndarray | None) -> SynthesisResult:
        return synthesize(ab, spec, eps, rel.delta, operator=op, policy=policy, store_adversary=keep,
                          max_rounding_share=share)

    def run(op: str, keep: bool, policy: np.ndarray | None = None, tag: str = "synthesis") -> SynthesisResult:
        key = content_key("synthesis", *base, op, keep, policy)
        res, hit = cached("synthesis", key, lambda: compute(op, keep, policy), cache_cfg, kind="SynthesisResult")
        if hit and not _answers(res, op, policy):
            warnings.warn(f"the cached synthesis {key[:12]}… does not answer this problem (operator, property, "
                          "ε, δ or shape differ); recomputed", RuntimeWarning, stacklevel=2)
            res, hit = compute(op, keep, policy), False
        hits[tag] = hit
        return res

    def _answers(res: SynthesisResult, op: str, policy: np.ndarray | None) -> bool:
        """A cached result is used only for the question it answers (its key is checked on load too)."""
        shape = (spec.dfa.n_states, ab.grid.size)
        return (res.operator == op and res.problem == spec.problem and res.evaluated == (policy is not None)
                and res.epsilon == eps and res.delta == float(rel.delta)
                and res.V.shape == shape and res.policy.shape == (spec.horizon, *shape)
                and bool(np.all((res.V >= 0) & (res.V <= 1))))

    result = run(op.name, store)
    if op.certificate:
        paper = (run(op.compared_with, False, tag="synthesis_paper_operator")
                 if op.compared_with and rel.delta > 0 else None)
        return Certificate(result, result, paper)
    # an operator that is no certificate (the paper's, even at δ = 0: it does not charge the
    # rounding of Σ V T̂) has its policy evaluated by the operator that certifies it
    sound = run(op.certified_by, False, result.policy, tag="synthesis_sound_certificate")
    return Certificate(result, sound, result if rel.delta > 0 else None)


def empirical_record(mc, guarantee: float | None) -> dict[str, Any]:
    """The ``empirical`` block: the Monte Carlo summary, checked against the guarantee.

    A 99 % interval of P_e entirely below a certified lower bound contradicts it: that
    is a bug report, never noise, so it is flagged and warned about.
    """
    out = mc.summary()
    if "per_adversary" in (getattr(mc, "meta", None) or {}):
        out["per_adversary"] = mc.meta["per_adversary"]
    contradicts = guarantee is not None and out["ci_high"] < float(guarantee)
    out["contradicts_guarantee"] = bool(contradicts)
    if contradicts:
        warnings.warn(f"the Monte Carlo's 99 % interval [{out['ci_low']:.6f}, {out['ci_high']:.6f}] of P_e "
                      f"lies below the guarantee {guarantee:.6f}: the certificate or the simulation is "
                      "wrong; please report it", RuntimeWarning, stacklevel=2)
    return out


def monte_carlo_options(run: RunConfig) -> dict[str, Any]:
    """The keyword arguments of :func:`repro.core.validation.monte_carlo` that the ``validation`` and
    ``executor`` groups set."""
    val, ex = run.validation, run.executor
    return dict(n_runs=int(val.n_runs), adversary=str(val.adversary), seed=int(val.seed), executor=str(ex.backend),
                n_jobs=ex.n_jobs, chunk_size=val.chunk_size, address=ex.address, block_size=int(val.block_size),
                n_samples=int(val.n_samples), n_workers=int(ex.n_workers), latency_steps=int(val.latency_steps))


def precompile_monte_carlo(run: RunConfig, setup: Setup) -> Precompile:
    """Compile this run's Monte Carlo kernels in a child process while it synthesises (:mod:`repro.core.precompile`).

    Only when the Monte Carlo runs on this machine (``executor.backend`` ``threads``, ``serial``
    or ``loky``: they share numba's cache) and numba's cache lacks a kernel it needs.  Enter the
    result around the synthesis and the Monte Carlo, and call its ``wait()`` before the Monte Carlo.
    """
    from repro.core.validation import ALL_ADVERSARIES, strong_adversaries

    val, store = run.validation, bool(run.synthesis.store_adversary)
    if not val.enabled or int(val.n_runs) <= 0 or str(run.executor.backend) not in ("threads", "serial", "loky"):
        return Precompile(jobs=[])
    adversaries = strong_adversaries(store) if str(val.adversary) == ALL_ADVERSARIES else [str(val.adversary)]
    try:
        jobs = monte_carlo_jobs(setup.game, setup.abstraction, setup.spec, setup.relation, setup.reduction,
                                adversaries, store_adversary=store, latency=int(val.latency_steps) > 0)
    except (ReproError, ValueError, np.linalg.LinAlgError):    # the run reports it itself, at its own stage
        return Precompile(jobs=[])
    return Precompile.start(jobs)


def monte_carlo_validation(run: RunConfig, game: Game, reduction: Reduction, abstraction: Abstraction, spec: Spec,
             relation: Relation, result: SynthesisResult, init: InitialState):
    """Monte Carlo validation of the refined controller (``validation`` and ``executor`` groups).

    ``validation.adversary=all`` runs each adversary in turn and keeps the smallest P_e
    (:func:`repro.core.validation.strongest_adversary`), so that the contradiction check meets the
    strongest one available.
    """
    from repro.core.validation import ALL_ADVERSARIES, monte_carlo, strongest_adversary

    notice_compiling()
    opts = monte_carlo_options(run)
    if opts["adversary"] != ALL_ADVERSARIES:
        return monte_carlo(game, abstraction, spec, relation, result, reduction, init.x0, init.cell, **opts)
    return strongest_adversary(
        lambda adv: monte_carlo(game, abstraction, spec, relation, result, reduction, init.x0, init.cell,
                                **{**opts, "adversary": adv}), result.adversary is not None)


