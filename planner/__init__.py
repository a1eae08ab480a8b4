"""UAV inspection path planning on corridor maps: the paper's cost (Eqs. 1-7), GSPSODE and the
baselines (SPSO, DE, PSO, GA, ACO), a grid lower bound, and the path file.

``plan_route`` and ``PlanResult`` are imported lazily (they pull in the algorithm registry).
"""
from typing import Any

from planner.algorithms import ALGORITHMS, get_algorithm
from planner.errors import PlanError
from planner.problem import CostWeights, LegProblem, RouteProblem

__all__ = ["PlanError", "CostWeights", "LegProblem", "RouteProblem", "ALGORITHMS", "get_algorithm",
           "plan_route", "PlanResult"]


def __getattr__(name: str) -> Any:  # PEP 562: the lazy attributes' types differ by name
    if name == "plan_route":
        from planner.route import plan_route  # lazy package attribute (PEP 562): `import planner` stays light

        return plan_route
    if name == "PlanResult":
        from planner.result import PlanResult  # lazy package attribute (PEP 562)

        return PlanResult
    raise AttributeError(f"module 'planner' has no attribute {name!r}")
