"""Peers side by side with the product's plan: the same legs, the same cost F of the joined
path, the same CPU time per leg (``corridor bench --peers``).

Methods (each gets ``cpu_per_leg`` seconds of CPU time, ``time.process_time``, per leg):

- ``plan``: the product's default plan (``corridor plan``: GSPSODE seeded with the grid
  reference path, P = I = 100, stall 20); it stops early, so it uses less than its share.
- ``grid``: the grid reference path itself (``--algorithm grid``).
- ``bitstar``: OMPL's BIT* (``ompl`` package) in the leg's region box, a state valid when its
  clearance (``Map.clearance``) is >= the safety distance l (near an end point that itself is
  closer than l to an obstacle: >= the UAV radius, within ``end_ball`` of it, so such a leg
  can be solved at all), path length as the objective, motions checked every half voxel; its
  path is resampled to N waypoints (``planner.seeding``) and scored by F like every other. It
  runs under one OMPL termination condition that ends it when the leg's CPU time is used (or,
  should OMPL wait instead of computing, when four times that has passed on the wall clock):
  ``solve`` is called once, so an invalid start or goal, or a planner that sleeps, cannot
  keep a CPU-time loop calling it forever (issue 19: ``corridor bench --peers`` hung there).
- ``cma``: CMA-ES (``cma`` package) on the tube encoding around the reference path
  (``planner.thirdparty.TubeEncoding``), started at the reference (x = 0), sigma0 = ``sigma``,
  bounds [-1, 1], the objective called on whole populations.
- ``cma-plan``: the local-optimiser peer: CMA-ES on the tube encoding around the product's own
  plan (each leg's waypoints of ``plan``, seed 0), sigma0 = 0.1, the best it finds within the
  leg's CPU time: how much better than the plan a local optimiser gets from there.
- ``de``: ``scipy.optimize.differential_evolution(vectorized=True)`` on the same encoding with
  x0 = the reference, stopped by its callback when the time is used.

These packages are the ``peers`` extra (``pip install -e ".[peers]"``); only this module
imports them.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution

from mapping.interface import CorridorMap
from planner.errors import PlanError
from planner.problem import LegProblem, RouteProblem
from planner.reference import ReferenceCache, route_reference_paths
from planner.route import plan_route
from planner.seeding import resample_polyline
from planner.thirdparty import TubeEncoding

METHODS = ("plan", "grid", "bitstar", "cma", "cma-plan", "de")


def _cma_leg(enc: TubeEncoding, cpu: float, seed: int, sigma: float = 0.3) -> np.ndarray:
    import cma  # optional extra (peers)

    es = cma.CMAEvolutionStrategy(np.zeros(enc.dim), sigma, {"bounds": [-1, 1], "verbose": -9, "seed": seed + 1})
    t0 = time.process_time()
    best_x, best_f = np.zeros(enc.dim), float(enc.objective(np.zeros(enc.dim)))
    while time.process_time() - t0 < cpu and not es.stop():
        X = np.asarray(es.ask())
        f = np.asarray(enc.objective(X))  # (P,) costs of the (P, D) population
        es.tell(list(X), f.tolist())
        i = int(np.argmin(f))
        if f[i] < best_f:
            best_x, best_f = X[i].copy(), float(f[i])
    return enc.decode(best_x)


def _de_leg(enc: TubeEncoding, cpu: float, seed: int) -> np.ndarray:

    t0 = time.process_time()
    res = differential_evolution(enc.scipy_objective, enc.scipy_bounds, vectorized=True, updating="deferred",
                                 maxiter=100_000, popsize=4, tol=0, seed=seed, x0=np.zeros(enc.dim), polish=False,
                                 callback=lambda *_a, **_k: time.process_time() - t0 >= cpu)
    return enc.decode(res.x)


def end_ball(leg: LegProblem) -> float:
    """Radius around an end point closer than l to an obstacle within which BIT* accepts states
    that keep only the UAV radius: far enough to climb from the end's clearance to l (the
    clearance grows at most 1 m per metre) plus two voxels."""
    return 2.0 * (leg.safety_distance - leg.uav_radius) + 2.0 * leg.resolution


def bitstar_validity(m: CorridorMap, leg: LegProblem) -> Callable[[np.ndarray], bool]:
    """The BIT* state validity of ``_bitstar_leg``: clearance >= l, or >= r near an end point that
    has less than l (``end_ball``)."""
    l, r = leg.safety_distance, leg.uav_radius
    ends = [e for e in (leg.a, leg.b) if float(m.clearance(e[None])[0]) < l]
    rad = end_ball(leg)

    def valid(p: np.ndarray) -> bool:
        c = float(m.clearance(p[None])[0])
        if c >= l:
            return True
        return c >= r and any(float(np.linalg.norm(p - e)) <= rad for e in ends)

    return valid


def _bitstar_leg(m: CorridorMap, leg: LegProblem, cpu: float, seed: int) -> np.ndarray:
    """BIT* from a to b in the leg's region (validity: ``bitstar_validity``), one ``solve`` under
    a CPU-time termination condition (module docstring). The chord when it finds nothing in time
    (scored like any path: usually infeasible)."""
    from ompl import base as ob  # optional extra (peers: OMPL)
    from ompl import geometric as og  # optional extra (peers: OMPL)
    from ompl import util as ou  # optional extra (peers: OMPL)


    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)
    lo, hi = leg.box
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    check = bitstar_validity(m, leg)

    def valid(s: Any) -> bool:  # an OMPL state (OMPL is untyped), indexed by coordinate
        return check(np.array([s[0], s[1], s[2]]))

    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(0.5 * leg.resolution / float(np.max(hi - lo)))
    si.setup()
    start, goal = space.allocState(), space.allocState()
    for i in range(3):
        start[i], goal[i] = float(leg.a[i]), float(leg.b[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.BITstar(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    t0, w0 = time.process_time(), time.perf_counter()
    done = ob.PlannerTerminationCondition(
        lambda: time.process_time() - t0 >= cpu or time.perf_counter() - w0 >= 4.0 * cpu + 1.0)
    planner.solve(done)
    poly = None
    if pdef.hasExactSolution():
        path = pdef.getSolutionPath()
        og.PathSimplifier(si).reduceVertices(path)  # drop vertices whose neighbours see each other
        poly = np.array([[path.getState(i)[k] for k in range(3)] for i in range(path.getStateCount())])
    planner.clear()
    if poly is None:
        _bitstar_leg.unsolved += 1  # type: ignore[attr-defined]
        return leg.straight_line()
    return resample_polyline(poly, leg.n_waypoints)


_bitstar_leg.unsolved = 0  # type: ignore[attr-defined]  # legs without an exact solution in time


def _warm_up(problem: RouteProblem, methods: Sequence[str], references: ReferenceCache) -> None:
    """Imports, the numba kernels, every leg's kernel grid and the reference paths before any
    clock starts: what is left is each method's own work (the reference paths, which ``plan``,
    ``grid``, ``cma`` and ``de`` share, are timed by ``reference_seconds``)."""

    if "cma" in methods or "cma-plan" in methods:
        import cma  # noqa: F401
    if "de" in methods:
        import scipy.optimize  # noqa: F401
    if "bitstar" in methods:
        from ompl import base, geometric  # noqa: F401
    plan_route(problem, "gspsode", 8, 1, lower_bound=False, references=references)


#: CMA-ES's sigma0 around the plan (tube units: one unit is the guide's clearance)
PLAN_SIGMA = 0.1


def plan_tubes(problem: RouteProblem, population: int = 100, iterations: int = 100,
               references: ReferenceCache | None = None) -> list[TubeEncoding]:
    """Per leg, the tube encoding around the product's default plan (seed 0) of ``problem``."""

    res = plan_route(problem, "gspsode", population, iterations, seed=0, lower_bound=False, stall="auto",
                     references=references)
    fi = res.fixed_index
    return [TubeEncoding(leg, res.path[fi[k] + 1:fi[k + 1]]) for k, leg in enumerate(problem.legs)]


def reference_seconds(problem: RouteProblem) -> float:
    """CPU seconds of the grid reference paths of ``problem`` computed afresh."""
    c0 = time.process_time()
    route_reference_paths(problem.map, problem.fixed_points, problem.safety_distance, problem.uav_radius)
    return time.process_time() - c0


def run_peers(problem: RouteProblem, methods: Sequence[str] = METHODS, runs: int = 5, cpu_per_leg: float = 0.5,
              seed: int = 0, population: int = 100, iterations: int = 100, log: Callable[[str], object] | None = None,
              references: ReferenceCache | None = None) -> list[dict[str, Any]]:
    """Every method on ``problem`` (a ``RouteProblem``), ``runs`` times (seeds seed..), one
    record per run: cost (F of the joined path), feasible, length, min clearance, CPU seconds.
    ``references``: the problem's reference paths (computed once, before the timed runs: the
    plan's CPU figures leave them out)."""

    for name in methods:
        if name not in METHODS:
            raise PlanError(f"unknown peer {name!r} (choose from {', '.join(METHODS)})")
    m = problem.map
    references = references if references is not None else ReferenceCache(problem)
    _warm_up(problem, methods, references)
    refs = references.at(problem.safety_distance)
    encs = [TubeEncoding.around_reference(leg, r.path if r.length is not None else None)
            for leg, r in zip(problem.legs, refs, strict=True)]
    plan_encs = plan_tubes(problem, population, iterations, references) if "cma-plan" in methods else []
    records = []
    for name in methods:
        for run in range(1 if name == "grid" else runs):
            s = seed + run
            c0 = time.process_time()
            if name in ("plan", "grid"):
                res = plan_route(problem, "gspsode" if name == "plan" else "grid", population, iterations, seed=s,
                                 lower_bound=False, stall="auto", references=references)
                path = res.path
            else:
                legs = []
                _bitstar_leg.unsolved = 0  # type: ignore[attr-defined]
                for k, (leg, enc) in enumerate(zip(problem.legs, encs, strict=True)):
                    if name == "cma":
                        legs.append(_cma_leg(enc, cpu_per_leg, s))
                    elif name == "cma-plan":
                        legs.append(_cma_leg(plan_encs[k], cpu_per_leg, s, sigma=PLAN_SIGMA))
                    elif name == "de":
                        legs.append(_de_leg(enc, cpu_per_leg, s))
                    else:
                        legs.append(_bitstar_leg(m, leg, cpu_per_leg, s))
                path = problem.join(legs)[0]
            cpu = time.process_time() - c0
            bd = problem.breakdown(path)
            rec = {"method": name, "scene": problem.scene or problem.name, "run": run, "seed": s,
                   "cost": float(bd["cost"]), "feasible": bool(bd["feasible"]), "length": float(bd["length"]),
                   "min_clearance": float(bd["min_clearance"]), "cpu_s": cpu, "cpu_per_leg": cpu_per_leg}
            if name == "bitstar":
                rec["unsolved_legs"] = int(_bitstar_leg.unsolved)  # type: ignore[attr-defined]  # chord used instead
            records.append(rec)
            if log is not None:
                log(f"{rec['scene']} {name:8s} run {run + 1}  cost {rec['cost']:10.2f}  "
                    f"{'feasible' if rec['feasible'] else 'INFEASIBLE'}  length {rec['length']:.2f} m  CPU {cpu:.2f} s")
    return records


def peers_table(records: list[dict[str, Any]], reference_length: float | None) -> str:
    """Markdown table of one scene: mean and best cost, feasible runs, length / reference, CPU."""
    lines = ["| method | mean cost | best | feasible | min clearance (m) | length (m) / reference | CPU per plan (s) |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    names = list(dict.fromkeys(r["method"] for r in records))
    means = {n: float(np.mean([r["cost"] for r in records if r["method"] == n])) for n in names}
    low = min(means.values()) if means else None
    for n in names:
        rs = [r for r in records if r["method"] == n]
        c = np.array([r["cost"] for r in rs])
        length = float(np.mean([r["length"] for r in rs]))
        ratio = f" ({length / reference_length:.3f})" if reference_length else ""
        tie = low is not None and means[n] <= low + 1e-9 * max(1.0, abs(low))  # equal costs: all bold
        mean = f"**{means[n]:.2f}**" if tie else f"{means[n]:.2f}"
        unsolved = sum(r.get("unsolved_legs", 0) for r in rs)
        if unsolved:
            n_label = f"{n} ({unsolved} legs unsolved in time: chord)"
        else:
            n_label = n
        lines.append(f"| {n_label} | {mean} | {c.min():.2f} | {sum(r['feasible'] for r in rs)}/{len(rs)} | "
                     f"{min(r['min_clearance'] for r in rs):.3f} | {length:.2f}{ratio} | "
                     f"{np.mean([r['cpu_s'] for r in rs]):.2f} |")
    return "\n".join(lines)
