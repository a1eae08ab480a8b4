"""UAV inspection path planning on corridor maps: the paper's cost (Eqs. 1-7), GSPSODE and the
baselines (SPSO, DE, PSO, GA, ACO), a grid lower bound, and the path file.

The package's names are imported lazily (PEP 562), so that importing a light submodule
(``planner.errors``, ``planner.result``, ``planner.safety``: what ``corridor replay``,
``corridor mission export`` and the flight report need) does not load the cost kernels and
numba (about a second of every such command's start).
"""
import importlib
from typing import TYPE_CHECKING, Any

from planner.errors import PlanError

if TYPE_CHECKING:  # what mypy sees of the lazy names below
    from planner.algorithms import ALGORITHMS, get_algorithm
    from planner.problem import LegProblem, RouteProblem
    from planner.result import PlanResult
    from planner.route import plan_route
    from planner.weights import CostWeights

__all__ = ["PlanError", "CostWeights", "LegProblem", "RouteProblem", "ALGORITHMS", "get_algorithm",
           "plan_route", "PlanResult"]

#: lazy name -> the module that defines it
_LAZY = {"ALGORITHMS": "planner.algorithms", "get_algorithm": "planner.algorithms",
         "CostWeights": "planner.weights", "LegProblem": "planner.problem", "RouteProblem": "planner.problem",
         "plan_route": "planner.route", "PlanResult": "planner.result"}


def __getattr__(name: str) -> Any:  # PEP 562: the lazy attributes' types differ by name
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'planner' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
