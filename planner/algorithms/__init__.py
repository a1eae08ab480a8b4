"""Registry of the path-planning algorithms, resolved lazily so a missing module (or one with a
heavy import) never breaks ``import planner``.

Every entry names the algorithm's ``run`` (``"module:attribute"``, the common signature of
``planner.algorithms.base``) and its limits: the registry is the one place the CLI, the
planner and the service read them from.
"""
from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

from planner.errors import PlanError

if TYPE_CHECKING:  # the registry stays import-light: base is loaded with the first algorithm
    from planner.algorithms.base import Run

#: the smallest population an optimiser accepts: DE rand/1 needs 4 distinct vectors, and the
#: PSOs and GA are held to the same floor so every algorithm runs on the same budgets
DEFAULT_MIN_POPULATION = 4


@dataclass(frozen=True)
class AlgorithmEntry:
    """Where an algorithm's ``run`` lives and the smallest population it runs with."""

    target: str  # "module:attribute"
    min_population: int = DEFAULT_MIN_POPULATION


ALGORITHMS: dict[str, AlgorithmEntry] = {
    # the DE player gets P - P//2 members, >= 4 only from P = 8 up
    "gspsode": AlgorithmEntry("planner.algorithms.gspsode:run", min_population=8),
    "spso": AlgorithmEntry("planner.algorithms.spso:run"),
    "de": AlgorithmEntry("planner.algorithms.de:run"),
    "pso": AlgorithmEntry("planner.algorithms.pso:run"),
    "ga": AlgorithmEntry("planner.algorithms.ga:run"),
    "aco": AlgorithmEntry("planner.algorithms.aco:run"),
    # the reference path itself: it ignores the population
    "grid": AlgorithmEntry("planner.algorithms.grid:run", min_population=1),
}


def _entry(name: str) -> tuple[str, AlgorithmEntry]:
    key = str(name).lower()
    if key not in ALGORITHMS:
        raise PlanError(f"unknown algorithm {name!r} (choose from {', '.join(ALGORITHMS)})")
    return key, ALGORITHMS[key]


def _missing(key: str, module: str) -> PlanError:
    return PlanError(f"algorithm {key!r} is not available in this build ({module} missing)")


def get_algorithm(name: str) -> Run:
    """The ``run`` of algorithm ``name`` (case-insensitive); PlanError if unknown."""
    key, entry = _entry(name)
    module, attr = entry.target.split(":")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name == module:
            raise _missing(key, module) from exc
        raise
    return cast("Run", getattr(mod, attr))  # the registry's targets are runs (the common signature)


def check_available(name: str) -> str:
    """Algorithm ``name``'s registry key if this build has its module; PlanError as
    ``get_algorithm`` raises it otherwise. The module is found, not imported: ``POST /plans``
    checks a request in the API process, which leaves the implementations (numba) to the workers."""
    key, entry = _entry(name)
    module = entry.target.split(":")[0]
    if importlib.util.find_spec(module) is None:
        raise _missing(key, module)
    return key


def min_population(name: str) -> int:
    """The smallest population algorithm ``name`` (case-insensitive) runs with; PlanError if unknown."""
    return _entry(name)[1].min_population


__all__ = ["ALGORITHMS", "AlgorithmEntry", "DEFAULT_MIN_POPULATION", "check_available", "get_algorithm",
           "min_population"]
