"""Canonical cases with known answers, shared by the tests, the benchmarks and the doctests.

As cvxpy's ``solver_test_helpers`` does for solvers, every operator, backend and checker
of ``repro`` is run against the same small set of systems: the paper's three systems as
configured in ``conf/`` (:func:`paper_case`), and tiny grids with brute-force answers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .abstraction import Abstraction, UniformGrid, abstraction_from_config
from .automata import Spec
from .errors import ConfigError
from .models import Box, Game
from .reduction import Reduction, reduce_game, reduction_from_config
from .relation import Relation


def counterexample(horizon: int = 30) -> tuple[Game, Reduction, Relation, Abstraction, Spec]:
    """The smallest game on which the paper's (1 − δ) operator is not a bound (README, "Soundness").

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


#: The paper's systems: the experiment that configures each, and Algorithm 1's ε range
#: as the paper states it (Sections 6.2, 4.3 and 6.4).
PAPER_CASES = {"quadrotor": ("quadrotor_psi1", [0.05, 0.4]),
               "running_example": ("running_example_psi", [0.05, 1.0]),
               "comparison": ("compare_haesaert", [0.05, 1.0])}


def paper_case(name: str) -> dict[str, Any]:
    """Game, reduction and abstraction arrays of one of the paper's systems.

    ``name`` is ``"quadrotor"`` (ψ1 region), ``"running_example"`` or ``"comparison"``;
    everything comes from the experiment configs (``conf/``).  Returns a dict with
    ``game``, ``reduction``, ``eta``, ``u_prime_points``, ``w_hat_points``,
    ``x_hat_points``, ``M_tilde``, ``eps_tilde``, ``delta``, ``eps_range``, ``u_prime``
    and ``paper_epsilon``.
    """
    from .config import compose_experiment

    if name not in PAPER_CASES:
        raise ConfigError(f"unknown paper case {name!r}", fix=f"use one of {sorted(PAPER_CASES)}")
    experiment, eps_range = PAPER_CASES[name]
    cfg = compose_experiment(experiment)
    rel = cfg["relation"]
    game = Game.from_config(cfg["model"])
    red = reduction_from_config(game, cfg["reduction"])
    u_prime = Box.from_config(rel["u_prime"], "relation.u_prime")
    ab = abstraction_from_config(red.game_r, cfg["abstraction"], u_prime)
    return dict(game=game, reduction=red, eta=ab.grid.eta.tolist(), u_prime_points=ab.u_hat,
                w_hat_points=ab.w_hat, x_hat_points=ab.centers, M_tilde=rel["M_tilde"],
                eps_tilde=rel["eps_tilde"], delta=rel["delta"], eps_range=eps_range, u_prime=u_prime,
                paper_epsilon=rel["epsilon"])
