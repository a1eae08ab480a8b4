"""``ReferenceCache``: one route problem's reference paths, per clearance, computed on first use.

The plan asks for the reference paths twice (as seeds, at the clearance the plan keeps, and
for the reported bound, at the safety distance; often the same) and a benchmark plans the same
problem many times. The cache belongs to whoever plans: ``plan_route`` makes one per call
unless its caller hands it one to share between calls on the same problem.
"""
from __future__ import annotations

from planner.errors import PlanError
from planner.problem import RouteProblem
from planner.reference.paths import problem_reference_paths
from planner.reference.result import LegReference


class ReferenceCache:
    """The reference paths of ``problem``, keyed by the clearance they keep."""

    def __init__(self, problem: RouteProblem) -> None:
        if not isinstance(problem, RouteProblem):
            raise PlanError(f"a reference cache is a RouteProblem's, got {type(problem).__name__}")
        self.problem = problem
        self._paths: dict[float, list[LegReference]] = {}

    def at(self, clearance: float) -> list[LegReference]:
        """Every leg's reference path at ``clearance`` (the UAV radius as fallback, see
        ``planner.reference.paths``)."""
        key = float(clearance)
        if key not in self._paths:
            self._paths[key] = problem_reference_paths(self.problem, key)
        return self._paths[key]

    def lengths(self, clearance: float) -> list[float | None]:
        """Each leg's reference length at ``clearance`` (None: no path)."""
        return [r.length for r in self.at(clearance)]
