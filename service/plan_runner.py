"""Run one planning job: normalised request + map -> the ``path.json`` document.

``plan_route`` drives the route in the job's driver thread and hands the legs to ``leg_map``:
here the backend, so the legs of one plan run at the same time on different worker processes
(or Ray workers), reporting progress per iteration (local) or per leg (Ray). The grid lower
bound (seconds on a big map) is one more task on the pool, in parallel with the legs, so
nothing heavy runs in the API process."""
from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from planner.result import json_safe
from service.workers import JobCancelled, JobTimeout, lower_bound_task


def build_problem(spec: dict, m):
    from planner import CostWeights, RouteProblem

    return RouteProblem(m, np.asarray(spec["fixed_points"], float), n_waypoints=int(spec["waypoints"]),
                        weights=CostWeights(**spec["weights"]), safety_distance=float(spec["safety_distance"]),
                        uav_radius=float(spec["uav_radius"]), name=spec.get("scene") or spec["map_id"],
                        scene=spec.get("scene"))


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
    lb_future: dict = {}

    def lb() -> None:
        try:
            lb_future["value"] = backend.call(lower_bound_task, str(map_path), problem.fixed_points,
                                              problem.safety_distance, problem.uav_radius,
                                              deadline=deadline, should_stop=should_stop)
        except Exception as exc:  # the bound is a reference figure: a plan does not fail for it
            lb_future["error"] = f"{type(exc).__name__}: {exc}"

    lb_thread = threading.Thread(target=lb, name=f"lower-bound-{plan_id}", daemon=True)
    lb_thread.start()

    def leg_map(fn, tasks):
        return backend.legs(plan_id, fn, list(tasks), deadline=deadline,
                            should_stop=should_stop)

    try:
        result = plan_route(problem, algorithm=spec["algorithm"], population=int(spec["population"]),
                            iterations=int(spec["iterations"]), seed=int(spec["seed"]),
                            progress=lambda f, c: progress(0.99 * f, c), should_stop=should_stop,
                            leg_map=leg_map, lower_bound=False)
        if should_stop() or result.stopped:
            raise JobTimeout("time limit exceeded") if time.time() > deadline else JobCancelled("cancelled")
        lb_thread.join(max(deadline - time.time(), 0.0))
    finally:
        backend.listen(plan_id, None)
    doc = result.to_json()
    legs_lb = lb_future.get("value")
    doc["leg_lower_bounds"] = legs_lb
    doc["lower_bound"] = None if not legs_lb or any(v is None for v in legs_lb) else float(sum(legs_lb))
    if "error" in lb_future:
        doc["lower_bound_error"] = lb_future["error"]
    doc["map"] = spec["map_id"]
    doc["min_clearance"] = (doc.get("breakdown") or {}).get("min_clearance")
    return json_safe(doc)


