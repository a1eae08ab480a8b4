"""Run one planning job: normalised request + map -> the ``path.json`` document.

``plan_route`` drives the route in the job's driver thread and hands the legs to ``leg_map``:
here the backend, so the legs of one plan run at the same time on different worker processes
(or Ray workers), reporting progress per iteration (local) or per leg (Ray). The problem is
built once; the grid reference paths are searched once (the seeds of the legs), and the
result carries them with the lower bound and the clearance (``/plans/{id}/reference`` serves
what was stored)."""
from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from planner.lower_bound import cached_reference_paths
from planner.result import json_safe
from service.workers import JobCancelled, JobTimeout


def build_problem(spec: dict, m):
    from planner import CostWeights, RouteProblem

    return RouteProblem(m, np.asarray(spec["fixed_points"], float), n_waypoints=int(spec["waypoints"]),
                        weights=CostWeights(**spec["weights"]), safety_distance=float(spec["safety_distance"]),
                        uav_radius=float(spec["uav_radius"]), name=spec.get("scene") or spec["map_id"],
                        scene=spec.get("scene"), required_clearance=spec.get("required_clearance"))


def run_plan(plan_id: str, spec: dict, map_path: Path, backend, *, progress, should_stop, deadline: float,
             map_obj=None) -> dict:
    from mapping import Map
    from planner import plan_route

    m = map_obj if map_obj is not None else Map.load(map_path)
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
        # the reference paths are searched once, for the seeds, and the lower bound and
        # /plans/{id}/reference read the same ones (planner.lower_bound's cache)
        result = plan_route(problem, algorithm=spec["algorithm"], population=int(spec["population"]),
                            iterations=int(spec["iterations"]), seed=int(spec["seed"]),
                            progress=lambda f, c: progress(0.99 * f, c), should_stop=should_stop,
                            leg_map=leg_map, lower_bound=True)
        if should_stop() or result.stopped:
            raise JobTimeout("time limit exceeded") if time.time() > deadline else JobCancelled("cancelled")
    finally:
        backend.listen(plan_id, None)
    refs = cached_reference_paths(problem.map, problem.fixed_points, problem.safety_distance, problem.uav_radius)
    doc = result.to_json()
    doc["map"] = spec["map_id"]
    doc["min_clearance"] = result.breakdown.get("min_clearance")
    doc["reference"] = [r.as_dict() for r in refs]
    return json_safe(doc)


