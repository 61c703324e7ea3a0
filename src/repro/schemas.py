"""Schemas of the config groups (dataclasses registered in Hydra's ConfigStore).

:func:`validate` merges every group of a composed config into its schema
before any work starts: an unknown key or a value of the wrong type is refused
with a :class:`~repro.errors.ConfigError` naming the key.  Matrices are typed
``Any`` here; their shapes are checked by the objects they build.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .errors import ConfigError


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
    W: Optional[BoxSchema] = None


@dataclass
class ReductionSchema:
    P: Any = None
    A_r: Any = None
    B_r: Any = None
    E_r: Any = None
    D_r: Any = None
    R_r: Any = None
    c_r: Any = None
    U_r: Optional[BoxSchema] = None
    W_r: Optional[BoxSchema] = None


@dataclass
class SpecSchema:
    name: str = "spec"
    description: str = ""
    problem: str = "satisfaction"
    horizon: int = 1
    states: List[str] = field(default_factory=list)
    initial: str = "q0"
    accepting: List[str] = field(default_factory=list)
    labels: Dict[str, Any] = field(default_factory=dict)
    phi_letter: Optional[str] = None
    transitions: Dict[str, Any] = field(default_factory=dict)
    output_dim: Optional[int] = None   # deprecated: the output dimension is taken from C
    atoms: Dict[str, Any] = field(default_factory=dict)   # with formula: {name: region | [region, …]}
    formula: Optional[str] = None      # LTLf over the atoms (repro.ltlf) instead of states/labels/transitions


@dataclass
class AbstractionSchema:
    region: BoxSchema = field(default_factory=BoxSchema)
    eta: Any = None   # a number (same on every axis) or one per axis
    u: Optional[InputGridSchema] = None
    w: Optional[InputGridSchema] = None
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
    u_prime: Optional[BoxSchema] = None
    M_tilde: Any = 1.0
    eps_tilde: Optional[float] = None   # null: the covering radius of Ŵ in W (the smallest valid ε̃)
    allow_unverified: bool = False     # run on with an invalid relation: value_unverified, no guarantee
    eps_range: Optional[List[float]] = None
    eps_tol: float = 1e-3
    solver: Optional[str] = None
    chi2_radius: str = "sqrt"
    kappa_grid: Optional[List[float]] = None
    n_kappa: int = 20
    n_refine: int = 10


@dataclass
class SynthesisSchema:
    operator: str = "sound"           # sound | paper (eqs. (5.9)/(5.17), valid under Assumption 5.2)
    store_adversary: bool = True
    save_policy: bool = True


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
    backend: str = "loky"
    n_jobs: Optional[int] = -1
    address: Optional[str] = None
    n_workers: int = 2


@dataclass
class TrackingSchema:
    enabled: bool = True
    experiment: str = "repro"
    uri: Optional[str] = None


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


GROUPS: dict[str, type] = {
    "model": ModelSchema, "reduction": ReductionSchema, "spec": SpecSchema,
    "abstraction": AbstractionSchema, "relation": RelationSchema, "synthesis": SynthesisSchema,
    "validation": ValidationSchema, "executor": ExecutorSchema, "tracking": TrackingSchema,
    "initial": InitialSchema, "cache": CacheSchema, "solver": SolverSchema, "resources": ResourcesSchema, "check": CheckSchema,
}
#: Top-level keys besides the groups (``comparison`` and ``experiments`` belong to tasks).
TOP_LEVEL = {"name", "task", "hydra", "comparison", "experiments", "report", "overrides", "unreduced"}


def register() -> None:
    """Store the schemas in Hydra's ConfigStore (group ``schema``)."""
    cs = ConfigStore.instance()
    for group, schema in GROUPS.items():
        cs.store(group="schema", name=group, node=schema)


def validate(cfg: Any) -> None:
    """Refuse unknown keys and wrong types, naming the key.

    Raises
    ------
    ConfigError
    """
    for key in cfg.keys():
        if key not in GROUPS and key not in TOP_LEVEL:
            raise ConfigError(f"unknown top-level config key {key!r}", key=str(key),
                              fix=f"use one of {sorted(set(GROUPS) | TOP_LEVEL - {'hydra'})}")
    for group, schema in GROUPS.items():
        node = cfg.get(group) if isinstance(cfg, Mapping) or hasattr(cfg, "get") else None
        if node is None:
            continue
        try:
            OmegaConf.merge(OmegaConf.structured(schema), node)
        except OmegaConfBaseException as exc:
            sub = getattr(exc, "full_key", None) or getattr(exc, "key", None)
            key = f"{group}.{sub}" if sub else group
            msg = str(getattr(exc, "msg", exc)).splitlines()[0]
            raise ConfigError(f"invalid config: {msg}", key=key,
                              fix=f"see the schema repro.schemas.{schema.__name__}") from None
