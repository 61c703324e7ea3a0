"""Canonical cases with known answers, shared by the tests, the benchmarks and the doctests.

As cvxpy's ``solver_test_helpers`` does for solvers, every operator, backend and checker
of ``repro`` is run against the same small set of systems: the paper's three systems as
configured in ``conf/`` (:func:`paper_case`), and tiny grids with brute-force answers.
"""

from __future__ import annotations

import math
from copy import deepcopy
from dataclasses import replace
from functools import lru_cache
from typing import Any

import numpy as np

from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.reduction import Reduction, reduce_game
from repro.errors import ConfigError
from repro.framework.build import (
    abstraction_from_config,
    box_from_config,
    game_from_config,
    reduction_from_config,
    relation_from_config,
)
from repro.relation import Relation
from repro.spec.automata import Spec


def counterexample(horizon: int = 30) -> tuple[Game, Reduction, Relation, Abstraction, Spec]:
    """The smallest game on which the paper's (1 − δ) operator is not a bound (docs/soundness.md).

    x⁺ = u + 0.01ς, y = x, U = [−1, 1], W = {0}; the abstraction is far noisier (R̂_r = 1);
    δ = 0.3, M = 1, K = 0, ε = c·|0.01 − 1| + η/2 with c = √χ²⁻¹₁(0.7) (verified), Û′ = {0};
    grid [−6, 6] with η = 0.1; reach [0.2, 5] within ``horizon`` steps.  The truth from x0 = 0 is
    at most horizon·Q(20) ≈ 1e-87; the paper's operator gives 18.4 %, the sound one 0.

    Returns
    -------
    (Game, Reduction, Relation, Abstraction, Spec)
    """
    from scipy.stats import chi2

    game = Game(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[0.01]],
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]), name="counterexample")
    reduction = reduce_game(game, np.eye(1), R_r=np.array([[1.0]]))
    eta = 0.1
    eps = (math.sqrt(chi2.ppf(0.7, 1)) * abs(0.01 - 1.0) + eta / 2) * (1 + 1e-9)
    relation = Relation(M=np.eye(1), K=np.zeros((1, 1)), L=None, epsilon=eps, delta=0.3, R_tilde=np.eye(1),
                        source="counterexample")
    abstraction = Abstraction(reduction.game_r, UniformGrid(Box([-6.0], [6.0]), [eta]), np.zeros((1, 1)),
                              np.zeros((1, 1)))
    spec = Spec.from_config(dict(name="reach_band", problem="satisfaction", horizon=horizon, states=["q0", "q1"],
                                 initial="q0", accepting=["q1"], labels={"goal": "[0.2, 5]", "other": "else"},
                                 transitions={"q0": {"goal": "q1", "other": "q0"}, "q1": "q1"}))
    return game, reduction, relation, abstraction, spec


#: The paper's systems and the experiment that configures each (with Algorithm 1's ε range).
PAPER_CASES = {"quadrotor": "quadrotor_psi1", "running_example": "running_example_psi",
               "comparison": "compare_haesaert"}


def paper_case(name: str) -> dict[str, Any]:
    """Game, reduction and abstraction arrays of one of the paper's systems.

    ``name`` is ``"quadrotor"`` (ψ1 region), ``"running_example"`` or ``"comparison"``;
    everything comes from the experiment configs (``conf/``).  Returns a dict with
    ``game``, ``reduction``, ``eta``, ``u_prime_points``, ``w_hat_points``,
    ``x_hat_points``, ``M_tilde``, ``eps_tilde``, ``delta``, ``eps_range``, ``u_prime``
    ``paper_epsilon`` and ``relation`` (the published relation as the run builds it, with the
    experiment's Û′ and δ; not verified).
    """
    if name not in PAPER_CASES:
        raise ConfigError(f"unknown paper case {name!r}", fix=f"use one of {sorted(PAPER_CASES)}")
    cfg = paper_config(PAPER_CASES[name])
    rel = cfg["relation"]
    game = game_from_config(cfg["model"])
    red = reduction_from_config(game, cfg["reduction"])
    u_prime = box_from_config(cfg["abstraction"]["u_prime"], "abstraction.u_prime")
    ab = abstraction_from_config(red.game_r, cfg["abstraction"], u_prime)
    published = replace(relation_from_config(rel, game, red.game_r.m), u_prime=u_prime)
    return dict(game=game, reduction=red, eta=ab.grid.eta.tolist(), u_prime_points=ab.u_hat,
                w_hat_points=ab.w_hat, x_hat_points=ab.centers, M_tilde=rel["M_tilde"],
                eps_tilde=rel["eps_tilde"], delta=rel["delta"], eps_range=list(rel["eps_range"]),
                u_prime=u_prime, paper_epsilon=rel["epsilon"], relation=published)


@lru_cache(maxsize=None)
def _composed(experiment: str) -> dict[str, Any]:
    from repro.framework.config import compose_experiment
    return compose_experiment(experiment)


def paper_config(experiment: str) -> dict[str, Any]:
    """The validated config of ``experiment=<experiment>`` (composed once per process; a fresh copy)."""
    return deepcopy(_composed(experiment))


# ---------------------------------------------------------------------------- tiny systems
# Small grids on which the tests compare every fast path with plain-loop references.
def quadrotor_game() -> Game:
    """The quadrotor of Section 6.2, as ``conf/model/quadrotor.yaml`` configures it."""
    return game_from_config(paper_config("quadrotor_psi1")["model"])


def tiny_quadrotor(eta: float = 0.04) -> Abstraction:
    """A coarse quadrotor abstraction (shift axes on both coordinates)."""
    grid = UniformGrid(Box([-0.2, -0.12], [0.2, 0.12]), [eta, eta])
    return Abstraction(quadrotor_game(), grid, input_points(Box([-0.12], [0.12]), 0.08, "u"),
                       input_points(Box([-0.6], [0.6]), 0.4, "w"))


def random_game(seed: int, s: int, m: int = 1, nonlinear: bool = False) -> Game:
    """A random game with a dense A (no shift structure) and diagonal noise."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(s, s)) * 0.4
    return Game(A=A, B=rng.normal(size=(s, m)) * 0.5, C=np.eye(1, s), D=rng.normal(size=(s, 1)) * 0.3,
                E=rng.normal(size=s) * 0.3 if nonlinear else np.zeros(s),
                F=rng.normal(size=s) * 0.5 if nonlinear else np.zeros(s),
                R=np.diag(rng.uniform(0.15, 0.4, size=s)), U=Box(-np.ones(m), np.ones(m)),
                W=Box([-0.5], [0.5]), nonlinearity="sin" if nonlinear else "zero", name=f"random{s}")


def random_abstraction(seed: int, s: int, nonlinear: bool = False) -> Abstraction:
    """A random game on a small grid of [-1, 1]^s."""
    game = random_game(seed, s, nonlinear=nonlinear)
    etas = {1: [0.2], 2: [0.25, 0.4], 3: [0.5, 0.4, 1.0]}[s]
    grid = UniformGrid(Box(-np.ones(s), np.ones(s)), etas)
    return Abstraction(game, grid, input_points(Box([-1], [1]), 0.5, "u"),
                       input_points(Box([-0.5], [0.5]), 0.5, "w"))


def reach_avoid_spec(horizon: int = 6, problem: str = "satisfaction") -> Spec:
    """Reach [-0.05, 0.05] avoiding |y| > 0.15 (satisfaction), or its violation reading."""
    return reach_spec(0.05, 0.15, horizon) if problem == "satisfaction" else stay_spec(0.15, horizon)


def sequence_spec(horizon: int = 5) -> Spec:
    """A ψ3-like DFA: two visits to [-0.1, 0.1] in a row, never |y| > 0.2 (several live states)."""
    return twice_spec(0.1, 0.2, horizon)


# ---------------------------------------------------------------------------- partial bands (issue 12)
# Grids with many cells per noise σ: the successor mass of a row covers a few cells of a
# long axis, so the factorised operator keeps bands narrower than the axis (and truncates).
def partial_band_1d() -> Abstraction:
    """1-D sin game, 200 cells of 0.01 and σ = 0.004: a row spans ~10 of 200 cells."""
    g = Game(A=[[0.8]], B=[[0.5]], C=[[1.0]], D=[[0.3]], E=[[0.3]], F=[[0.7]], R=[[0.004]],
             U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]), nonlinearity="sin", name="partial1d")
    return Abstraction(g, UniformGrid(Box([-1.0], [1.0]), [0.01]),
                       input_points(Box([-1.0], [1.0]), 0.5, "u"), input_points(Box([-0.5], [0.5]), 0.5, "w"))


def partial_band_2d(seed: int = 3, nonlinear: bool = False) -> Abstraction:
    """Dense random A on 40 × 30 cells with σ ≈ 0.3 η per axis."""
    rng = np.random.default_rng(seed)
    g = Game(A=rng.normal(size=(2, 2)) * 0.4, B=rng.normal(size=(2, 1)) * 0.5, C=np.eye(1, 2),
             D=rng.normal(size=(2, 1)) * 0.3, E=rng.normal(size=2) * 0.3 if nonlinear else np.zeros(2),
             F=rng.normal(size=2) * 0.5 if nonlinear else np.zeros(2), R=np.diag([0.015, 0.02]),
             U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]), nonlinearity="sin" if nonlinear else "zero",
             name="partial2d")
    return Abstraction(g, UniformGrid(Box([-1.0, -1.0], [1.0, 1.0]), [0.05, 2 / 30]),
                       input_points(Box([-1.0], [1.0]), 1.0, "u"), input_points(Box([-0.5], [0.5]), 0.5, "w"))


def partial_band_shift() -> Abstraction:
    """The quadrotor's dynamics (both axes shift axes) with R = 0.004 I on 30 × 30 cells of 0.02."""
    q = quadrotor_game()
    g = Game(A=q.A, B=q.B, C=q.C, D=q.D, E=q.E, F=q.F, R=np.eye(2) * 0.004, U=q.U, W=q.W,
             name="partial_shift")
    return Abstraction(g, UniformGrid(Box([-0.3, -0.3], [0.3, 0.3]), [0.02, 0.02]),
                       input_points(Box([-0.12], [0.12]), 0.12, "u"), input_points(Box([-0.6], [0.6]), 0.6, "w"))


def stay_spec(bound: float, horizon: int) -> Spec:
    """Worst-case violation of "stay in [-bound, bound]" (ψ1 in miniature)."""
    return Spec.from_config(dict(
        name="stay", problem="violation", horizon=horizon, states=["q0", "q1"], initial="q0",
        accepting=["q1"], labels={"p1": f"[-{bound}, {bound}]", "p2": "else"}, sink_letter="p2",
        transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"}))


def reach_spec(target: float, safe: float, horizon: int) -> Spec:
    """Robust satisfaction of "reach [-target, target] within [-safe, safe]" (ψ2 in miniature)."""
    return Spec.from_config(dict(
        name="reach", problem="satisfaction", horizon=horizon, states=["q0", "q1", "q2"],
        initial="q0", accepting=["q1"],
        labels={"p1": [f"[-{safe}, -{target})", f"({target}, {safe}]"], "p2": f"[-{target}, {target}]",
                "p3": "else"},
        sink_letter="p3", transitions={"q0": {"p1": "q0", "p2": "q1", "p3": "q2"}, "q1": "q1", "q2": "q2"}))


def twice_spec(inner: float, outer: float, horizon: int) -> Spec:
    """:func:`sequence_spec` with its labels at ±inner and ±outer."""
    return Spec.from_config(dict(
        name="twice", problem="satisfaction", horizon=horizon, states=["a", "b", "acc", "trap"],
        initial="a", accepting=["acc"],
        labels={"in": f"[-{inner}, {inner}]", "mid": [f"[-{outer}, -{inner})", f"({inner}, {outer}]"],
                "out": "else"},
        sink_letter="out",
        transitions={"a": {"in": "b", "mid": "a", "out": "trap"}, "b": {"in": "acc", "mid": "a", "out": "trap"},
                     "acc": "acc", "trap": "trap"}))
