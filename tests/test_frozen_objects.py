"""Nothing changes after it was checked (issue 33, item 2).

Every public and private attribute of every object a certificate rests on (the game, the spec and
its DFA, the relation, the reduction, the abstraction, its grid and kernel, the problem, the
solution and its results) is tried after construction and after ``solve()``: assigning it,
deleting it, writing its array elements, changing the mappings and lists it holds.  Each try must
be refused, and the guarantee afterwards must be the one before.  A change made behind the frozen
fields' back (``object.__setattr__``) must leave no guarantee standing either.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import repro
from repro.base.immutable import is_read_only
from repro.core.abstraction import Abstraction, UniformGrid
from repro.core.models import Box, Game
from repro.errors import GuaranteeContradicted, ReproError
from repro.relation import Relation
from repro.spec.automata import Spec

X0 = [-0.5]
SENTINEL = object()


def line_game(noise: float = 0.01) -> Game:
    """x⁺ = u + noise·ς, y = x, U = [−1, 1], W = {0}."""
    return Game(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[noise]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]), name="line")


def reach(lo: float = 0.3, hi: float = 0.7, horizon: int = 3) -> Spec:
    return Spec.from_config({"name": "reach", "problem": "satisfaction", "horizon": horizon,
                             "states": ["go", "done"], "initial": "go", "accepting": ["done"],
                             "labels": {"goal": f"[{lo}, {hi}]", "other": "else"},
                             "transitions": {"go": {"goal": "done", "other": "go"}, "done": "done"}})


def line_abstraction(game: Game) -> Abstraction:
    return Abstraction(game, UniformGrid(Box([-1.0], [1.0]), [0.1]), np.array([[0.5], [0.9]]), np.zeros((1, 1)))


def line_relation() -> Relation:
    return Relation(M=[[1.0]], K=[[0.0]], L=None, epsilon=0.0505, delta=0.0, R_tilde=[[1.0]])


def problem(tmp_path) -> repro.Problem:
    game = line_game()
    return repro.Problem(game=game, spec=reach(), abstraction=line_abstraction(game), relation=line_relation(),
                         cache_dir=tmp_path)


def attributes(obj) -> list[str]:
    """Every attribute the object holds: its dataclass fields and everything in its ``__dict__``."""
    names = set(getattr(obj, "__dict__", {}))
    if dataclasses.is_dataclass(obj):
        names |= {f.name for f in dataclasses.fields(obj)}
    return sorted(names)


def refuses_change(value, where: str, seen: set[int]) -> None:
    """Every array inside ``value`` is read-only, every mapping and list refuses a change (recursively)."""
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        assert is_read_only(value), f"{where}: a writable array"
        if value.size and value.dtype.kind not in "OUS":
            with pytest.raises(ValueError):
                value.flat[0] = value.flat[0]
    elif isinstance(value, dict):
        with pytest.raises(TypeError):
            value["__probe__"] = 1
        for k, v in value.items():
            refuses_change(v, f"{where}[{k!r}]", seen)
    elif isinstance(value, list):
        with pytest.raises(TypeError):
            value.append(1)
        for i, v in enumerate(value):
            refuses_change(v, f"{where}[{i}]", seen)
    elif isinstance(value, tuple):
        for i, v in enumerate(value):
            refuses_change(v, f"{where}[{i}]", seen)


def pieces(p: repro.Problem, sol: repro.Solution | None) -> dict[str, object]:
    ab = p.abstraction
    out = {"game": p.game, "spec": p.spec, "dfa": p.spec.dfa, "labelling": p.spec.labelling,
           "relation": p.relation, "reduction": p.reduction, "abstraction": ab, "grid": ab.grid, "problem": p}
    if sol is not None:
        out.update(kernel=ab.kernel, levels=ab.kernel.levels[0], solution=sol, result=sol.result, sound=sol.sound)
    return out


def try_every_change(objects: dict[str, object]) -> list[str]:
    """Try every change on every object; return what was let through (nothing, if all is well)."""
    through = []
    for label, obj in objects.items():
        for name in attributes(obj) + ["__probe__"]:
            where = f"{label}.{name}"
            for change in (lambda: setattr(obj, name, SENTINEL), lambda: delattr(obj, name)):
                try:
                    change()
                except (AttributeError, TypeError):
                    pass
                else:
                    through.append(where)
            if name != "__probe__":
                value = getattr(obj, name)
                if not dataclasses.is_dataclass(value):   # the dataclasses inside are objects tried in their turn
                    refuses_change(value, where, set())
    return through


def test_every_attribute_of_every_object_refuses_a_change_and_the_guarantee_stands(tmp_path):
    p = problem(tmp_path)
    assert try_every_change(pieces(p, None)) == []           # after construction
    sol = p.solve()
    g = sol.guarantee_at(X0)
    assert g is not None and 0.5 < g <= 1.0
    assert try_every_change(pieces(p, sol)) == []            # after solve() (the kernel is built by now)
    assert sol.guarantee_at(X0) == g
    assert problem(tmp_path).solve().guarantee_at(X0) == g   # an honest problem on the same cache


@pytest.mark.parametrize("name, value", [("sigma", np.array([0.5])), ("game", line_game(0.3)),
                                         ("_kernel", None), ("w_hat", np.zeros((1, 1)))])
def test_the_audit_changes_of_an_abstraction_are_refused(tmp_path, name, value):
    """Issue 33's table: ``ab.sigma = …``, ``ab.game = noisy``, ``ab._kernel = …`` certified 0.9999… against a
    truth of 0.3108; they are refused now, and an honest problem on the same cache is not poisoned."""
    p = problem(tmp_path)
    g = p.solve().guarantee_at(X0)
    with pytest.raises((dataclasses.FrozenInstanceError, AttributeError, TypeError)):
        setattr(p.abstraction, name, value)
    assert problem(tmp_path).solve().guarantee_at(X0) == g


@pytest.mark.parametrize("label, name", [("abstraction", "sigma"), ("abstraction", "centers"),
                                         ("abstraction", "game"), ("game", "R"), ("relation", "epsilon"),
                                         ("spec", "horizon")])
def test_a_change_behind_the_frozen_fields_back_leaves_no_guarantee(tmp_path, label, name):
    """``object.__setattr__`` passes any dataclass' guard: the solution's content check sees the change."""
    p = problem(tmp_path)
    sol = p.solve()
    assert sol.guarantee_at(X0) is not None
    obj = pieces(p, sol)[label]
    old = getattr(obj, name)
    new = {"sigma": lambda: np.array([0.5]), "centers": lambda: np.asarray(old) + 0.01, "game": lambda: line_game(0.3),
           "R": lambda: np.array([[0.3]]), "epsilon": lambda: 0.5, "horizon": lambda: 7}[name]()
    object.__setattr__(obj, name, new)
    try:
        with pytest.raises(ReproError, match="not made by solve"):
            sol.guarantee_at(X0)
    finally:
        object.__setattr__(obj, name, old)
    assert sol.guarantee_at(X0) is not None


def test_a_contradicted_start_has_no_guarantee_in_any_solution_of_the_problem(tmp_path, monkeypatch):
    """A Monte Carlo interval below the guarantee is a bug report: ``guarantee_at`` and the export refuse
    that start from then on, for this solution and for a new ``solve()`` of the same problem."""
    import repro.framework.stages as stages

    real = stages.empirical_record

    def contradicted(mc, guarantee):
        return {**real(mc, None), "contradicts_guarantee": True, "ci_low": 0.0, "ci_high": 0.01}

    monkeypatch.setattr(repro.api, "_CONTRADICTED", {})       # this process' record, for this test only
    p = problem(tmp_path)
    sol = p.solve()
    monkeypatch.setattr(stages, "empirical_record", contradicted)
    sol.simulate(x0=X0, n_runs=50, seed=0)
    for s in (sol, p.solve(), problem(tmp_path).solve()):
        with pytest.raises(GuaranteeContradicted, match="below the guarantee"):
            s.guarantee_at(X0)
        with pytest.raises(GuaranteeContradicted):
            s.export_controller(tmp_path / "ctrl", "npz", x0=X0)
    assert sol.guarantee_at([0.5]) is not None                # another start of the grid is not contradicted


def test_a_hand_built_solution_exports_nothing(tmp_path):
    p = problem(tmp_path)
    sol = p.solve()
    game = line_game()
    other = repro.Problem(game=game, spec=reach(horizon=5), abstraction=line_abstraction(game),
                          relation=line_relation(), cache_dir=tmp_path).solve()
    for forged in (dataclasses.replace(sol, result=other.result, sound=other.sound),
                   repro.Solution(problem=p, result=other.result, sound=other.sound, pieces=sol.pieces),
                   dataclasses.replace(sol, sound=other.sound)):
        with pytest.raises(ReproError, match="not made by solve"):
            forged.export_controller(tmp_path / "ctrl", "npz", x0=X0)
        with pytest.raises(ReproError, match="not made by solve"):
            forged.guarantee_at(X0)
