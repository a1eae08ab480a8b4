"""Registry of the path-planning algorithms, resolved lazily so a missing module (or one with a
heavy import) never breaks ``import planner``.

Every entry is ``"module:function"`` with the common signature of ``planner.algorithms.base``.
"""
from __future__ import annotations

import importlib

from planner.errors import PlanError

ALGORITHMS: dict[str, str] = {
    "gspsode": "planner.algorithms.gspsode:run",
    "spso": "planner.algorithms.spso:run",
    "de": "planner.algorithms.de:run",
    "pso": "planner.algorithms.pso:run",
    "ga": "planner.algorithms.ga:run",
    "aco": "planner.algorithms.aco:run",
    "grid": "planner.algorithms.grid:run",
}


def get_algorithm(name: str):
    """The ``run`` function of algorithm ``name`` (case-insensitive); PlanError if unknown."""
    key = str(name).lower()
    if key not in ALGORITHMS:
        raise PlanError(f"unknown algorithm {name!r} (choose from {', '.join(ALGORITHMS)})")
    module, func = ALGORITHMS[key].split(":")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name == module:
            raise PlanError(f"algorithm {key!r} is not available in this build ({module} missing)") from exc
        raise
    return getattr(mod, func)


__all__ = ["ALGORITHMS", "get_algorithm"]
