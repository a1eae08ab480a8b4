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

Initialisation (``init``): ``"seeded"`` (the default, what ``corridor plan`` and the service
run) computes every leg's grid reference path (``planner.reference``) and gives it, with
the straight chord where that keeps the UAV radius, to the algorithm as seeds
(``planner.seeding``): they are scored first and join the initial population, so no leg can
end worse than its seeds. After the legs, each leg's seeds are tried in place of its result
in the joined path and kept where they lower the joined cost, so the plan never costs more
than the grid path. ``"random"`` is the paper's protocol (random initial populations, Table
3; ``corridor bench``). ``algorithm="grid"`` returns the reference path itself.

Cost: ``PlanResult.cost`` is F of the joined path (``RouteProblem.breakdown``: dense
sampling, the turn at each inspection point counted once); ``cost_legs`` is the sum of the
legs' objectives, which count that turn on both legs against the neighbouring chords (the
quantity the optimisers minimise and ``curve`` follows).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.algorithms import get_algorithm, min_population
from planner.algorithms.base import AlgorithmResult, Callback, check_run_args
from planner.errors import PlanError
from planner.leg_results import collect_legs
from planner.problem import LegProblem, RouteProblem
from planner.reference import LegReference, ReferenceCache
from planner.refine import refine_leg
from planner.result import PlanResult
from planner.safety import low_clearance_places
from planner.seeding import leg_seeds


@dataclass
class LegTask:
    """Everything a worker needs to optimise one leg (picklable)."""

    leg: LegProblem
    algorithm: str
    population: int
    iterations: int
    seed: np.random.SeedSequence
    params: dict[str, Any] | None = None
    seeds: np.ndarray | None = None  # (K, N, 3) Cartesian seed paths (init="seeded")
    stall: int | None = None  # end the leg after this many iterations without improvement
    refine: bool = False  # polish the algorithm's best path on the smooth cost (planner.refine)


#: runs ``solve_leg`` over the legs' tasks somewhere else (``Executor.map``, the service's pool),
#: yielding the results in leg order
LegMap = Callable[[Callable[[LegTask], AlgorithmResult], list[LegTask]], Iterable[AlgorithmResult]]

INITS = ("seeded", "random")
#: ``stall="auto"`` (``corridor plan``'s default) ends a seeded leg after this many iterations
#: without improvement: the seeds are already good (on the benchmark scenes they are the
#: optimum) and the rest of the budget would be spent confirming it
SEEDED_STALL = 20


def solve_leg(task: LegTask, callback: Callback | None = None) -> AlgorithmResult:
    """Run ``task.algorithm`` on one leg with the leg's own generator."""
    run = get_algorithm(task.algorithm)
    rng = np.random.Generator(np.random.PCG64(task.seed))
    res = run(task.leg, task.population, task.iterations, rng, task.params, callback, seeds=task.seeds,
              stall=task.stall)
    return refined(task.leg, res) if task.refine and not res.stopped else res


def refined(leg: LegProblem, res: AlgorithmResult) -> AlgorithmResult:
    """``res`` with its best path polished by ``planner.refine.refine_leg`` where that lowers the
    leg's cost (the refined cost appended to the curve); ``extra["refine"]`` says what it did."""
    t0 = time.perf_counter()
    r = refine_leg(leg, res.best_w)
    res.extra["refine"] = {"start_cost": r.start_cost, "cost": r.cost, "improved": r.improved,
                           "smooth_evaluations": r.evaluations, "wall_s": time.perf_counter() - t0}
    res.wall_s += time.perf_counter() - t0
    if r.improved:
        res.best_w, res.best_cost = r.w, r.cost
        res.curve = list(res.curve) + [r.cost]
    return res


def route_seeds(problem: RouteProblem, references: ReferenceCache) -> list[np.ndarray]:
    """Per leg, (K, N, 3) seed paths: the grid reference path resampled, the chord if clear. The
    reference keeps the larger of l and the required clearance (a plan for flight), so the seeds
    already keep what the plan must keep wherever the corridor has room."""
    refs = references.at(max(problem.safety_distance, problem.required_clearance or 0.0))
    return [leg_seeds(leg, ref.path if ref.length is not None else None) for leg, ref in zip(problem.legs, refs, strict=True)]


@dataclass
class RoutePlan:
    """A route ready to run (``prepare_route``): the legs' tasks (each carrying its leg region and
    its seeds) and what ``finish_route`` needs to join the legs' results. Picklable, so the
    preparation, the legs and the join can run in different processes (the service's worker
    pool: ``service.plan_runner``)."""

    tasks: list[LegTask]
    seed_paths: list[np.ndarray | None]
    references: list[LegReference] | None  # the lower bound's reference paths (LegReference; None: not asked)
    algorithm: str
    population: int
    iterations: int
    seed: int
    params: dict[str, Any] | None
    init: str
    stall: int | None
    refine: bool
    prepare_s: float  # wall time of the seeds' search (part of the plan's ``wall_s``)


def plan_route(problem: RouteProblem, algorithm: str = "gspsode", population: int = 100,
               iterations: int = 100, seed: int = 0, progress: Callable[[float, float], None] | None = None,
               should_stop: Callable[[], bool] | None = None, leg_map: LegMap | None = None,
               params: dict[str, Any] | None = None,
               lower_bound: bool = True, init: str = "seeded", stall: int | None | str = None,
               refine: bool | str = "auto", references: ReferenceCache | None = None) -> PlanResult:
    """Plan the route: one optimisation per leg, joined. ``lower_bound=False`` skips reporting
    the grid reference length (``planner.reference``); ``init`` see the module docstring
    (``"seeded"`` computes the reference paths anyway, as seeds). ``stall``: end a leg after
    this many iterations without improvement (None, the default: the whole budget, which the
    service's clients ask for explicitly); ``"auto"``: ``SEEDED_STALL`` when seeded, else None
    (what ``corridor plan`` runs). ``refine``: polish each leg's best path on the smooth cost
    (``planner.refine``, the product's addition to the paper's algorithm); ``"auto"``: when
    seeded and not ``grid`` (the paper's random protocol stays the paper's). ``references``: the
    problem's reference paths to share with other calls on it (default: computed for this call).

    The three steps (``prepare_route``, the legs, ``finish_route``) are public so that a caller
    can run each where it likes (the service runs all three on its worker pool)."""
    prep = prepare_route(problem, algorithm, population, iterations, seed, params=params, lower_bound=lower_bound,
                         init=init, stall=stall, refine=refine, references=references)
    t0 = time.perf_counter()
    if leg_map is None:
        results, stopped = _run_serially(prep.tasks, prep.iterations, progress, should_stop)
    else:
        results, stopped = collect_legs(leg_map(solve_leg, prep.tasks), len(prep.tasks), progress, should_stop)
    return finish_route(problem, prep, results, stopped, legs_s=time.perf_counter() - t0)


def prepare_route(problem: RouteProblem, algorithm: str = "gspsode", population: int = 100, iterations: int = 100,
                  seed: int = 0, *, params: dict[str, Any] | None = None, lower_bound: bool = True, init: str = "seeded",
                  stall: int | None | str = None, refine: bool | str = "auto",
                  references: ReferenceCache | None = None) -> RoutePlan:
    """The arguments checked, the seeds searched (``route_seeds``) and the legs' tasks made; with
    ``lower_bound``, the lower bound's reference paths too (the seeds' search is the same one
    when the plan keeps no more than the safety distance), so that ``finish_route`` needs no
    search of its own, in whichever process it runs."""
    if not isinstance(problem, RouteProblem):
        raise PlanError(f"problem must be a RouteProblem, got {type(problem).__name__}")
    get_algorithm(algorithm)  # unknown names fail before any work
    algorithm = str(algorithm).lower()
    if init not in INITS:
        raise PlanError(f"init must be one of {', '.join(INITS)}, got {init!r}")
    if algorithm == "grid":
        init = "seeded"  # the grid plan is the seed
    population, iterations = check_run_args(population, iterations, min_population(algorithm))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PlanError(f"seed must be an integer >= 0, got {seed!r}")
    if params is not None and not isinstance(params, dict):
        raise PlanError(f"params must be a dict of algorithm parameters, got {type(params).__name__}")
    if references is None:
        references = ReferenceCache(problem)
    elif references.problem is not problem:
        raise PlanError("references must be the reference cache of the problem being planned")
    t0 = time.perf_counter()
    leg_seed_paths: list[np.ndarray | None] = list(route_seeds(problem, references)) if init == "seeded" else [None] * problem.n_legs
    seeds = np.random.SeedSequence(int(seed)).spawn(problem.n_legs)
    stall_n: int | None = (SEEDED_STALL if init == "seeded" else None) if stall == "auto" else stall  # type: ignore[assignment]
    do_refine = (init == "seeded" and algorithm != "grid") if refine == "auto" else bool(refine)
    tasks = [LegTask(leg, algorithm, population, iterations, s, params, sp, stall_n, do_refine)
             for leg, s, sp in zip(problem.legs, seeds, leg_seed_paths, strict=True)]
    prepare_s = time.perf_counter() - t0
    # the legs' reference paths at the safety distance, whose lengths are the reported bound; the
    # result keeps them (what /plans/{id}/reference serves); the seeds' are the same search when
    # the plan keeps no more than the safety distance (not part of wall_s)
    refs = list(references.at(problem.safety_distance)) if lower_bound else None
    return RoutePlan(tasks=tasks, seed_paths=leg_seed_paths, references=refs, algorithm=algorithm,
                     population=population, iterations=iterations, seed=int(seed), params=params, init=init,
                     stall=stall_n, refine=do_refine, prepare_s=prepare_s)


def finish_route(problem: RouteProblem, prep: RoutePlan, results: list[AlgorithmResult | None], stopped: bool,
                 legs_s: float = 0.0) -> PlanResult:
    """Join the legs' results into the ``PlanResult``: legs that did not run are straight chords;
    each leg's seeds are tried in the joined path (``_keep_seeds_that_lower_the_joined_cost``);
    the joined cost, the low-clearance places and the lower bound. ``legs_s``: the legs' wall
    time (part of ``wall_s``)."""
    t0 = time.perf_counter()
    algorithm, init = prep.algorithm, prep.init
    leg_w = [leg.straight_line() if r is None else r.best_w for leg, r in zip(problem.legs, results, strict=True)]
    legs_info = [_leg_info(leg, w, r) for leg, w, r in zip(problem.legs, leg_w, results, strict=True)]
    if init == "seeded" and algorithm != "grid":
        leg_w, replaced = _keep_seeds_that_lower_the_joined_cost(problem, leg_w, prep.seed_paths, results)
        for i in replaced:
            legs_info[i]["replaced_by_seed"] = True
            legs_info[i]["cost"] = float(problem.legs[i].evaluate(leg_w[i][None])[0])
    for leg, w, info in zip(problem.legs, leg_w, legs_info, strict=True):
        info.update({k: v for k, v in leg.breakdown(w).items() if k in ("feasible", "length", "min_clearance")})
    path, fixed_index = problem.join(leg_w)
    breakdown = problem.breakdown(path)
    req = problem.required_clearance
    places = [] if req is None else low_clearance_places(problem.map, path, req, problem.fixed_points)
    # planning: seeds, legs and the joined cost (not the lower bound report)
    wall = prep.prepare_s + legs_s + time.perf_counter() - t0
    curve = _sum_curves([r.curve if r is not None else [legs_info[i]["cost"]] for i, r in enumerate(results)])
    refs = prep.references
    lb_legs = None if refs is None else [r.length for r in refs]
    lengths = [v for v in lb_legs or [] if v is not None]
    lb = float(sum(lengths)) if lb_legs and len(lengths) == len(lb_legs) else None
    return PlanResult(
        path=path, fixed_index=fixed_index, fixed_points=problem.fixed_points.copy(),
        cost=float(breakdown["cost"]), cost_legs=float(sum(float(li["cost"]) for li in legs_info)),
        breakdown=breakdown, curve=curve,
        evaluations=int(sum(int(li["evaluations"]) for li in legs_info)), wall_s=wall,
        algorithm=algorithm, seed=prep.seed, map=str(problem.name), scene=problem.scene,
        safety_distance=problem.safety_distance, uav_radius=problem.uav_radius, lower_bound=lb,
        leg_lower_bounds=lb_legs, reference=None if refs is None else [r.as_dict() for r in refs],
        legs=legs_info, stopped=stopped,
        settings={"population": prep.population, "iterations": prep.iterations, "n_waypoints": problem.n_waypoints,
                  "weights": problem.weights.as_dict(), "params": prep.params or {}, "init": init,
                  "stall": prep.stall, "refine": prep.refine}, required_clearance=req, low_clearance=places)


def _run_serially(tasks: list[LegTask], iterations: int, progress: Callable[[float, float], None] | None,
                  should_stop: Callable[[], bool] | None) -> tuple[list[AlgorithmResult | None], bool]:
    """The legs one after the other here, reporting and checking for a stop after every
    iteration; (results, stopped), None for the legs that did not run."""
    n = len(tasks)
    results: list[AlgorithmResult | None] = [None] * n
    done_cost = 0.0
    for k, task in enumerate(tasks):
        if should_stop is not None and should_stop():
            return results, True

        def cb(it: int, best: float, k: int = k, base: float = done_cost) -> bool:
            if progress is not None:
                progress((k + it / iterations) / n, base + best)
            return bool(should_stop()) if should_stop is not None else False

        results[k] = res = solve_leg(task, cb)
        done_cost += res.best_cost
        if res.stopped:
            return results, True
    return results, False


def _leg_info(leg: LegProblem, w: np.ndarray, r: AlgorithmResult | None) -> dict[str, Any]:
    """A leg's entry of ``PlanResult.legs``: its cost and how its run went (``ran=False`` and the
    chord's cost for a leg that did not run)."""
    if r is None:
        return {"cost": float(leg.evaluate(w[None])[0]), "evaluations": 0, "wall_s": 0.0, "ran": False}
    return {"cost": r.best_cost, "evaluations": r.evaluations, "wall_s": r.wall_s,
            "ran": True, "stopped": r.stopped, "iterations": len(r.curve),
            "message": r.message, "seed_evaluations": int(r.extra.get("seed_evaluations", 0)),
            "seed_costs": None if r.extra.get("seed_costs") is None else list(r.extra["seed_costs"])}


def _keep_seeds_that_lower_the_joined_cost(problem: RouteProblem, leg_w: list[np.ndarray],
                                           seeds: list[np.ndarray | None],
                                           results: list[AlgorithmResult | None]) -> tuple[list[np.ndarray], list[int]]:
    """Per leg (in order), try each seed in place of the leg's result and keep it when the
    joined path's F drops. Each leg already beats its seeds on its own objective; this settles
    the turns at the fixed points, which the legs see only against the neighbouring chords."""
    leg_w = [np.asarray(w) for w in leg_w]
    best = problem.breakdown(problem.join(leg_w)[0])["cost"]
    replaced = []
    for i, cand in enumerate(seeds):
        if cand is None or results[i] is None:
            continue
        for w in cand:
            trial = leg_w[:i] + [w] + leg_w[i + 1:]
            c = problem.breakdown(problem.join(trial)[0])["cost"]
            if c <= best:  # a tie goes to the seed: the plan is then the grid path exactly
                best, leg_w = c, trial
                if i not in replaced:
                    replaced.append(i)
    return leg_w, replaced


def _sum_curves(curves: list[list[float]]) -> list[float]:
    """Route curve: sum over legs of each leg's best cost after iteration i (a leg that stopped
    early keeps its last value)."""
    m = max(len(c) for c in curves)
    return [float(sum(c[min(i, len(c) - 1)] for c in curves)) for i in range(m)]
