"""A planning job's thread in the API process (``service.jobs`` runs one per plan): it submits the
plan's three steps (``service.plan_runner``: prepare, the legs, the join) to the backend, passes
the prepared plan on between them, and reports progress as the legs report theirs.

It computes nothing and never imports the planner: the steps are named (``Step``) and imported
where they run, in the workers, and what crosses back is light to unpickle here (the prepared
plan as bytes, the legs' ``AlgorithmResult``, the result document). So the API process starts
without numba and scipy (~1.4 CPU-s of a server's start) and keeps its GIL for requests."""
from __future__ import annotations

import importlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from planner.leg_results import collect_legs
from service.schemas import PlanSpec
from service.workers import JobCancelled, JobTimeout, LocalBackend, MapSource, RayBackend


@dataclass(frozen=True)
class Step:
    """A plan step as the backend runs it, ``"module:function"``: pickled as its name, and the
    module imported on the worker that calls it (the worker's warm-up imports it already:
    ``service.workers.WARM_MODULES``)."""

    target: str

    @property
    def __name__(self) -> str:  # the function's: what the backends' messages name a task by ("task prepare_plan")
        return self.target.split(":")[1]

    def __call__(self, *args: Any) -> Any:
        module, name = self.target.split(":")
        return getattr(importlib.import_module(module), name)(*args)


PREPARE = Step("service.plan_runner:prepare_plan")
SOLVE_LEG = Step("service.plan_runner:solve_stashed_leg")
FINISH = Step("service.plan_runner:finish_plan")


# ---------------------------------------------------------------------------------------------
# The prepared plan, as bytes between the steps


@dataclass(frozen=True)
class StashedLeg:
    """One leg's task (``planner.route.LegTask``, its region included) pickled in the worker that
    built it. ``iterations``: what the progress of the leg is a fraction of (``workers.run_leg``)."""

    iterations: int
    data: bytes


@dataclass(frozen=True)
class PreparedPlan:
    """What ``prepare_plan`` hands on: the legs' tasks, and the problem with the ``RoutePlan``
    whose legs and map are references (to ``legs`` and to the step's map), so nothing is sent twice."""

    legs: list[StashedLeg]
    plan: bytes


# ---------------------------------------------------------------------------------------------
# The job


def run_plan(plan_id: str, spec: PlanSpec, source: MapSource, backend: LocalBackend | RayBackend, *,
             progress: Callable[[float, float | None], None], should_stop: Callable[[], bool],
             deadline: float) -> dict[str, Any]:
    def stop_exc() -> Exception:
        return JobTimeout("time limit exceeded") if time.time() > deadline else JobCancelled("cancelled")

    prepared: PreparedPlan = backend.call(PREPARE, spec, source, deadline=deadline, should_stop=should_stop)
    n = len(prepared.legs)
    fractions = [0.0] * n
    bests = [float("nan")] * n
    lock = threading.Lock()

    def on_leg(index: int, frac: float, best: float) -> None:  # from the workers, per iteration
        with lock:
            fractions[index], bests[index] = frac, best
            total = sum(fractions) / n
            known = [b for b in bests if math.isfinite(b)]
            cost = sum(known) if known else None  # legs not started yet count 0
        progress(0.99 * total, cost)

    backend.listen(plan_id, on_leg)
    try:
        t0 = time.perf_counter()
        legs = backend.legs(plan_id, SOLVE_LEG, prepared.legs, deadline=deadline, should_stop=should_stop)
        results, stopped = collect_legs(legs, n, lambda f, c: progress(0.99 * f, c), should_stop)
        legs_s = time.perf_counter() - t0
        if should_stop() or stopped:
            raise stop_exc()
    finally:
        backend.listen(plan_id, None)
    doc: dict[str, Any] = backend.call(FINISH, prepared, results, legs_s, source, deadline=deadline,
                                       should_stop=should_stop)
    return doc
