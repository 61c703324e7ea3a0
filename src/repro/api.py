"""The Python API: a synthesis problem, its solution and the Monte Carlo of its controller.

    import repro
    problem = repro.Problem.from_experiment("quadrotor_psi3", overrides=["abstraction.eta=[0.04,0.05]"])
    problem.relation.verification["valid"]       # the relation it will use, verified at zero tolerance
    solution = problem.solve()                   # the Bellman operator, cached by content
    solution.guarantee_at([-0.48, 0.45])         # = results.json `guarantee` of the same run
    mc = solution.simulate(x0=[-0.48, 0.45], n_runs=10_000, adversary="worst_case", seed=0)
    mc.p, mc.ci_low, mc.ci_high

Everything goes through the same stages as the command line (:mod:`repro.framework.stages`): the
relation is verified (a published one repaired), the memory is estimated before any
allocation, the certificate is the sound operator's, the cache holds data only.  From
Python the cache lives in the per-user cache directory (``platformdirs``), or wherever
``cache_dir=`` (or ``$REPRO_CACHE_DIR``) says, never in the current folder.
:func:`run` is exactly what ``python -m repro`` does, outputs and tracking included.
"""

from __future__ import annotations

import datetime as _dt
import functools
import os
import re
import weakref
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from repro.base.immutable import deep_frozen, thawed
from repro.base.schemas import RelationSchema
from repro.core.abstraction import Abstraction
from repro.core.models import Box, Game, frozen
from repro.core.reduction import Reduction, identity_reduction
from repro.core.synthesis import SynthesisResult
from repro.core.validation import MonteCarloResult
from repro.errors import ConfigError, GuaranteeContradicted
from repro.framework.io import OutputError, write_files_atomic
from repro.relation import Relation
from repro.spec.automata import Spec

__all__ = ["Problem", "Solution", "RunResult", "run", "user_cache_dir"]


def _point(value, dim: int, key: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{key} = {value!r} is not a vector of numbers", key=key,
                          fix=f"give {dim} numbers") from None
    if arr.size != dim or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key} = {arr.tolist()} is not {dim} finite numbers", key=key, fix=f"give {dim} numbers")
    return arr


def _box_block(value, key: str) -> dict[str, list[float]] | None:
    """A box given as {"lo", "hi"}, a (lo, hi) pair or a Box, as a config block."""
    if value is None:
        return None
    if isinstance(value, Box):
        return {"lo": value.lo.tolist(), "hi": value.hi.tolist()}
    if isinstance(value, Mapping):
        return {"lo": list(np.atleast_1d(np.asarray(value.get("lo"), float))),
                "hi": list(np.atleast_1d(np.asarray(value.get("hi"), float)))}
    try:
        lo, hi = value
        return {"lo": np.atleast_1d(np.asarray(lo, float)).tolist(), "hi": np.atleast_1d(np.asarray(hi, float)).tolist()}
    except (TypeError, ValueError):
        raise ConfigError(f"{key} = {value!r} is not a box", key=key,
                          fix="give ([lo…], [hi…]), {'lo': [...], 'hi': [...]} or a repro.Box") from None


def _abstraction_block(game: Game, reduction: Reduction, grid, inputs, disturbances) -> dict[str, Any]:
    """The ``abstraction`` config block of the three-line constructor's keywords (each key checked)."""
    def keys(value, allowed: set[str], name: str) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name}= must be a dict, got {type(value).__name__}", key=name,
                              fix=f"give {name}=dict({', '.join(sorted(allowed))})")
        unknown = set(value) - allowed
        if unknown:
            raise ConfigError(f"{name} has unknown keys {sorted(unknown)}", key=f"{name}.{sorted(unknown)[0]}",
                              fix=f"use {sorted(allowed)}")
        return dict(value)

    g = keys(grid, {"region", "eta"}, "grid")
    if "region" not in g or "eta" not in g:
        raise ConfigError("the abstraction needs grid=dict(region=…, eta=…)", key="grid",
                          fix="give the region of interest and the cell size(s)")
    u = keys(inputs, {"step", "u_prime"}, "inputs")
    w = keys(disturbances, {"step"}, "disturbances")
    game_r = reduction.game_r
    block: dict[str, Any] = {"region": _box_block(g["region"], "grid.region"), "eta": g["eta"]}
    if not game_r.U.is_point:
        if "step" not in u:
            raise ConfigError("the inputs need a grid step on U", key="inputs.step", fix="give inputs=dict(step=…)")
        block["u"] = {"lo": game_r.U.lo.tolist(), "hi": game_r.U.hi.tolist(), "eta": u["step"]}
    if u.get("u_prime") is not None:
        block["u_prime"] = _box_block(u["u_prime"], "inputs.u_prime")
    if not game_r.W.is_point:
        if "step" not in w:
            raise ConfigError("the disturbances need a grid step on W", key="disturbances.step",
                              fix="give disturbances=dict(step=…)")
        block["w"] = {"lo": game_r.W.lo.tolist(), "hi": game_r.W.hi.tolist(), "eta": w["step"]}
    return block


def user_cache_dir() -> Path:
    """The cache of the Python API: ``$REPRO_CACHE_DIR`` or the per-user cache directory."""
    from repro.base.environment import folder

    env = folder("REPRO_CACHE_DIR")
    if env is not None:
        return env
    import platformdirs
    return Path(platformdirs.user_cache_dir("repro"))


@dataclass(frozen=True, eq=False)
class Problem:
    """A synthesis problem: the game, its reduction, the property, the abstraction and the relation.

    Build it from an experiment (:meth:`from_experiment`), from what a user knows (a game, a
    spec and the grids: the abstraction and Algorithm 1's relation are built, with the same
    checks as the command line), or from objects.  The relation is verified at construction
    (zero tolerance, every condition of Theorems 4.3 and 4.5 and of R_w, decided exactly); a
    relation that does not verify is refused unless ``allow_unverified``.

    Parameters
    ----------
    game, spec
        The concrete game and the property.
    abstraction, relation
        The finite abstraction (its Û′ and Ŵ are the inputs the controller uses) and the
        relation; None: built from ``grid``, ``inputs``, ``disturbances`` (the abstraction) and by
        Algorithm 1 with ``delta`` and ``eps_range`` (the relation).
    grid
        ``{"region": ([lo…], [hi…]) or {"lo", "hi"}, "eta": cell size(s)}`` of the abstract state.
    inputs
        ``{"step": grid step of Û on U, "u_prime": ([lo…], [hi…]) (optional: Û′ ⊆ Û, the inputs
        the controller may use)}``.
    disturbances
        ``{"step": grid step of Ŵ on W}`` (not needed when W is a point).
    delta, eps_range
        δ and Algorithm 1's range of ε (when the relation is found).
    reduction
        The model-order reduction; None is P = I.
    x0, x0_hat
        The initial state of the experiment and its pinned abstract state (optional).
    settings
        The config the stages read (``synthesis``, ``validation``, ``executor``, ``resources``,
        ``relation`` keys such as ``M_tilde``, ``eps_tilde``); defaults are the schemas'.
    cache_dir
        Where the content cache lives; None: :func:`user_cache_dir`.

    A problem is read-only once built: its pieces cannot be replaced (``dataclasses.replace(problem,
    relation=...)`` builds a new problem, checked and verified again), and the objects it holds are
    read-only themselves (frozen dataclasses, read-only arrays and records), so a certificate of it
    belongs to what it holds.

    Examples
    --------
    >>> import repro
    >>> problem = repro.Problem.from_experiment("counterexample_assumption_5_2")
    >>> problem.relation.verification["valid"]
    True
    """

    game: Game
    spec: Spec
    abstraction: Abstraction | None = None
    relation: Relation | None = None
    reduction: Reduction | None = None
    x0: np.ndarray | None = None
    x0_hat: np.ndarray | None = None
    settings: dict[str, Any] = field(default_factory=dict)
    cache_dir: Path | None = None
    repair: dict[str, Any] | None = None
    allow_unverified: bool = False
    grid: Mapping[str, Any] | None = None
    inputs: Mapping[str, Any] | None = None
    disturbances: Mapping[str, Any] | None = None
    delta: float = RelationSchema.delta
    eps_range: Sequence[float] = (0.01, 1.0)
    _run: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        from repro.framework.build import run_config

        set_ = functools.partial(object.__setattr__, self)
        for name, kind in (("game", Game), ("spec", Spec), ("reduction", (Reduction, type(None)))):
            _expect(name, getattr(self, name), kind)
        if self.settings is not None and not isinstance(self.settings, Mapping):
            raise ConfigError(f"Problem(settings=...) must be a dict of config groups, got {type(self.settings).__name__} "
                              f"{self.settings!r:.60}", key="settings",
                              fix="give settings=dict(synthesis=dict(...), validation=dict(...)) or leave it out")
        settings = deep_frozen(dict(self.settings or {}))
        set_("settings", settings)
        for name in ("grid", "inputs", "disturbances"):
            if isinstance(getattr(self, name), Mapping):
                set_(name, deep_frozen(dict(getattr(self, name))))
        set_("eps_range", _eps_range(self.eps_range))
        run = self._run
        if run is None or thawed(getattr(run, "plain", {})) != thawed(settings):
            run = run_config(thawed(settings))   # the settings read once, through the command line's schemas
        set_("_run", run)
        if self.reduction is None:
            set_("reduction", identity_reduction(self.game))
        set_("_config", {})
        if self.x0 is not None:
            set_("x0", frozen(_point(self.x0, self.game.s, "x0")))
        if self.x0_hat is not None:
            set_("x0_hat", frozen(np.atleast_1d(np.asarray(self.x0_hat, dtype=float))))
        if self.abstraction is None or self.relation is None:
            self._build_missing()
        self._check_types()
        self._verify()
        set_("_config", deep_frozen(self._config))
        set_("_pieces", self._content())

    def _build_missing(self) -> None:
        """The abstraction (from ``grid``, ``inputs``, ``disturbances``) and the relation (Algorithm 1),
        through the same config parsers and checks as the command line."""
        from repro.framework.build import Built, abstraction_inputs, budget_from_config, input_restriction
        from repro.framework.stages import build_relation, check_before_work

        if self.abstraction is None:
            self._config["abstraction"] = _abstraction_block(self.game, self.reduction, self.grid, self.inputs,
                                                             self.disturbances)
        elif self.grid is not None or self.inputs is not None or self.disturbances is not None:
            raise ConfigError("give either an abstraction or grid/inputs/disturbances, not both", key="abstraction",
                              fix="drop abstraction= or the grid keywords")
        block = self._config.get("abstraction")
        u_prime = inputs = None
        if self.abstraction is None:
            u_prime = input_restriction(block, self.reduction.game_r)
            inputs = abstraction_inputs(self.reduction.game_r, block, u_prime)
        set_ = functools.partial(object.__setattr__, self)
        if self.relation is None:
            lo, hi = (float(v) for v in self.eps_range)
            rel_cfg = {"source": "sdp", "delta": float(self.delta), "eps_range": [lo, hi],
                       **dict(self.settings.get("relation") or {})}
            rel_cfg.pop("M", None)
            if inputs is not None:          # sizes and budgets before any heavy work
                check_before_work(Built(self._run, self.game, self.reduction, self.spec, u_prime, inputs,
                                        budget_from_config(self._run.resources)))
            set_("relation", build_relation(rel_cfg, self.game, self.reduction, inputs or self.abstraction,
                                            u_prime=u_prime))
            self._config["relation"] = rel_cfg
            if self.relation.R_r is not None:
                set_("reduction", self.reduction.with_R_r(self.relation.R_r))
        if self.abstraction is None:
            set_("abstraction", inputs.build(self.reduction.game_r))     # on the relation's R̂_r (eq. (4.17))

    def _check_types(self) -> None:
        for name, kind in (("game", Game), ("spec", Spec), ("abstraction", Abstraction), ("relation", Relation),
                           ("reduction", (Reduction, type(None)))):
            _expect(name, getattr(self, name), kind)

    def _verify(self) -> None:
        """Check that the pieces belong together and verify the relation on them (exact, memoised by content:
        the verification a relation object carries is never read)."""
        from repro.framework.stages import Setup, check_problem, verified_relation

        set_ = functools.partial(object.__setattr__, self)
        check_problem(self.game, self.reduction, self.abstraction, self.relation)
        rel_cfg = {**dict(self.settings.get("relation") or {}), "allow_unverified": self.allow_unverified}
        relation, repair = verified_relation(rel_cfg, self.game, self.reduction, self.abstraction, self.relation)
        set_("relation", relation)
        if repair is not None and (self.repair is None or repair.get("repaired")):
            set_("repair", deep_frozen(dict(repair)))
        set_("_setup", Setup(self.game, self.reduction, self.spec, self.relation, self.abstraction, {}, self.repair))

    # ------------------------------------------------------------------ reading it
    def describe(self) -> str:
        """Sizes, the memory estimate and the relation's margins, before any heavy work (also ``repr``)."""
        from repro.framework.stages import memory_gib

        ab, spec, rel = self.abstraction, self.spec, self.relation
        ver = rel.verification or {}
        mem = memory_gib(ab, spec)
        lines = [f"Problem: game {self.game.name} (s = {self.game.s}, m = {self.game.m}, p = {self.game.p}), "
                 f"spec {spec.name} ({spec.problem}, H = {spec.horizon}, {spec.dfa.n_states} DFA states)",
                 f"  abstraction: {ab.grid.size} cells {tuple(ab.grid.shape)} + φ, |Û′| = {ab.u_hat.shape[0]}, "
                 f"|Ŵ| = {ab.w_hat.shape[0]}, reduction {'none (P = I)' if self.reduction.is_identity else 'P ' + str(self.reduction.P.shape)}",
                 f"  memory: dense kernel as the paper counts it {mem.get('dense_kernel', 0):.4g} GiB, "
                 f"policy {mem.get('policy', 0):.4g} GiB",
                 f"  relation ({rel.source}): ε = {rel.epsilon:.6g}, δ = {rel.delta:g}, "
                 f"verified ({ver.get('decision', '?')}): {bool(ver.get('valid'))}"]
        margins = ver.get("margins") or {}
        if margins:
            lines.append("  margins: " + ", ".join(f"{k} {v:.3g}" for k, v in margins.items()))
        if self.x0 is not None:
            lines.append(f"  x0 = {np.asarray(self.x0).tolist()}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.describe()

    def to_config(self, folder: str | Path, name: str | None = None, *, overwrite: bool = False) -> Path:
        """Write the YAML files that give the same run from the command line; returns the experiment file.

        ``python -m repro --config-dir <folder> experiment=<name>`` then composes this problem's model,
        spec, abstraction and relation (written out as found and verified, so that the run does not
        search again) and x0.  Only problems whose abstraction came from ``grid``/``inputs`` (or an
        experiment) can be written: an abstraction built by hand has no config block.

        ``name`` (default ``<game>_<spec>``) names the five files (``model/<name>.yaml`` …) and must be
        a plain file name (``[A-Za-z0-9_.-]``, no ``..``).  The package's own configs win over the
        folder's on the command line, so a name the package uses in one of the groups written
        (``quadrotor_psi2``) would run the package's problem: the default name then gets the prefix
        ``api_`` (``api_quadrotor_psi2``, the stem of the file returned), and a clashing ``name=`` is
        refused.  The files are written together (each to a temporary file, then all renamed: a full
        disk leaves none of them); a symlink in their place is refused, and so is a file there with
        other content, unless ``overwrite=True``.

        Raises
        ------
        ConfigError
            Naming ``name`` (or ``model.name``, ``spec.name`` for the default name) for an unsafe or
            clashing name; naming ``to_config.folder`` for a file of another problem in the way.
        OutputError
            Naming ``to_config.folder`` for a symlink, a full disk or a folder that cannot be written
            (nothing was written).
        """
        import yaml

        from repro.spec.dfa_ops import spec_to_config

        block = thawed(self._config.get("abstraction") or (self.settings.get("abstraction") if self.settings else None))
        if not block:
            raise ConfigError("this problem's abstraction was built by hand and has no config block", key="abstraction",
                              fix="build the problem with grid=…, inputs=…, disturbances=… to write it as YAML")
        if name is None:
            for key, part in (("model.name", self.game.name), ("spec.name", self.spec.name)):
                _config_name(part, key)
            name = f"{self.game.name}_{self.spec.name}"
            if _package_configs(name):
                name = f"api_{name}"
        key = "name"
        _config_name(name, key)
        clash = _package_configs(name)
        if clash:
            raise ConfigError(f"the package has its own {', '.join(clash)} named {name!r}, and the package's configs "
                              "win over the --config-dir folder's: the written experiment would not be the one "
                              "that runs", key=key, fix=f"choose another name, such as 'api_{name}'")
        try:
            root = Path(folder).expanduser()
        except TypeError:
            raise ConfigError(f"to_config(folder={folder!r:.60}) is not a folder path", key="to_config.folder",
                              fix="give the folder to write the YAML files into") from None
        rel = self.relation
        relation = {"source": f"api_{rel.source}", "M": np.asarray(rel.M).tolist(), "K": np.asarray(rel.K).tolist(),
                    "L": None if rel.L is None else np.asarray(rel.L).tolist(), "epsilon": float(rel.epsilon),
                    "delta": float(rel.delta), "kappa": None if rel.kappa is None else float(rel.kappa),
                    "R_tilde": None if rel.R_tilde is None else np.asarray(rel.R_tilde).tolist(),
                    "R_r": None if rel.R_r is None else np.asarray(rel.R_r).tolist()}
        reduction = None if self.reduction.is_identity else {"P": np.asarray(self.reduction.P).tolist()}
        experiment: dict[str, Any] = {
            "defaults": [{"override /model": name}, {"override /reduction": "identity"},
                         {"override /spec": name}, {"override /abstraction": name}, {"override /relation": name}],
            "name": name,
            "initial": {"x0": None if self.x0 is None else np.asarray(self.x0).tolist(), "x0_hat": None}}
        if dict(block).get("u_prime") is not None:
            experiment["abstraction"] = {"u_prime": dict(block)["u_prime"]}
        if reduction is not None:
            experiment["reduction"] = reduction
        texts = {"model": yaml.safe_dump(self.game.to_config(), sort_keys=False),
                 "spec": yaml.safe_dump(spec_to_config(self.spec), sort_keys=False),
                 "abstraction": yaml.safe_dump({k: v for k, v in dict(block).items() if k != "u_prime"},
                                               sort_keys=False),
                 "relation": yaml.safe_dump(relation, sort_keys=False),
                 "experiment": "# @package _global_\n" + yaml.safe_dump(experiment, sort_keys=False)}
        where = "to_config.folder"
        resolved = root.resolve()
        files: dict[Path, bytes] = {}
        for group, text in texts.items():
            path = root / group / f"{name}.yaml"
            if path.parent.exists() and not path.parent.resolve().is_relative_to(resolved):
                raise OutputError(f"{path.parent} leads outside {root} (a symlink); nothing was written", key=where,
                                  fix=f"remove the link {path.parent}, or write into another folder")
            data = text.encode()
            if path.is_symlink():
                raise OutputError(f"{path} is a symlink (to {os.readlink(path)}); nothing is written through it, and "
                                  "nothing was written", key=where, fix=f"remove the symlink {path}, or write elsewhere")
            if not overwrite and path.is_file() and path.read_bytes() != data:
                raise ConfigError(f"{path} exists and holds another problem's {group}; nothing was written",
                                  key=where, fix="write into another folder, give another name=, or pass "
                                                 "overwrite=True to replace the files")
            files[path] = data
        write_files_atomic(files, key=where, fix=f"free disk space, or give a writable folder instead of {root}")
        return root / "experiment" / f"{name}.yaml"

    def _content(self) -> str:
        """The content key of everything a certificate of this problem rests on."""
        from repro.framework.cache import content_key

        rel = self.relation
        ab = self.abstraction
        return content_key("problem", self.game, self.reduction, self.spec, ab, ab.sigma, ab.centers,
                           [rel.M, rel.K, rel.L, float(rel.epsilon), float(rel.delta), rel.kappa, rel.R_tilde,
                            rel.R_r, rel.u_prime], self.settings.get("relation"))

    def _current(self) -> Any:
        """The verified setup of the pieces (a problem cannot change once built)."""
        return self._setup

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_experiment(cls, name: str, overrides: Sequence[str] = (), *,
                        cache_dir: str | Path | None = None) -> "Problem":
        """The problem of ``experiment=<name>`` with Hydra-style ``overrides`` (as on the command line).

        Raises
        ------
        ReproError
            For a bad config (exit 2 on the command line), before any heavy work.
        """
        from repro.framework.build import compose_run, initial_points
        from repro.framework.stages import build_setup

        run = compose_run(name, overrides)
        # the relation stage caches too: not in the cwd
        where = str(cache_dir) if cache_dir is not None else (run.cache.dir or str(user_cache_dir()))
        run = run.with_groups(cache={"dir": where})
        setup = build_setup(run)
        x0, x0_hat = initial_points(run.initial)
        return cls(game=setup.game, spec=setup.spec, abstraction=setup.abstraction, relation=setup.relation,
                   reduction=setup.reduction, x0=x0, x0_hat=x0_hat, settings=dict(run.plain),
                   cache_dir=None if cache_dir is None else Path(cache_dir), repair=setup.repair,
                   allow_unverified=bool(run.relation.allow_unverified), _run=run)

    # ------------------------------------------------------------------ solving
    @property
    def verified(self) -> bool:
        """The relation verifies at zero tolerance on the current pieces (else no guarantee is given)."""
        return self._current().verified

    def _cache_cfg(self) -> dict[str, Any]:
        cache = dict(self.settings.get("cache") or {})
        if self.cache_dir is not None:
            cache["dir"] = str(self.cache_dir)
        elif not cache.get("dir"):
            cache["dir"] = str(user_cache_dir())
        return cache

    def solve(self, operator: str | None = None) -> "Solution":
        """Run the Bellman operator (``synthesis.operator``, default sound) and its sound certificate.

        Cached by content: the same problem is solved once.
        """
        from repro.framework.stages import check_abstraction_memory, synthesis_stage

        syn = dict(self.settings.get("synthesis") or {})
        if operator is not None:
            syn["operator"] = operator
        check_abstraction_memory(self.abstraction, self.spec, self._run, with_monte_carlo=False)
        hits: dict[str, bool] = {}
        setup = self._current()
        cert = synthesis_stage(setup, syn, self._cache_cfg(), hits)
        solution = Solution(problem=self, result=cert.result, sound=cert.sound, paper=cert.paper, cache_hits=hits,
                            pieces=self._pieces)
        _ISSUED.add(solution)
        return solution


#: The solutions solve() gave (the objects themselves: a copy, a replace() or one built by hand is not one).
_ISSUED: "weakref.WeakSet[Solution]" = weakref.WeakSet()
#: The starts whose Monte Carlo lay below their guarantee, by the content key of the problem (this process).
_CONTRADICTED: dict[str, list[tuple[int, int, dict[str, Any]]]] = {}


@dataclass(frozen=True, eq=False)
class Solution:
    """The solution of a :class:`Problem`: values, Markov policy, worst-case adversary, certificate.

    Made by :meth:`Problem.solve`; read-only.  A solution certifies only what ``solve()`` computed
    for its problem: one built by hand, or by ``dataclasses.replace`` with other results, gives no
    guarantee (:meth:`guarantee_at` refuses it).

    Attributes
    ----------
    result
        The run's operator (its policy drives the controller).
    sound
        The sound certificate of that policy (``guarantee`` reads it).
    paper
        The paper operator's values when δ > 0 (valid under Assumption 5.2 only), else None.
    """

    problem: Problem
    result: SynthesisResult
    sound: SynthesisResult
    paper: SynthesisResult | None = None
    cache_hits: Mapping[str, bool] = field(default_factory=dict)
    pieces: str | None = None          # content key of the problem it was solved for

    def __post_init__(self) -> None:
        _expect("problem", self.problem, Problem)
        object.__setattr__(self, "cache_hits", deep_frozen(dict(self.cache_hits)))

    def _check_current(self) -> None:
        """Refuse to certify with values that ``solve()`` of this problem did not give."""
        p = self.problem
        # the content again (cheap: small arrays and the centres): also a change behind the frozen fields' back
        if self not in _ISSUED or self.pieces != p._pieces or p._content() != p._pieces:
            raise ConfigError("this solution was not made by solve() of its problem (built by hand, or its results "
                              "or problem replaced): its values certify nothing", key="problem",
                              fix="call problem.solve() and use the solution it returns")

    @property
    def V(self) -> np.ndarray:
        """V_H on the grid cells, shape (|Q|, n_1, …, n_s) (values.npz ``V``)."""
        grid = self.problem.abstraction.grid
        return self.result.V.reshape(self.problem.spec.dfa.n_states, *grid.shape)

    @property
    def policy(self) -> np.ndarray:
        """ρ_k(x̂, q) as indices into Û′, shape (H, |Q|, n_cells) (policy.npz ``policy``)."""
        return self.result.policy

    def _initial(self, x0, x0_hat=None):
        from repro.framework.stages import initial_state

        p = self.problem
        x0 = np.atleast_1d(np.asarray(x0, dtype=float))
        if x0_hat is None and p.x0_hat is not None and p.x0 is not None and np.array_equal(x0, p.x0):
            x0_hat = p.x0_hat
        return initial_state(x0, None if x0_hat is None else np.asarray(x0_hat, float), p.game, p.abstraction,
                             p.reduction, p.relation, p.spec, self.sound)

    def guarantee_at(self, x0, x0_hat=None) -> float | None:
        """The certified probability of satisfying the property from x0 (results.json ``guarantee``).

        x̂0 follows the experiment's rule: its pinned ``initial.x0_hat`` when x0 is its
        ``initial.x0``, else the cell of Π_x((PᵀMP)⁻¹PᵀM x0); ``x0_hat`` pins it.  None when the
        relation does not verify.
        """
        init = self._certified_start(x0, x0_hat)
        return self.sound.guarantee(init.value) if self.problem.verified else None

    def _certified_start(self, x0, x0_hat=None):
        """The initial state a guarantee is stated for, after every check a guarantee needs: the solution is
        what ``solve()`` of its unchanged problem gave, and no Monte Carlo contradicted it from there."""
        _expect_point("x0", x0)
        self._check_current()
        init = self._initial(x0, x0_hat)
        self._refuse_contradicted(init)
        return init

    def _refuse_contradicted(self, init) -> None:
        """A start whose Monte Carlo (:meth:`simulate`) lay below its guarantee gets no guarantee: a bug report
        (for every solution of the same problem in this process)."""
        for cell, q0_bar, record in _CONTRADICTED.get(self.pieces, ()):
            if cell == init.cell and q0_bar == init.q0_bar:
                raise GuaranteeContradicted(
                    f"a Monte Carlo of this controller from x̂0 = {np.asarray(init.x0_hat).tolist()} (q̄0 = "
                    f"{self.problem.spec.dfa.states[q0_bar]}) gave P_e ∈ [{record['ci_low']:.6f}, "
                    f"{record['ci_high']:.6f}] (99 %), below the guarantee {record['guarantee']:.6f}: the "
                    "certificate or the simulation is wrong", key="validation",
                    fix="please report it with the problem; no guarantee is given from this start")

    def to_xarray(self):
        """V_H as an ``xarray.DataArray`` with dims ``(q, x1, …, xs)`` and the cell centres as coordinates."""
        import xarray as xr

        p = self.problem
        grid = p.abstraction.grid
        dims = ["q"] + [f"x{k + 1}" for k in range(grid.dim)]
        coords = {"q": list(p.spec.dfa.states), **{f"x{k + 1}": grid.centers_along(k) for k in range(grid.dim)}}
        return xr.DataArray(self.V, dims=dims, coords=coords, name="V",
                            attrs={"operator": self.result.operator, "problem": self.result.problem,
                                   "epsilon": self.result.epsilon, "delta": self.result.delta})

    def to_pandas(self):
        """V_H as a long ``pandas.DataFrame``: one row per (q, cell) with the cell centre."""
        return self.to_xarray().to_dataframe().reset_index()

    def plot(self, ax=None):
        """Heatmaps (2-D) or curves (1-D) of V_H per DFA state; returns the matplotlib figure."""
        from repro.plots import plot_values

        grid = self.problem.abstraction.grid
        return plot_values(self.V, self.problem.spec.dfa.states, [grid.centers_along(k) for k in range(grid.dim)])

    def export_controller(self, path, format: str = "npz", *, x0=None, x0_hat=None):
        """Write the refined controller C̃_ρ and its certificate out of ``repro`` (see :mod:`repro.export.controller`).

        ``format="npz"``: ``<path>.npz`` + ``<path>.py`` (numpy only); ``"c"``: ``<path>.c`` +
        ``<path>.h`` (C99); both with ``<path>.json``.  Refused when the relation does not verify.
        """
        from repro.export.controller import export_controller

        return export_controller(self, path, format, x0=x0, x0_hat=x0_hat)

    def simulate(self, x0=None, n_runs: int = 10_000, adversary: str = "uniform", seed: int = 0, *,
                 x0_hat=None, executor: str | None = None, **kwargs) -> MonteCarloResult:
        """Monte Carlo of the refined controller on the concrete game (see :func:`repro.core.validation.monte_carlo`).

        The memory and work budgets are checked first (``resources``).  The result carries the
        guarantee at that start (``guarantee``) and ``contradicts_guarantee``, set (and warned
        about) exactly as the command line's ``empirical.contradicts_guarantee``.
        """
        from repro.core.resources import check_monte_carlo
        from repro.core.validation import ALL_ADVERSARIES, monte_carlo, strongest_adversary, whole_number
        from repro.framework.build import budget_from_config
        from repro.framework.stages import empirical_record, monte_carlo_options

        n_runs = whole_number("validation.n_runs", n_runs, 1, "n_runs")
        seed = whole_number("validation.seed", seed, 0, "seed")
        self._check_current()
        p = self.problem
        x0 = p.x0 if x0 is None else x0
        if x0 is None:
            raise ConfigError("simulate needs x0", key="initial.x0", fix="give simulate(x0=[...])")
        _expect_point("x0", x0)
        check_monte_carlo(int(n_runs), p.spec.horizon, budget_from_config(p._run.resources))
        init = self._initial(x0, x0_hat)
        opts = monte_carlo_options(p._run)
        opts.update(n_runs=int(n_runs), adversary=adversary, seed=int(seed), latency_steps=0)
        if executor is not None:
            opts["executor"] = str(executor)
        opts.update(kwargs)
        if opts["adversary"] == ALL_ADVERSARIES:
            mc = strongest_adversary(lambda adv: monte_carlo(p.game, p.abstraction, p.spec, p.relation, self.result,
                                                             p.reduction, init.x0, init.cell,
                                                             **{**opts, "adversary": adv}),
                                     self.result.adversary is not None)
        else:
            mc = monte_carlo(p.game, p.abstraction, p.spec, p.relation, self.result, p.reduction, init.x0, init.cell,
                             **opts)
        guarantee = self.sound.guarantee(init.value) if p.verified else None
        record = empirical_record(mc, guarantee)    # warns, as the command line does, on a contradiction
        if record["contradicts_guarantee"]:
            _CONTRADICTED.setdefault(self.pieces, []).append((init.cell, init.q0_bar, {**record, "guarantee": guarantee}))
        return replace(mc, guarantee=guarantee)


def _expect(name: str, value: Any, kind: type | tuple[type, ...]) -> None:
    """Refuse an argument of the wrong type, naming it and the type expected."""
    if not isinstance(value, kind):
        kinds = kind if isinstance(kind, tuple) else (kind,)
        want = " or ".join("None" if k is type(None) else f"{k.__module__}.{k.__name__}" for k in kinds)
        raise ConfigError(f"Problem({name}=...) must be a {want}, got {type(value).__name__} {value!r:.60}",
                          key=name, fix=f"build the {name} object first, or use repro.Problem.from_experiment(...)")


#: A config name: a plain file name (the five files ``<group>/<name>.yaml``), nothing Hydra reads otherwise.
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,199}")
#: The groups :meth:`Problem.to_config` writes a file into.
_GROUPS = ("model", "spec", "abstraction", "relation", "experiment")


def _config_name(name: Any, key: str) -> str:
    """Refuse a name that is not a plain file name (a path separator, ``..``, other characters)."""
    if not isinstance(name, str) or not _NAME.fullmatch(name) or ".." in name:
        raise ConfigError(f"{key} = {name!r:.80} cannot name the config files (<group>/<name>.yaml): only letters, "
                          "digits, '_', '.' and '-' are allowed, with no '..' and at most 200 characters, so that "
                          "the files stay in the folder", key=key,
                          fix="give name='my_problem' (to_config(folder, name=...)), or rename the game or spec")
    return name


def _package_configs(name: str) -> list[str]:
    """The groups of the package's own configs (``repro/conf``) that have an option ``name``."""
    from importlib.resources import files

    conf = files("repro.conf")
    return [f"{group}/{name}" for group in _GROUPS
            if (conf / group / f"{name}.yaml").is_file() or (conf / group / name).is_dir()]


def _eps_range(value: Any) -> tuple[float, float]:
    """``eps_range=`` checked: two finite numbers ``0 < lo < hi`` (Algorithm 1's range of ε, as ``relation.eps_range``)."""
    fix = "give eps_range=(lo, hi), two finite numbers with 0 < lo < hi, such as (0.01, 1.0)"
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence) and not isinstance(value, np.ndarray):
        raise ConfigError(f"eps_range = {value!r:.60} is not a pair of numbers", key="eps_range", fix=fix)
    items = list(np.asarray(value, dtype=object).reshape(-1)) if isinstance(value, np.ndarray) else list(value)
    if len(items) != 2 or any(isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating))
                              for v in items):
        raise ConfigError(f"eps_range = {value!r:.60} is not two numbers", key="eps_range", fix=fix)
    lo, hi = (float(v) for v in items)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo < hi):
        raise ConfigError(f"eps_range = ({lo}, {hi}) is not a range 0 < lo < hi of finite numbers", key="eps_range",
                          fix=fix)
    return lo, hi


def _expect_point(name: str, value: Any) -> None:
    """Refuse a point that is not a list of numbers, naming the argument."""
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {value!r:.60} is not a list of numbers", key=f"initial.{name}",
                          fix=f"give {name} as a list of numbers, one per state") from None


@dataclass(frozen=True)
class RunResult:
    """What :func:`run` produced: the ``results.json`` record and where the run's files are."""

    results: dict[str, Any]
    out_dir: Path | None

    @property
    def guarantee(self) -> float | None:
        """results.json ``guarantee``."""
        return self.results.get("guarantee")


def run(name: str, overrides: Sequence[str] = (), *, out_dir: str | Path | None = None) -> RunResult:
    """Exactly what ``python -m repro experiment=<name> <overrides>`` does, from Python.

    The run writes its outputs (results.json, values.npz, policy.npz, figures, manifest) into
    ``out_dir`` (default: ``outputs/<name>/<time>`` like the command line) and is tracked in
    MLflow as configured.  ``run(...).results`` is the content of results.json.
    """
    from repro.framework.build import compose_run
    from repro.framework.tracking import Tracker
    from repro.tasks.runner import run as run_experiment

    cfg = compose_run(name, overrides)
    if out_dir is None:
        stamp = _dt.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
        out_dir = Path("outputs") / str(cfg.plain.get("name") or name) / stamp
    out = Path(out_dir)
    with Tracker(cfg.plain, out) as tracker:
        results = run_experiment(cfg, out)
        tracker.log_results(results)
    return RunResult(results, out)
