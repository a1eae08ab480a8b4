"""Run one planning job: normalised request + map -> the ``path.json`` document.

``plan_route`` drives the route in the job's driver thread and hands the legs to ``leg_map``:
here the backend, so the legs of one plan run at the same time on different worker processes
(or Ray workers), reporting progress per iteration (local) or per leg (Ray). The problem is
built once, from the stored ``PlanSpec``; the grid reference paths are searched once (the seeds of
the legs and the lower bound read the same ones), and the result (``PlanResult.to_json``) carries
them with the lower bound and the clearance: ``/plans/{id}/reference`` serves what was stored."""
from __future__ import annotations

import math
import threading
import time

import numpy as np

from mapping.interface import CorridorMap
from planner import CostWeights, RouteProblem, plan_route
from planner.result import json_safe
from service.schemas import PlanSpec
from service.workers import JobCancelled, JobTimeout


def build_problem(spec: PlanSpec, m: CorridorMap) -> RouteProblem:
    """The route problem of a stored plan (its leg regions: built once, by the job)."""
    return RouteProblem(m, np.asarray(spec.fixed_points, float), n_waypoints=spec.waypoints,
                        weights=CostWeights(**spec.weights), safety_distance=spec.safety_distance,
                        uav_radius=spec.uav_radius, name=spec.map_id, scene=spec.scene,
                        required_clearance=spec.required_clearance)


def run_plan(plan_id: str, spec: PlanSpec, m: CorridorMap, backend, *, progress, should_stop,
             deadline: float) -> dict:
    problem = build_problem(spec, m)
    n = problem.n_legs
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

    def leg_map(fn, tasks):
        return backend.legs(plan_id, fn, list(tasks), deadline=deadline,
                            should_stop=should_stop)

    try:
        result = plan_route(problem, algorithm=spec.algorithm, population=spec.population,
                            iterations=spec.iterations, seed=spec.seed,
                            progress=lambda f, c: progress(0.99 * f, c), should_stop=should_stop,
                            leg_map=leg_map, lower_bound=True)
        if should_stop() or result.stopped:
            raise JobTimeout("time limit exceeded") if time.time() > deadline else JobCancelled("cancelled")
    finally:
        backend.listen(plan_id, None)
    return json_safe(result.to_json())  # with its lower bound, clearance and reference paths


