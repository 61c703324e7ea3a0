"""Every decision on the initial state is exact (issue 33, item 3).

q̄0 = τ(q0, L(h(x0))) is labelled on the exact C x0 of the floats C and x0, not on fl(C x0), and
the relatedness ‖x0 − P x̂‖_M ≤ ε of the chosen x̂0 and of the cells behind the best guarantee is
decided as (x0 − P x̂)ᵀ M (x0 − P x̂) ≤ ε² in rational arithmetic, not on a float distance.
Each case below was decided the other way by the float code.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from flint import fmpq

import repro
from repro.core.abstraction import Abstraction, UniformGrid
from repro.core.models import Box, Game
from repro.core.reduction import identity_reduction
from repro.errors import InitialStateError
from repro.framework.config import compose_experiment
from repro.framework.stages import initial_cells, initial_state
from repro.relation import Relation
from repro.spec.automata import Spec

LO = 0.1 + 0.2                      # fl(0.1 + 0.2) = 0.30000000000000004 > the exact 0.1 + 0.2 of the floats


def reach(goal: str, horizon: int) -> Spec:
    return Spec.from_config({"name": "reach", "problem": "satisfaction", "horizon": horizon,
                             "states": ["go", "done"], "initial": "go", "accepting": ["done"],
                             "labels": {"goal": goal, "other": "else"},
                             "transitions": {"go": {"goal": "done", "other": "go"}, "done": "done"}})


def plane_game() -> Game:
    """x⁺ = u + 0.01 ς in the plane, y = x1 + x2."""
    return Game(A=np.zeros((2, 2)), B=np.eye(2), C=[[1.0, 1.0]], D=np.zeros((2, 1)), E=[0.0, 0.0],
                F=[[0.0, 0.0]], R=0.01 * np.eye(2), U=Box([-1.0, -1.0], [1.0, 1.0]), W=Box([0.0], [0.0]),
                name="plane")


def line_game(A: float = 0.0) -> Game:
    return Game(A=[[A]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.01]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]), name="line")


# ----------------------------------------------------------------------------- (a) the initial label
def test_fl_of_C_x0_on_a_closed_end_does_not_label_x0():
    """y = x1 + x2 at x0 = (0.1, 0.2), goal [0.30000000000000004, 2]: fl(y) is in the goal, the exact y is
    not, so q̄0 stays ``go`` and the certified 1.0 of the float label is gone (the truth is ≈ 0: the
    input keeps y near −1)."""
    assert Fraction(0.1) + Fraction(0.2) < Fraction(LO) and repr(LO) == "0.30000000000000004"
    game, spec = plane_game(), reach(f"[{LO!r}, 2]", 3)
    ab = Abstraction(game, UniformGrid(Box([-1.0, -1.0], [1.0, 1.0]), [0.1, 0.1]), np.array([[-0.5, -0.5]]),
                     np.zeros((1, 1)))
    rel = Relation(M=2.0 * np.eye(2), K=np.zeros((2, 2)), L=None, epsilon=0.101, delta=0.0, R_tilde=np.eye(2))
    p = repro.Problem(game=game, spec=spec, abstraction=ab, relation=rel)
    assert p.verified
    x0 = np.array([0.1, 0.2])
    at = initial_cells(x0, None, p.game, p.abstraction, p.reduction, p.relation, p.spec)
    assert at.q0_bar == spec.dfa.states.index("go")
    g = p.solve().guarantee_at(x0)
    assert g is not None and g < 1e-3                      # the float label certified 1.0


def test_the_exact_label_respects_open_and_closed_ends():
    """The shared label function: an exact y on a closed end is inside, on an open end outside; the
    float label of fl(0.1 + 0.2) is not what decides."""
    from repro.framework.stages import exact_label, exact_output, initial_dfa_state

    game = plane_game()
    closed, opened = reach(f"[{LO!r}, 2]", 1), reach(f"({LO!r}, 2]", 1)
    goal, other = closed.labelling.letters.index("goal"), closed.labelling.letters.index("other")
    assert closed.labelling.label(game.output(np.array([0.1, 0.2])))[0] == goal     # the float label
    y = exact_output(game, np.array([0.1, 0.2]))[0]
    assert Fraction(int(y.p), int(y.q)) == Fraction(0.1) + Fraction(0.2)
    assert exact_label(closed.labelling, exact_output(game, np.array([0.1, 0.2]))) == other
    assert exact_label(closed.labelling, exact_output(game, np.array([LO, 0.0]))) == goal        # y = lo exactly
    assert exact_label(opened.labelling, exact_output(game, np.array([LO, 0.0]))) == other
    assert exact_label(closed.labelling, exact_output(game, np.array([1.0, 1.0]))) == goal       # y = hi exactly
    assert exact_label(opened.labelling, exact_output(game, np.array([1.0, 1.0 + 2 ** -52]))) == other
    assert initial_dfa_state(np.array([0.1, 0.2]), game, closed) == closed.dfa.states.index("go")
    assert initial_dfa_state(np.array([LO, 0.0]), game, closed) == closed.dfa.states.index("done")


def test_the_unbounded_record_at_x0_uses_the_exact_label(tmp_path):
    """patrol robot with y1 = x1 − 1e-300·x2: at x0 = (5, 5.5) fl(y1) = 5 is on the target's closed end,
    the exact y1 is below it; ``lower_at_x0`` was 1.0 (q̄0 accepting), it is the value at ``q0``."""
    cfg = compose_experiment("benchmarks/patrol_robot_disturbance",
                             ["tracking=none", f"cache.dir={tmp_path}", "abstraction.eta=[0.5,0.5]",
                              "spec.max_horizon=8", "model.C=[[1.0,-1e-300],[0.0,1.0]]", "initial.x0=[5.0,5.5]"])
    from repro.tasks.unbounded import resolve_horizon

    _, rec = resolve_horizon(cfg)
    assert rec["lower_at_x0"] is not None and rec["lower_at_x0"] < 0.5
    assert rec["upper_at_x0"] < 1.0


# ----------------------------------------------------------------------------- (b) relatedness
def walk_problem(goal: str) -> repro.Problem:
    """x⁺ = x + u + 0.01 ς with u = −(x − x̂) + û, û = 0: the controlled state jumps to x̂ (M = 1, ε = 0.0505)."""
    game = line_game(A=1.0)
    ab = Abstraction(game, UniformGrid(Box([-1.0], [1.0]), [0.1]), np.array([[0.0]]), np.zeros((1, 1)))
    rel = Relation(M=[[1.0]], K=[[-1.0]], L=None, epsilon=0.0505, delta=0.0, R_tilde=[[1.0]])
    return repro.Problem(game=game, spec=reach(goal, 1), abstraction=ab, relation=rel)


def just_outside(c: float, eps: float, relation: Relation) -> float:
    """A float x0 below c − ε whose float distance to c is ≤ ε while the exact one exceeds it."""
    x0 = c - eps
    for _ in range(200):
        x0 = math.nextafter(x0, -math.inf)
        exact = (Fraction(x0) - Fraction(c)) ** 2
        if exact > Fraction(eps) ** 2 and relation.distance(np.array([x0]), np.array([c])) <= eps:
            return x0
    raise AssertionError("no such x0")


def test_a_cell_the_float_distance_relates_but_the_exact_one_does_not_is_refused():
    """x0 one ulp below c − ε (c = 0.05): ‖x0 − c‖² exceeds ε² by 4e-18 of it, the float distance is ε.
    Pinned as x̂0 it is refused; it is not among the related cells, so the best guarantee (0.9999997 from
    that cell before) is the other related cell's."""
    c, eps = 0.05, 0.0505
    p = walk_problem(f"[{c - eps!r}, 0.3]")        # the goal starts at c − ε, so x0 is outside it
    assert p.verified
    x0 = just_outside(c, eps, p.relation)
    excess = ((Fraction(x0) - Fraction(c)) ** 2 - Fraction(eps) ** 2) / Fraction(eps) ** 2
    assert 0 < excess < 1e-16
    ab = p.abstraction
    k = int(ab.grid.locate(np.array([c]))[0])
    assert ab.centers[k, 0] == c
    with pytest.raises(InitialStateError, match="not related") as err:
        initial_cells(np.array([x0]), np.array([c]), p.game, ab, p.reduction, p.relation, p.spec)
    assert err.value.key == "initial.x0_hat"
    sol = p.solve()
    with pytest.raises(InitialStateError, match="not related"):
        sol.guarantee_at([x0], x0_hat=[c])
    at = initial_cells(np.array([x0]), None, p.game, ab, p.reduction, p.relation, p.spec)
    assert not at.related[k] and at.related.sum() == 1 and at.related[k - 1]
    init = initial_state(np.array([x0]), None, p.game, ab, p.reduction, p.relation, p.spec, sol.sound)
    assert init.related_cells == 1 and init.best_cell == k - 1 and init.best_value < 1e-3


def test_x0_exactly_on_the_boundary_is_related():
    """‖x0 − x̂0‖²_M = ε² exactly (M = 2.25, ε = 1.5 x0, x̂0 = 0), while the float distance exceeds ε:
    accepted (was refused), and counted among the related cells."""
    game = line_game()
    ab = Abstraction(game, UniformGrid(Box([-1.0625], [1.0625]), [0.125]), np.array([[0.0]]), np.zeros((1, 1)))
    k = int(ab.grid.locate(np.array([0.0]))[0])
    assert ab.centers[k, 0] == 0.0
    red = identity_reduction(game)
    for mant in range(2 ** 50 + 1, 2 ** 50 + 20001, 2):
        x0 = mant * 2.0 ** -56
        eps = 1.5 * x0
        rel = Relation(M=[[2.25]], K=[[0.0]], L=None, epsilon=eps, delta=0.0, R_tilde=[[1.0]])
        if rel.distance(np.array([x0]), np.array([0.0])) > eps:
            break
    else:
        raise AssertionError("no x0 with a float distance above ε")
    assert Fraction(2.25) * Fraction(x0) ** 2 == Fraction(eps) ** 2           # exactly on the boundary
    spec = reach("[0.5, 1]", 1)
    for pinned in (None, np.array([0.0])):
        at = initial_cells(np.array([x0]), pinned, game, ab, red, rel, spec)
        assert at.cell == k and at.related[k] and at.projection_cell == k
    # one ulp further out is refused
    out = math.nextafter(x0, math.inf)
    with pytest.raises(InitialStateError, match="not related"):
        initial_cells(np.array([out]), np.array([0.0]), game, ab, red, rel, spec)


def test_the_float_prefilter_agrees_with_rational_arithmetic_on_every_cell():
    """related_cells on a 2-D grid with a non-diagonal M and a reduction P against the exact decision of
    every cell, at x0 chosen so that many centres lie within a few ulps of the sphere."""
    from repro.framework.stages import related_cells, squared_distance_exact

    rng = np.random.default_rng(7)
    centers = UniformGrid(Box([-1.0, -1.0], [1.0, 1.0]), [0.05, 0.05]).centers()
    P = np.array([[1.0, 0.1], [0.3, 1.0], [0.2, -0.7]])
    M = np.array([[2.0, 0.3, 0.1], [0.3, 1.5, -0.2], [0.1, -0.2, 1.1]])
    for _ in range(3):
        x0 = P @ rng.uniform(-0.5, 0.5, 2)
        k = int(rng.integers(centers.shape[0]))
        eps = math.sqrt(float(squared_distance_exact(x0, centers[k], P, M)))      # centre k within an ulp
        mask = related_cells(x0, centers, P, M, eps)
        e2 = fmpq(*eps.as_integer_ratio()) ** 2
        near = np.flatnonzero(np.abs(np.einsum("bi,ij,bj->b", x0 - centers @ P.T, M, x0 - centers @ P.T)
                                     - eps * eps) < 1e-2 * eps * eps)
        for j in near:
            assert mask[j] == (squared_distance_exact(x0, centers[j], P, M) <= e2), j
        far = np.setdiff1d(np.arange(centers.shape[0]), near)
        d = np.sqrt(np.einsum("bi,ij,bj->b", x0 - centers[far] @ P.T, M, x0 - centers[far] @ P.T))
        assert np.array_equal(mask[far], d < eps)
