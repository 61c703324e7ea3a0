"""repro: automata-based controller synthesis for stochastic games, reproduced.

From Python, in three lines::

    import repro
    solution = repro.Problem.from_experiment("quadrotor_psi3").solve()
    solution.guarantee_at([-0.48, 0.45])          # the certified P_f, as results.json reports it

See :class:`Problem`, :class:`Solution`, :func:`run` and the README.
"""

from ._version import __version__

from .abstraction import Abstraction
from .automata import Spec
from .errors import ReproError
from .models import Game
from .problem import Problem, RunResult, Solution, run
from .relation import Relation, find_relation, verify_relation
from .validation import MonteCarloResult

__all__ = ["__version__", "Abstraction", "Game", "MonteCarloResult", "Problem", "ReproError", "Relation", "RunResult",
           "Solution", "Spec", "find_relation", "run", "verify_relation"]
