"""Schemas of the config groups: typed dataclasses, the one home of every config default.

Hydra composes each group on top of its schema (registered as ``base_<group>`` by
:func:`repro.framework.config.register`), so the YAML files hold only what differs from these
defaults, an unknown key or a wrong type is refused while composing, and
:func:`repro.framework.config.validate` returns the merged config.  Matrices are typed ``Any`` here;
their shapes are checked by the objects they build.  This module imports nothing but the
standard library and :mod:`repro.errors`, so the mathematics takes its defaults from here:
:func:`read` gives a group's mapping as its dataclass, and a keyword default of the Python API
is written as the schema's class attribute (``n_runs: int = ValidationSchema.n_runs``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, TypeVar

from repro.errors import ConfigError

S = TypeVar("S")


def read(schema: type[S], node: Mapping[str, Any] | None, key: str | None = None) -> S:
    """A group's mapping as its schema dataclass: the given values over the schema's defaults.

    Values are taken as given (their checks belong to the code that reads them); a key the
    schema does not have is refused, naming ``<key>.<field>``.

    Examples
    --------
    >>> read(ValidationSchema, {"n_runs": 200}).block_size
    1000
    """
    given = dict(node or {})
    check_keys(schema, given, key)
    return schema(**given)


def check_keys(schema: type, node: Mapping[str, Any] | None, key: str | None = None) -> None:
    """Refuse a key of ``node`` that ``schema`` does not have (a typo would be ignored otherwise).

    Hydra's ``defaults`` list (in YAML files read directly) is allowed.

    Raises
    ------
    ConfigError
        Naming ``<key>.<field>`` and the schema's fields.

    Examples
    --------
    >>> check_keys(ModelSchema, {"nonlinarity": "sin"}, "model")
    Traceback (most recent call last):
    ...
    repro.errors.ConfigError: [model.nonlinarity] unknown key 'model.nonlinarity' Fix: use one of ['A', 'B', 'C', 'D', 'E', 'F', 'R', 'U', 'W', 'c', 'name', 'nonlinearity', 'slope_bounds']
    """
    names = {f.name for f in dataclasses.fields(schema)}
    unknown = sorted(set(node or {}) - names - {"defaults"})
    if unknown:
        where = f"{key}.{unknown[0]}" if key else unknown[0]
        raise ConfigError(f"unknown key {where!r}", key=where, fix=f"use one of {sorted(names)}")


@dataclass
class BoxSchema:
    lo: List[float] = field(default_factory=list)
    hi: List[float] = field(default_factory=list)


@dataclass
class InputGridSchema:
    lo: List[float] = field(default_factory=list)
    hi: List[float] = field(default_factory=list)
    eta: Optional[List[float]] = None


@dataclass
class ModelSchema:
    name: str = "game"
    A: Any = None
    B: Any = None
    C: Any = None
    D: Any = None
    E: Any = None
    F: Any = None
    R: Any = None
    c: Any = None          # affine term of x⁺ = Ax + Bu + Eφ(Fx) + Dw + Rς + c (null: 0)
    nonlinearity: str = "zero"
    slope_bounds: Optional[List[float]] = None
    U: BoxSchema = field(default_factory=BoxSchema)
    W: Any = None


@dataclass
class ReductionSchema:
    P: Any = None
    A_r: Any = None
    B_r: Any = None
    E_r: Any = None
    D_r: Any = None
    R_r: Any = None
    c_r: Any = None
    U_r: Any = None
    W_r: Any = None


@dataclass
class SpecSchema:
    name: str = "spec"
    description: str = ""
    problem: str = "satisfaction"
    horizon: Any = 1                   # steps, or inf (satisfaction only; repro.tasks.unbounded)
    convergence: float = 1e-6          # horizon inf: stop when the lower iterate moves by at most this
    max_horizon: int = 10_000          # horizon inf: at most this many Bellman steps
    states: List[str] = field(default_factory=list)
    initial: str = "q0"
    accepting: List[str] = field(default_factory=list)
    labels: Dict[str, Any] = field(default_factory=dict)
    sink_letter: Optional[str] = None   # the letter of the absorbing state outside the region (null: the last)
    phi_letter: Optional[str] = None    # deprecated: sink_letter
    transitions: Dict[str, Any] = field(default_factory=dict)
    output_dim: Optional[int] = None   # deprecated: the output dimension is taken from C
    atoms: Dict[str, Any] = field(default_factory=dict)   # with formula: {name: region | [region, …]}
    formula: Optional[str] = None      # LTLf over the atoms (repro.spec.ltlf) instead of states/labels/transitions


@dataclass
class AbstractionSchema:
    region: BoxSchema = field(default_factory=BoxSchema)
    eta: Any = None   # a number (same on every axis) or one per axis
    u: Any = None
    u_prime: Any = None   # Û′: the abstract inputs the controller may use (null: all of Û)
    w: Any = None
    truncation_tolerance: Optional[float] = None   # null: the kernel's default (1e-12 dropped per row)


@dataclass
class RelationSchema:
    source: str = "config"
    M: Any = None
    K: Any = None
    L: Any = None
    epsilon: Optional[float] = None
    delta: float = 0.0
    kappa: Optional[float] = None
    R_tilde: Any = None
    R_r: Any = None
    u_prime: Any = None   # deprecated: abstraction.u_prime
    M_tilde: Any = 1.0
    eps_tilde: Optional[float] = None   # null: the covering radius of Ŵ in W (the smallest valid ε̃)
    allow_unverified: bool = False     # run on with an invalid relation: value_unverified, no guarantee
    eps_range: Optional[List[float]] = None
    eps_tol: float = 1e-3
    solver: Optional[str] = None
    chi2_reading: str = "sqrt"          # sqrt: c = √χ²⁻¹_d(1−δ) (correct); literal: c = χ²⁻¹_d(1−δ) as printed
    chi2_radius: Optional[str] = None   # deprecated: chi2_reading
    kappa_grid: Optional[List[float]] = None
    n_kappa: int = 20
    n_refine: int = 10


@dataclass
class SynthesisSchema:
    operator: str = "sound"           # sound | paper (eqs. (5.9)/(5.17), valid under Assumption 5.2)
    store_adversary: bool = True
    save_policy: bool = True
    max_rounding_share: float = 0.01  # refuse when the rounding charge over the horizon exceeds this probability


@dataclass
class ValidationSchema:
    enabled: bool = True
    n_runs: int = 100_000
    adversary: str = "uniform"
    seed: int = 0
    chunk_size: Optional[int] = None
    block_size: int = 1000
    n_samples: int = 100
    latency_steps: int = 1000


@dataclass
class ExecutorSchema:
    backend: str = "threads"
    n_jobs: Optional[int] = -1
    address: Optional[str] = None
    n_workers: int = 2


@dataclass
class TrackingSchema:
    enabled: bool = True
    experiment: str = "repro"
    uri: Optional[str] = None
    background: bool = True   # drive MLflow from a helper process, overlapping its start with the run


@dataclass
class SolverSchema:
    name: str = "CLARABEL"


@dataclass
class CacheSchema:
    enabled: bool = True
    dir: Optional[str] = None


@dataclass
class CheckSchema:
    drop_below: float = 0.0   # task=game_check: drop transition entries below this (counted as failure)
    atol: float = 1e-9        # task=game_check: agreement required between paynt and the engine


@dataclass
class ResourcesSchema:
    max_memory_gib: Optional[float] = None   # null: 70 % of the RAM available when the run starts
    max_mc_steps: float = 1e10               # Monte Carlo budget: n_runs × H realisation-steps


@dataclass
class InitialSchema:
    x0: Any = None
    x0_hat: Any = None


@dataclass
class RunSchema:
    """The top level of a composed config: the groups, and the keys a task reads."""

    name: str = "custom"
    task: str = "synthesis"
    model: Any = None
    reduction: Any = None
    spec: Any = None
    abstraction: Any = None
    relation: Any = None
    solver: Any = None
    synthesis: Any = None
    validation: Any = None
    executor: Any = None
    tracking: Any = None
    initial: InitialSchema = field(default_factory=InitialSchema)
    cache: CacheSchema = field(default_factory=CacheSchema)
    resources: ResourcesSchema = field(default_factory=ResourcesSchema)
    check: CheckSchema = field(default_factory=CheckSchema)
    comparison: Any = None
    experiments: Any = None
    report: Any = None
    overrides: Any = None
    unreduced: Any = None


GROUPS: dict[str, type] = {
    "model": ModelSchema, "reduction": ReductionSchema, "spec": SpecSchema,
    "abstraction": AbstractionSchema, "relation": RelationSchema, "synthesis": SynthesisSchema,
    "validation": ValidationSchema, "executor": ExecutorSchema, "tracking": TrackingSchema,
    "initial": InitialSchema, "cache": CacheSchema, "solver": SolverSchema, "resources": ResourcesSchema,
    "check": CheckSchema,
}
#: Top-level keys besides the groups (``comparison`` and ``experiments`` belong to tasks).
TOP_LEVEL = {"name", "task", "hydra", "comparison", "experiments", "report", "overrides", "unreduced"}
#: The groups that are config groups (folders of YAML files under ``conf/``).
CONFIG_GROUPS = ("model", "reduction", "spec", "abstraction", "relation", "solver", "synthesis", "validation",
                 "executor", "tracking")
