"""The build step: a composed config, validated once into a typed :class:`RunConfig`, turned into objects once.

    cfg (a composed mapping) ─► run_config ─► RunConfig (every group as its schema dataclass)
                             ─► build_objects ─► Built (Game, Reduction, Spec, Û′, the grid and
                                                        the input points, the budget)

This is the one place where config mappings become objects: the parsers of every block
(:func:`game_from_config`, :func:`reduction_from_config`, :func:`spec_from_config`,
:func:`abstraction_inputs`, :func:`relation_from_config`, :func:`box_from_config`,
:func:`budget_from_config`, :func:`initial_points`) live here, and nothing below the
framework layer reads a config mapping or calls :func:`~repro.base.schemas.check_keys`.  The
command line (:mod:`repro.__main__`), the task runner (:func:`repro.tasks.runner.run`) and the
Python API (:mod:`repro.api`) all go through :func:`run_config` (which validates) and
:func:`build_objects`; a :class:`RunConfig` is never validated again.

Each parser takes the block as a mapping (as it is written in YAML) or as its schema dataclass
(as a :class:`RunConfig` holds it), and names the key of anything it refuses.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any, Mapping, Sequence, TypeVar

import numpy as np

from repro.base.schemas import (
    AbstractionSchema,
    CacheSchema,
    CheckSchema,
    ExecutorSchema,
    InitialSchema,
    ModelSchema,
    ReductionSchema,
    RelationSchema,
    ResourcesSchema,
    SolverSchema,
    SpecSchema,
    SynthesisSchema,
    TrackingSchema,
    ValidationSchema,
    GROUPS,
    check_keys,
)
from repro.core.abstraction import (
    DROPPED_MASS_TOLERANCE,
    Abstraction,
    UniformGrid,
    grid_steps,
    input_points,
)
from repro.core.grid import distinct_points
from repro.core.models import Box, Game, config_matrix, frozen
from repro.core.reduction import Reduction, identity_reduction, reduce_game
from repro.core.resources import MAX_MC_STEPS, MEMORY_FRACTION, Budget, available_memory_gib
from repro.errors import ConfigError, DimensionError, GridError, InitialStateError, ReproError
from repro.framework.config import compose_unvalidated, validate
from repro.relation.record import Relation, check_relation_numbers
from repro.spec.automata import Spec
from repro.spec.forms import translate

S = TypeVar("S")


def group(schema: type[S], node: S | Mapping[str, Any] | None, key: str) -> S:
    """A block as its schema dataclass: ``node`` itself when it is one, else its keys checked once
    (an unknown key is refused, naming ``<key>.<field>``) over the schema's defaults."""
    if isinstance(node, schema):
        return node
    given = dict(node or {})
    given.pop("defaults", None)
    check_keys(schema, given, key)
    return schema(**given)


# ---------------------------------------------------------------------------------------- the run schema


@dataclass(frozen=True)
class RunConfig:
    """The validated config of one run: every group as its schema dataclass, read once.

    ``plain`` is the validated mapping itself (every default filled in), for what records the
    config as data: MLflow parameters, a suite's child runs, the report.  Build it with
    :func:`run_config`; the stages read its attributes, never ``plain``.
    """

    plain: Mapping[str, Any]
    name: str
    task: str
    model: ModelSchema
    reduction: ReductionSchema
    spec: SpecSchema
    abstraction: AbstractionSchema
    relation: RelationSchema
    solver: SolverSchema
    synthesis: SynthesisSchema
    validation: ValidationSchema
    executor: ExecutorSchema
    tracking: TrackingSchema
    initial: InitialSchema
    cache: CacheSchema
    resources: ResourcesSchema
    check: CheckSchema

    def named(self, name: str) -> "RunConfig":
        """A copy under another ``name`` (a suite's child run)."""
        return dataclasses.replace(self, name=str(name), plain={**self.plain, "name": str(name)})

    def with_groups(self, **blocks: Mapping[str, Any]) -> "RunConfig":
        """A copy with some fields of some groups changed, e.g. ``run.with_groups(spec={"horizon": 12})``
        (``plain`` changes with them; an unknown field is refused, naming it)."""
        plain, groups = dict(self.plain), {}
        for name, block in blocks.items():
            if name not in GROUPS:
                raise ConfigError(f"unknown config group {name!r}", key=name, fix=f"use one of {sorted(GROUPS)}")
            fields = {f.name for f in dataclasses.fields(GROUPS[name])}
            unknown = sorted(set(block) - fields)
            if unknown:
                raise ConfigError(f"unknown key {name}.{unknown[0]!r}", key=f"{name}.{unknown[0]}",
                                  fix=f"use one of {sorted(fields)}")
            groups[name] = dataclasses.replace(getattr(self, name), **block)
            plain[name] = {**dict(plain.get(name) or {}), **dict(block)}
        return dataclasses.replace(self, plain=plain, **groups)


def run_config(cfg: Any) -> RunConfig:
    """Validate a composed config (once) into its :class:`RunConfig`; a RunConfig is returned as it is.

    Raises
    ------
    ConfigError
        An unknown key or a wrong type, naming the key (:func:`repro.framework.config.validate`).
    """
    if isinstance(cfg, RunConfig):
        return cfg
    plain = validate(cfg)
    blocks = {name: group(schema, plain.get(name), name) for name, schema in GROUPS.items()}
    return RunConfig(plain=plain, name=str(plain.get("name") or "custom"),
                     task=str(plain.get("task") or "synthesis"), **blocks)


def compose_run(name: str, overrides: Sequence[str] = ()) -> RunConfig:
    """The :class:`RunConfig` of ``experiment=<name>`` with Hydra-style ``overrides`` (composed, validated once)."""
    return run_config(compose_unvalidated(name, list(overrides)))


# ---------------------------------------------------------------------------------------- the objects


@dataclass(frozen=True)
class AbstractionInputs:
    """What an ``abstraction`` block gives before any game-sized work: the grid X̂, the inputs Û′
    (and all of Û), the adversary's inputs Ŵ and the kernel's truncation tolerance."""

    grid: UniformGrid
    u_hat: np.ndarray
    w_hat: np.ndarray
    u_hat_all: np.ndarray
    truncation_tolerance: float

    def __post_init__(self) -> None:
        for name in ("u_hat", "w_hat", "u_hat_all"):        # as the abstraction holds them (read-only)
            object.__setattr__(self, name, frozen(np.atleast_2d(np.asarray(getattr(self, name), dtype=float))))
        distinct_points(self.u_hat, "abstraction.u_prime", "Û′")      # sets, before the relation is checked on them
        distinct_points(self.w_hat, "abstraction.w", "Ŵ")

    @functools.cached_property
    def centers(self) -> np.ndarray:
        """The cell centres x̂ of the grid, shape ``(|X̂| − 1, ŝ)`` (what the relation is checked on)."""
        return frozen(self.grid.centers())

    def build(self, game_r: Game) -> Abstraction:
        """The abstraction of the reduced game ``game_r`` on these points (its kernel is built when first used)."""
        return Abstraction(game=game_r, grid=self.grid, u_hat=self.u_hat, w_hat=self.w_hat,
                           u_hat_all=self.u_hat_all, truncation_tolerance=self.truncation_tolerance)


@dataclass(frozen=True)
class Built:
    """The objects of one run, each built once from its :class:`RunConfig`.

    ``reduction`` is the configured one; the relation may still change its R̂_r (eq. (4.17)),
    see :func:`repro.framework.stages.build_setup`.  The initial state is read by the tasks that
    start a run (:func:`initial_points`), once.
    """

    run: RunConfig
    game: Game
    reduction: Reduction
    spec: Spec
    u_prime: Box | None
    inputs: AbstractionInputs
    budget: Budget


def build_objects(cfg: Any) -> Built:
    """The run's objects: model, reduction, property, Û′, grid and input points, budget.

    Cheap: nothing of the size of the grid is allocated (the kernel and the relation are the
    stages' work).  ``cfg`` is a :class:`RunConfig` (or a composed config, validated here).
    """
    run = run_config(cfg)
    game = game_from_config(run.model)
    reduction = reduction_from_config(game, run.reduction)
    spec = spec_from_config(run.spec, output_dim=game.q)
    u_prime = input_restriction(run.abstraction, reduction.game_r)
    inputs = abstraction_inputs(reduction.game_r, run.abstraction, u_prime)
    return Built(run, game, reduction, spec, u_prime, inputs, budget_from_config(run.resources))


# ---------------------------------------------------------------------------------------- the parsers


def box_from_config(cfg: Any, key: str = "box", dim: int | None = None) -> Box:
    """A :class:`~repro.core.models.Box` from a mapping with ``lo`` and ``hi`` (of ``dim`` entries each, when given)."""
    try:
        lo, hi = np.asarray(cfg["lo"], dtype=float), np.asarray(cfg["hi"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"a box needs 'lo' and 'hi' lists of numbers, got {cfg!r}", key=key,
                          fix="write e.g. {lo: [-1.0], hi: [1.0]}") from exc
    if dim is not None and (np.atleast_1d(lo).shape != (dim,) or np.atleast_1d(hi).shape != (dim,)):
        raise DimensionError(f"the box has corners of {np.atleast_1d(lo).size} and {np.atleast_1d(hi).size} "
                             f"entries, expected {dim}", key=key, fix=f"give lo and hi with {dim} entries each")
    try:
        return Box(lo, hi)
    except ReproError as err:
        raise type(err)(err.message, key=key, fix=err.fix) from None


def game_from_config(cfg: ModelSchema | Mapping[str, Any]) -> Game:
    """A :class:`~repro.core.models.Game` from a ``model`` block (matrices as nested lists, checked strictly).

    Examples
    --------
    >>> g = game_from_config({"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "R": [[0.1]], "c": [0.2],
    ...                       "U": {"lo": [-1.0], "hi": [1.0]}})
    >>> g.c, g.is_affine
    (array([0.2]), True)
    >>> game_from_config({"A": [[0.5]], "B": [[1.0], [2.0]], "C": [[1.0]], "R": [[0.1]],
    ...                   "U": {"lo": [-1.0], "hi": [1.0]}})
    Traceback (most recent call last):
    ...
    repro.errors.DimensionError: [model.B] B has shape (2, 1), expected (1, *) Fix: check the dimensions of the model matrices
    """
    m = group(ModelSchema, cfg, "model")
    if m.A is None:
        raise ConfigError("the model has no matrix A", key="model.A", fix="give model.A (s × s)")
    for name in ("B", "C", "R"):
        if getattr(m, name) is None:
            raise ConfigError(f"the model has no {name}", key=f"model.{name}", fix=f"give model.{name}")
    if not _box_given(m.U):
        raise ConfigError("the model has no U", key="model.U", fix="give model.U")
    A = config_matrix(m.A, "A")
    s = A.shape[0]
    if A.shape != (s, s):
        raise DimensionError(f"A must be square, got shape {A.shape}", key="model.A",
                             fix="give model.A as s rows of s numbers")
    B = config_matrix(m.B, "B", rows=s)
    D = config_matrix(m.D, "D", rows=s) if m.D is not None else np.zeros((s, 1))
    E = config_matrix(m.E, "E", rows=s, cols=1) if m.E is not None else np.zeros((s, 1))
    F = config_matrix(m.F, "F", rows=1, cols=s) if m.F is not None else np.zeros((1, s))
    R = config_matrix(m.R, "R", rows=s)
    C = config_matrix(m.C, "C", cols=s)
    U = box_from_config(_box_mapping(m.U), "model.U")
    W = box_from_config(_box_mapping(m.W), "model.W") if m.W is not None else \
        Box(np.zeros(D.shape[1]), np.zeros(D.shape[1]))
    c = config_matrix(m.c, "c", rows=s, cols=1).ravel() if m.c is not None else None
    bounds = m.slope_bounds
    if bounds is not None and (isinstance(bounds, (str, bytes)) or not isinstance(bounds, Sequence)
                               or len(bounds) != 2):
        raise ConfigError(f"slope_bounds {bounds!r} is not a pair [b_lo, b_hi]", key="model.slope_bounds",
                          fix="give model.slope_bounds=[b_lo,b_hi], or null for the bounds of φ")
    return Game(A=A, B=B, C=C, D=D, E=E, F=F, R=R, U=U, W=W, nonlinearity=str(m.nonlinearity),
                slope_bounds=None if bounds is None else tuple(bounds), name=str(m.name), c=c)


def _box_mapping(value: Any) -> Any:
    """A box block as a mapping (a :class:`~repro.base.schemas.BoxSchema` instance as its fields)."""
    return dataclasses.asdict(value) if dataclasses.is_dataclass(value) and not isinstance(value, type) else value


def _box_given(value: Any) -> bool:
    value = _box_mapping(value)
    return value is not None and not (isinstance(value, Mapping) and not value.get("lo") and not value.get("hi")
                                      and set(value) <= {"lo", "hi"})


def reduction_from_config(game: Game, cfg: ReductionSchema | Mapping[str, Any] | None) -> Reduction:
    """A :class:`~repro.core.reduction.Reduction` of ``game`` from a ``reduction`` block.

    Keys: ``P`` (None/null for the identity), optional ``A_r``, ``B_r``, ``E_r``, ``D_r``, ``R_r``,
    ``c_r``, ``U_r`` and ``W_r`` (boxes ``{lo, hi}``).
    """
    r = group(ReductionSchema, cfg, "reduction")
    if r.P is None:
        return identity_reduction(game)
    P = config_matrix(r.P, "P", rows=game.s, key="reduction.P")
    s_hat = P.shape[1]
    shapes = {"A_r": (s_hat, s_hat), "B_r": (s_hat, None), "E_r": (s_hat, 1), "D_r": (s_hat, None),
              "R_r": (s_hat, game.d), "c_r": (s_hat, 1)}
    kwargs: dict[str, Any] = {}
    for key, (rows, cols) in shapes.items():
        if getattr(r, key) is not None:
            kwargs[key] = config_matrix(getattr(r, key), key, rows, cols, key=f"reduction.{key}")
    for key in ("U_r", "W_r"):
        if getattr(r, key) is not None:
            kwargs[key] = box_from_config(getattr(r, key), f"reduction.{key}")
    return reduce_game(game, P, **kwargs)


def spec_from_config(cfg: SpecSchema | Mapping[str, Any], output_dim: int | None = None) -> Spec:
    """The property of a ``spec`` block: ``formula`` + ``atoms`` (LTLf), else an explicit DFA.

    The translators are the spec layer's (:data:`repro.spec.forms.SPEC_FORMS`: an LTLf formula, a
    DFA written out); a new form of property is a translator there.

    Parameters
    ----------
    cfg
        The ``spec`` block.
    output_dim
        The number of outputs q of the model (rows of C); every region must have q sides.

    Examples
    --------
    >>> spec = spec_from_config({"name": "reach", "problem": "satisfaction", "horizon": 10,
    ...                          "atoms": {"goal": "[-0.3, 0.3]", "safe": "[-0.8, 0.8]"},
    ...                          "formula": "safe U goal"})
    >>> spec.dfa.n_states, spec.formula
    (3, 'safe U goal')
    """
    if isinstance(cfg, SpecSchema):
        block = dataclasses.asdict(cfg)
    else:
        block = dict(cfg)
        block.pop("defaults", None)
        check_keys(SpecSchema, block, "spec")
    return translate(block, output_dim)


def input_restriction(cfg: AbstractionSchema | Mapping[str, Any] | None, game_r: Game) -> Box | None:
    """Û′ of a run, ``abstraction.u_prime`` (None: all of Û)."""
    up = group(AbstractionSchema, cfg, "abstraction").u_prime
    return None if up is None else box_from_config(up, "abstraction.u_prime", dim=game_r.m)


def abstraction_inputs(game: Game, cfg: AbstractionSchema | Mapping[str, Any], u_prime: Box | None = None
                       ) -> AbstractionInputs:
    """The grid, Û′, Ŵ and Û of an ``abstraction`` block: cheap, nothing of size |X̂| is allocated.

    Keys: ``region {lo, hi}``, ``eta``, ``u {lo, hi, eta}``, ``w {lo, hi, eta}``,
    ``truncation_tolerance``.  ``u`` and ``w`` default to the game's boxes; ``u_prime``
    restricts Û to Û′.
    """
    a = group(AbstractionSchema, cfg, "abstraction")
    region_cfg = _box_mapping(a.region)
    if not _box_given(region_cfg) or a.eta is None:
        raise GridError("the abstraction needs a region {lo, hi} and cell sizes eta", key="abstraction",
                        fix="give abstraction.region and abstraction.eta")
    region = box_from_config(region_cfg, "abstraction.region", dim=game.s)
    grid = UniformGrid(region, grid_steps(a.eta, game.s, "abstraction.eta"), key="abstraction")
    u_cfg = a.u or {}
    u_box = box_from_config(u_cfg, "abstraction.u", dim=game.m) if "lo" in u_cfg else game.U
    u_all = input_points(u_box, None if u_box.is_point else grid_steps(u_cfg.get("eta"), game.m, "abstraction.u.eta"),
                         "abstraction.u")
    w_cfg = a.w or {}
    w_box = box_from_config(w_cfg, "abstraction.w", dim=game.p) if "lo" in w_cfg else game.W
    w_hat = input_points(w_box, None if w_box.is_point else grid_steps(w_cfg.get("eta"), game.p, "abstraction.w.eta"),
                         "abstraction.w")
    u_hat = u_all if u_prime is None else u_all[u_prime.contains(u_all, tol=1e-12)]
    if u_hat.shape[0] == 0:
        raise GridError("the restriction Û′ of the relation keeps none of the inputs Û",
                        key="abstraction.u_prime", fix="widen abstraction.u_prime or refine abstraction.u.eta")
    tol = a.truncation_tolerance
    return AbstractionInputs(grid, u_hat, w_hat, u_all, DROPPED_MASS_TOLERANCE if tol is None else float(tol))


def abstraction_from_config(game: Game, cfg: AbstractionSchema | Mapping[str, Any],
                            u_prime: Box | None = None) -> Abstraction:
    """An :class:`~repro.core.abstraction.Abstraction` of ``game`` from an ``abstraction`` block
    (:func:`abstraction_inputs`, then :meth:`AbstractionInputs.build`)."""
    return abstraction_inputs(game, cfg, u_prime).build(game)


def relation_from_config(cfg: RelationSchema | Mapping[str, Any], game: Game | None = None,
                         m_hat: int | None = None) -> Relation:
    """A published relation from a ``relation`` block.

    Keys: ``M`` (s×s), ``K`` (m×s), ``L`` (m×s or null), ``epsilon``, ``delta``, ``kappa`` (or
    null), ``R_tilde`` (m×m̂ or null), ``u_prime`` ``{lo, hi}`` (or null), ``source``; optional
    ``R_r``.  With ``game`` (and ``m_hat``, the reduced input dimension) every shape is checked
    against the model; nothing is reshaped silently.
    :func:`~repro.relation.record.check_relation_numbers` refuses impossible numbers.
    """
    r = group(RelationSchema, cfg, "relation")

    def matrix(name: str, rows: int | None, cols: int | None) -> np.ndarray:
        try:
            arr = np.asarray(getattr(r, name), float)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"relation.{name} is not a numeric matrix: {exc}", key=f"relation.{name}",
                              fix="give it as a nested list of numbers") from None
        arr = arr.reshape(1, 1) if arr.ndim == 0 else (arr.reshape(1, -1) if arr.ndim == 1 and rows == 1
                                                       else arr)
        if arr.ndim != 2 or (rows is not None and arr.shape[0] != rows) or \
                (cols is not None and arr.shape[1] != cols):
            want = f"({rows if rows is not None else '*'}, {cols if cols is not None else '*'})"
            raise DimensionError(f"relation.{name} has shape {arr.shape}, expected {want}",
                                 key=f"relation.{name}", fix="check the relation against the model's dimensions")
        return arr

    for name in ("M", "K", "epsilon"):
        if getattr(r, name) is None:
            raise ConfigError(f"a published relation needs {name}", key=f"relation.{name}",
                              fix="give M, K, epsilon and delta (or use relation=sdp)")
    s = game.s if game is not None else None
    m = game.m if game is not None else None
    M = matrix("M", s, s)
    s = M.shape[0]
    if M.shape != (s, s):
        raise DimensionError(f"relation.M has shape {M.shape}, expected square", key="relation.M",
                             fix="give M as an s × s matrix")
    K = matrix("K", m, s)
    L = None if r.L is None else matrix("L", K.shape[0], s)
    Rt = None if r.R_tilde is None else matrix("R_tilde", K.shape[0], m_hat)
    try:
        eps = float(r.epsilon)
        delta = float(RelationSchema.delta if r.delta is None else r.delta)
        kappa = None if r.kappa is None else float(r.kappa)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"epsilon, delta and kappa must be numbers: {exc}", key="relation",
                          fix="give relation.epsilon, relation.delta (and relation.kappa or null) as numbers") from None
    check_relation_numbers(eps, delta, kappa, M)
    R_r = None if r.R_r is None else matrix("R_r", None, None)
    return Relation(M=M, K=K, L=L, epsilon=eps, delta=delta, kappa=kappa,
                    R_tilde=Rt, u_prime=None if r.u_prime is None else box_from_config(r.u_prime, "relation.u_prime"),
                    source=str(r.source), R_r=R_r)


def budget_from_config(cfg: ResourcesSchema | Mapping[str, Any] | None) -> Budget:
    """The :class:`~repro.core.resources.Budget` of a ``resources`` block: ``max_memory_gib`` (null:
    70 % of the RAM available now) and ``max_mc_steps``."""
    res = group(ResourcesSchema, cfg, "resources")
    mem = MEMORY_FRACTION * available_memory_gib() if res.max_memory_gib is None else float(res.max_memory_gib)
    if not mem > 0:
        raise ConfigError(f"resources.max_memory_gib = {mem} is not positive", key="resources.max_memory_gib")
    steps = MAX_MC_STEPS if res.max_mc_steps is None else float(res.max_mc_steps)
    if not steps > 0:
        raise ConfigError(f"resources.max_mc_steps = {steps} is not positive", key="resources.max_mc_steps")
    return Budget(mem, steps)


def initial_points(cfg: InitialSchema | Mapping[str, Any] | None) -> tuple[np.ndarray, np.ndarray | None]:
    """``initial.x0`` and ``initial.x0_hat`` as arrays (numbers only, each blamed on its own key)."""
    init = group(InitialSchema, cfg, "initial")
    if init.x0 is None:
        raise InitialStateError("no initial state given", key="initial.x0", fix="set initial.x0=[...]")
    fixes = {"x0": "give initial.x0 as a list of numbers, one per state",
             "x0_hat": "give initial.x0_hat as a list of numbers, one per abstract state, or null for Π_x"}
    out = []
    for key in ("x0", "x0_hat"):
        value = getattr(init, key)
        if value is None:
            out.append(None)
            continue
        try:
            out.append(np.atleast_1d(np.asarray(value, dtype=float)))
        except (TypeError, ValueError):
            raise InitialStateError(f"initial.{key} = {value!r} is not a list of numbers",
                                    key=f"initial.{key}", fix=fixes[key]) from None
    return out[0], out[1]
