"""``grid``: the leg's grid reference path (``planner.reference``) as the plan, not optimised.

It runs on the seeds ``plan_route`` hands every algorithm when ``init="seeded"`` (the first
seed is the reference path resampled to N waypoints, ``planner.seeding``): one evaluation,
a deterministic answer, and the yardstick the optimisers must not lose to. Its one scoring is
a seed's (``seed_evaluations`` = 1, ``evaluations`` = 0: no optimisation budget used). A leg without a
reference path (no way at either clearance) gets the straight chord.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from planner.algorithms.base import AlgorithmParams, AlgorithmResult, Callback, Tracker
from planner.problem import LegProblem


def run(problem: LegProblem, population: int, iterations: int, rng: np.random.Generator,  # noqa: ARG001 (the algorithms' run signature)
        params: Mapping[str, Any] | AlgorithmParams | None = None, callback: Callback | None = None, seeds: np.ndarray | None = None,  # noqa: ARG001
        stall: int | None = None) -> AlgorithmResult:  # noqa: ARG001
    """The first seed (the reference path), or the chord without seeds."""
    w = problem.straight_line()[None] if seeds is None or not len(seeds) else np.asarray(seeds[:1], dtype=np.float64)
    tr = Tracker(problem, 1, 1, callback, "grid", seeds=w)
    tr.end_iteration()
    return tr.result(source="reference path" if seeds is not None and len(seeds) else "straight chord")
