"""Canonical cases with known answers, shared by the tests, the benchmarks and the doctests.

As cvxpy's ``solver_test_helpers`` does for solvers, every operator, backend and checker
of ``repro`` is run against the same small set of systems: the paper's three systems as
configured in ``conf/`` (:func:`paper_case`), and tiny grids with brute-force answers.
"""

from __future__ import annotations

from typing import Any

from .abstraction import abstraction_from_config
from .errors import ConfigError
from .models import Box, Game
from .reduction import reduction_from_config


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
