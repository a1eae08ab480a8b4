"""``plan_route``: optimise every leg of a route and join them into one ``PlanResult``.

Legs are independent problems (their smoothness term knows the neighbouring legs' chords,
see ``planner.problem``), so they can run anywhere: serially here, or through ``leg_map``, a
callable like ``builtins.map`` (a process pool's or Ray's), applied to the top-level,
picklable ``solve_leg`` over ``LegTask`` objects. Each leg gets its own
``numpy.random.Generator`` from ``SeedSequence(seed).spawn(n_legs)``, so a plan is the same bit
for bit whichever way the legs run.

Progress and stopping: serially, ``progress(fraction, best_cost)`` and ``should_stop()`` are
called after every iteration of every leg (``best_cost`` is the sum of the finished legs'
costs plus the running leg's best). Through ``leg_map`` they run as each leg's result arrives
(the workers cannot call back). A stopped plan has ``stopped=True``; legs that did not run are
straight chords (scored like any path, usually infeasible).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from planner.algorithms import get_algorithm
from planner.algorithms.base import AlgorithmResult, check_run_args
from planner.errors import PlanError
from planner.problem import LegProblem, RouteProblem
from planner.result import PlanResult


@dataclass
class LegTask:
    """Everything a worker needs to optimise one leg (picklable)."""

    leg: LegProblem
    algorithm: str
    population: int
    iterations: int
    seed: np.random.SeedSequence
    params: dict | None = None


def solve_leg(task: LegTask, callback=None) -> AlgorithmResult:
    """Run ``task.algorithm`` on one leg with the leg's own generator."""
    run = get_algorithm(task.algorithm)
    rng = np.random.Generator(np.random.PCG64(task.seed))
    return run(task.leg, task.population, task.iterations, rng, task.params, callback)


def plan_route(problem: RouteProblem, algorithm: str = "gspsode", population: int = 100,
               iterations: int = 100, seed: int = 0, progress: Callable[[float, float], None] | None = None,
               should_stop: Callable[[], bool] | None = None, leg_map=None, params: dict | None = None,
               lower_bound: bool = True) -> PlanResult:
    """Plan the route: one optimisation per leg, joined. ``lower_bound=False`` skips the grid
    reference (``planner.lower_bound``; it is cached per map, but costs seconds the first time)."""
    if not isinstance(problem, RouteProblem):
        raise PlanError(f"problem must be a RouteProblem, got {type(problem).__name__}")
    run = get_algorithm(algorithm)  # unknown names fail before any work
    algorithm = str(algorithm).lower()
    min_pop = getattr(__import__(run.__module__, fromlist=["x"]), "MIN_POPULATION", 4)
    population, iterations = check_run_args(population, iterations, min_pop)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PlanError(f"seed must be an integer >= 0, got {seed!r}")
    if params is not None and not isinstance(params, dict):
        raise PlanError(f"params must be a dict of algorithm parameters, got {type(params).__name__}")
    t0 = time.perf_counter()
    seeds = np.random.SeedSequence(int(seed)).spawn(problem.n_legs)
    tasks = [LegTask(leg, algorithm, population, iterations, s, params) for leg, s in zip(problem.legs, seeds)]
    n = len(tasks)
    results: list[AlgorithmResult | None] = [None] * n
    stopped = False
    if leg_map is None:
        done_cost = 0.0
        for k, task in enumerate(tasks):
            if should_stop is not None and should_stop():
                stopped = True
                break

            def cb(it, best, k=k, base=done_cost):
                if progress is not None:
                    progress((k + it / iterations) / n, base + best)
                return bool(should_stop()) if should_stop is not None else False

            results[k] = r = solve_leg(task, cb)
            done_cost += r.best_cost
            if r.stopped:
                stopped = True
                break
    else:
        done_cost = 0.0
        for k, r in enumerate(leg_map(solve_leg, tasks)):
            results[k] = r
            done_cost += r.best_cost
            if progress is not None:
                progress((k + 1) / n, done_cost)
            if should_stop is not None and should_stop() and k + 1 < n:
                stopped = True
                break
    wall = time.perf_counter() - t0  # the optimisation only (not the lower bound / breakdown)
    leg_w, legs_info = [], []
    for leg, r in zip(problem.legs, results):
        if r is None:
            w = leg.straight_line()
            c = float(leg.evaluate(w[None])[0])
            legs_info.append({"cost": c, "evaluations": 0, "wall_s": 0.0, "ran": False})
        else:
            w = r.best_w
            legs_info.append({"cost": r.best_cost, "evaluations": r.evaluations, "wall_s": r.wall_s,
                              "ran": True, "stopped": r.stopped, "iterations": len(r.curve)})
        legs_info[-1].update({k: v for k, v in leg.breakdown(w).items() if k in ("feasible", "length", "min_clearance")})
        leg_w.append(w)
    path, fixed_index = problem.join(leg_w)
    curve = _sum_curves([r.curve if r is not None else [legs_info[i]["cost"]] for i, r in enumerate(results)])
    lb_legs = _lower_bounds(problem) if lower_bound else None
    lb = None if not lb_legs or any(v is None for v in lb_legs) else float(sum(lb_legs))
    return PlanResult(
        path=path, fixed_index=fixed_index, fixed_points=problem.fixed_points.copy(),
        cost=float(sum(li["cost"] for li in legs_info)), breakdown=problem.breakdown(path), curve=curve,
        evaluations=int(sum(li["evaluations"] for li in legs_info)), wall_s=wall,
        algorithm=algorithm, seed=int(seed), map=problem.name, scene=problem.scene,
        safety_distance=problem.safety_distance, uav_radius=problem.uav_radius, lower_bound=lb,
        leg_lower_bounds=lb_legs, legs=legs_info, stopped=stopped,
        settings={"population": population, "iterations": iterations, "n_waypoints": problem.n_waypoints,
                  "weights": problem.weights.as_dict(), "params": params or {}})


def _sum_curves(curves: list[list[float]]) -> list[float]:
    """Route curve: sum over legs of each leg's best cost after iteration i (a leg that stopped
    early keeps its last value)."""
    m = max(len(c) for c in curves)
    return [float(sum(c[min(i, len(c) - 1)] for c in curves)) for i in range(m)]


def _lower_bounds(problem: RouteProblem):
    try:
        from planner.lower_bound import leg_lower_bounds
    except ImportError:
        return None
    return leg_lower_bounds(problem.map, problem.fixed_points, problem.safety_distance, problem.uav_radius)
