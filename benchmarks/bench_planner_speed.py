"""Planner speed: the cost kernel's throughput and whole runs at the paper's budget.

    .venv/bin/python benchmarks/bench_planner_speed.py                 # kernel + GSPSODE scene1 P=500 N=25 I=500
    .venv/bin/python benchmarks/bench_planner_speed.py --algorithms gspsode,spso,de --iterations 100
    .venv/bin/python benchmarks/bench_planner_speed.py --default-plan            # corridor plan's default, 3 scenes

Prints wall time and CPU time (``time.process_time``: the machine is shared, CPU time is the
fairer figure of what one core spends) and path evaluations per second. The issue's target is
one GSPSODE run of scene 1 at P = 500, N = 25, I = 500 (1.5 M path evaluations over 6 legs)
in under 5 s on one core.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mapping import load_scene  # noqa: E402
from planner import RouteProblem, get_algorithm, plan_route  # noqa: E402


def _time(fn, repeat: int) -> tuple[float, float]:
    fn()
    w, c = time.perf_counter(), time.process_time()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - w) / repeat, (time.process_time() - c) / repeat


def kernel_figures(problem: RouteProblem, population: int) -> None:
    leg = problem.legs[0]
    rng = np.random.default_rng(0)
    S = leg.random_spherical(population, rng)
    good = get_algorithm("gspsode")(leg, 100, 100, np.random.default_rng(0)).best_w
    W_near = good + rng.normal(0, 0.05, (population, leg.n_waypoints, 3))
    print(f"kernel, leg 0 of {problem.name} (chord {leg.chord:.1f} m, N={leg.n_waypoints}), {population} paths per call:")
    rows = [("random spherical paths (first iterations)", lambda: leg.evaluate_spherical(S)),
            ("paths near a converged one", lambda: leg.evaluate(W_near))]
    for label, fn in rows:
        wall, cpu = _time(fn, 20)
        print(f"  {label:<44} numba skip    {population / cpu:>11,.0f} paths/s CPU ({cpu * 1e6 / population:.2f} us/path)")
    leg.skip = False
    wall, cpu = _time(lambda: leg.evaluate(W_near), 5)
    leg.skip = True
    print(f"  {'paths near a converged one':<44} numba uniform {population / cpu:>11,.0f} paths/s CPU")
    wall, cpu = _time(lambda: leg.evaluate(W_near, backend="numpy"), 2)
    print(f"  {'paths near a converged one':<44} numpy ref     {population / cpu:>11,.0f} paths/s CPU")


def default_plan_figures(scenes: list[str], repeat: int) -> None:
    """``corridor plan``'s default (GSPSODE P = I = 100 seeded with the grid reference path,
    stall 20) per scene, everything a new ``corridor plan`` process does after loading the map:
    the problem (leg regions), the reference paths, every leg's kernel grid (safe and solid
    radii), the plan and the joined cost; wall and CPU. The numba kernels are loaded first on
    another problem (a one-off ~2 s per process, not planning)."""
    print("default plan (corridor plan SCENE): problem + reference paths + kernel grids + seeded GSPSODE "
          "P=100 I=100 stall 20, one core")
    for name in scenes:
        sc = load_scene(name)
        plan_route(RouteProblem.from_scene(sc), "gspsode", 8, 1, lower_bound=False, init="random")  # kernels loaded
        grid = None
        for k in range(repeat):
            w, c = time.perf_counter(), time.process_time()
            problem = RouteProblem.from_scene(sc)
            r = plan_route(problem, "gspsode", 100, 100, seed=k, lower_bound=False, stall="auto")  # its own reference paths, from scratch
            wall, cpu = time.perf_counter() - w, time.process_time() - c
            grid = grid or plan_route(problem, "grid", lower_bound=False)
            print(f"  {name} seed {k}: wall {wall:5.2f} s  CPU {cpu:5.2f} s  cost {r.cost:.2f} (grid path {grid.cost:.2f})  "
                  f"length {r.length:.2f} m  feasible {r.feasible}  min clearance {r.breakdown['min_clearance']:.3f} m  "
                  f"evaluations {r.evaluations:,}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="scene1")
    ap.add_argument("--algorithms", default="gspsode")
    ap.add_argument("--population", type=int, default=500)
    ap.add_argument("--iterations", type=int, default=500)
    ap.add_argument("--waypoints", type=int, default=25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=1, help="runs per algorithm (different seeds)")
    ap.add_argument("--no-kernel", action="store_true")
    ap.add_argument("--default-plan", action="store_true", help="only corridor plan's default on scene1-3")
    a = ap.parse_args()
    if a.default_plan:
        default_plan_figures(["scene1", "scene2", "scene3"], a.repeat)
        return 0
    sc = load_scene(a.scene)
    problem = RouteProblem.from_scene(sc, n_waypoints=a.waypoints)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (other work on the machine slows wall time)")
    if not a.no_kernel:
        kernel_figures(problem, a.population)
    plan_route(problem, "gspsode", 8, 2, lower_bound=False)  # compile / load the numba cache
    print(f"\nwhole runs: {a.scene}, {problem.n_legs} legs, P={a.population} N={a.waypoints} I={a.iterations}:")
    for name in a.algorithms.split(","):
        for k in range(a.repeat):
            w, c = time.perf_counter(), time.process_time()
            r = plan_route(problem, name, a.population, a.iterations, seed=a.seed + k, lower_bound=False, init="random")
            wall, cpu = time.perf_counter() - w, time.process_time() - c
            print(f"  {name:<8} seed {a.seed + k}: wall {wall:6.2f} s  CPU {cpu:6.2f} s  "
                  f"{r.evaluations:,} evaluations = {r.evaluations / cpu:,.0f}/s CPU  "
                  f"cost {r.cost:.2f}  length {r.length:.2f} m  feasible {r.feasible}  "
                  f"min clearance {r.breakdown['min_clearance']:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
