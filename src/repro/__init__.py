"""repro: automata-based controller synthesis for stochastic games, reproduced.

From Python, in three lines::

    import repro
    solution = repro.Problem.from_experiment("quadrotor_psi3").solve()
    solution.guarantee_at([-0.48, 0.45])          # the certified P_f, as results.json reports it

See :class:`Problem`, :class:`Solution`, :func:`run` and the README.
"""

import importlib as _importlib
import importlib.abc as _importlib_abc
import importlib.util as _importlib_util
import sys as _sys
import types as _types
import warnings as _warnings

from repro._version import __version__
from repro.base import numba_cache as _numba_cache

_numba_cache.install(__path__[0])   # before any kernel is defined: a change in any module recompiles the cached kernels

from repro.api import Problem, RunResult, Solution, run
from repro.core.abstraction import Abstraction
from repro.core.models import Game
from repro.core.validation import MonteCarloResult
from repro.errors import ReproError
from repro.framework.build import game_from_config, spec_from_config
from repro.relation import Relation, find_relation, verify_relation
from repro.spec.automata import Spec

__all__ = ["__version__", "Abstraction", "Game", "MonteCarloResult", "Problem", "ReproError", "Relation", "RunResult",
           "Solution", "Spec", "find_relation", "game_from_config", "run", "spec_from_config", "verify_relation"]


# ---------------------------------------------------------------------------------------------
# The old module paths (``repro.abstraction``, ``repro.synthesis``, …), for one release.  Before the
# layers became packages every module sat at the top level; importing one by its old name gives a
# stand-in that forwards every attribute to the module's new home and warns (FutureWarning), as
# renamed config keys do.  Nothing is copied: ``repro.abstraction.Abstraction is
# repro.core.abstraction.Abstraction``.
MOVED_MODULES: dict[str, str] = {
    "abstraction": "repro.core.abstraction",
    "adversaries": "repro.core.adversaries",
    "automata": "repro.spec.automata",
    "benchmark_suite": "repro.tasks.runner",
    "benchmarks_report": "repro.report.benchmarks",
    "cache": "repro.framework.cache",
    "check_tasks": "repro.tasks.check_tasks",
    "comparisons": "repro.tasks.comparisons",
    "config": "repro.framework.config",
    "configguard": "repro.framework.configguard",
    "controller": "repro.core.controller",
    "controller_runtime": "repro.export.runtime",
    "dfa_ops": "repro.spec.dfa_ops",
    "environment": "repro.base.environment",
    "executors": "repro.core.executors",
    "experiment": "repro.tasks.experiment",
    "game_check": "repro.crosscheck.game_check",
    "interrupts": "repro.framework.interrupts",
    "io": "repro.framework.io",
    "locks": "repro.framework.locks",
    "ltlf": "repro.spec.ltlf",
    "models": "repro.core.models",
    "problem": "repro.api",
    "product": "repro.crosscheck.product",
    "progress": "repro.base.progress",
    "provenance": "repro.framework.provenance",
    "reduction": "repro.core.reduction",
    "report_html": "repro.report.html",
    "resources": "repro.core.resources",
    "runner": "repro.tasks.runner",
    "schemas": "repro.base.schemas",
    "setup": "repro.framework.stages",
    "specs": "repro.framework.build",
    "storm_check": "repro.crosscheck.storm_check",
    "synthesis": "repro.core.synthesis",
    "testing": "repro.framework.testing",
    "tracking": "repro.framework.tracking",
    "unbounded": "repro.tasks.unbounded",
    "validation": "repro.core.validation",
}


#: The config parsers that left the mathematics for the build step (:mod:`repro.framework.build`), for one
#: release under their old names (``repro.abstraction.abstraction_from_config`` …; ``Game.from_config``).
MOVED_NAMES: dict[str, str] = {name: "repro.framework.build" for name in (
    "abstraction_from_config", "abstraction_inputs", "reduction_from_config", "relation_from_config",
    "input_restriction", "initial_points")}


class _MovedModule(_types.ModuleType):
    """Stand-in for a module under its old top-level name: every attribute is read from the new module."""

    def __init__(self, name: str, target: str) -> None:
        super().__init__(name, f"Moved to {target}.")
        self.__dict__["_target"] = target

    def __getattr__(self, attr: str):
        module = _importlib.import_module(self.__dict__["_target"])
        if not hasattr(module, attr) and attr in MOVED_NAMES:
            return getattr(_importlib.import_module(MOVED_NAMES[attr]), attr)
        return getattr(module, attr)

    def __dir__(self) -> list[str]:
        return dir(_importlib.import_module(self.__dict__["_target"]))


class _MovedModuleFinder(_importlib_abc.MetaPathFinder, _importlib_abc.Loader):
    """Finds ``repro.<old name>`` for each key of :data:`MOVED_MODULES` (and nothing else)."""

    def find_spec(self, fullname: str, path=None, target=None):
        if fullname.startswith("repro.") and fullname[6:] in MOVED_MODULES:
            return _importlib_util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        new = MOVED_MODULES[spec.name[6:]]
        _warnings.warn(f"{spec.name} moved to {new}; import it from there (the old path goes in the next "
                       f"release)", FutureWarning, stacklevel=2)
        _importlib.import_module(new)
        return _MovedModule(spec.name, new)

    def exec_module(self, module) -> None:
        return None


if not any(isinstance(f, _MovedModuleFinder) for f in _sys.meta_path):
    _sys.meta_path.append(_MovedModuleFinder())


def _moved_classmethod(new, old: str):
    """``Game.from_config`` and ``Box.from_config`` for one release: the parser of the build step, with a warning."""
    def shim(cls, *args, **kwargs):
        _warnings.warn(f"{old} moved to repro.framework.build.{new.__name__} (repro.{new.__name__} for a model); "
                       "the old name goes in the next release", FutureWarning, stacklevel=2)
        return new(*args, **kwargs)
    shim.__doc__ = f"Deprecated: :func:`repro.framework.build.{new.__name__}`."
    return classmethod(shim)


def _install_moved_classmethods() -> None:
    from repro.core.models import Box
    from repro.framework.build import box_from_config

    Game.from_config = _moved_classmethod(game_from_config, "Game.from_config")
    Box.from_config = _moved_classmethod(box_from_config, "Box.from_config")


_install_moved_classmethods()
