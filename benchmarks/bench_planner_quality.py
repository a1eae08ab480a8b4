"""Planning quality off the three scenes (issue 19): the default plan against the best path any
method finds, on scan-like corridors the planner was not tuned on and on the three scenes.

    .venv/bin/python benchmarks/bench_planner_quality.py                      # all corridors, 5 s CPU per leg for the peers
    .venv/bin/python benchmarks/bench_planner_quality.py --corridors bent-round --seeds 0 1 --peer-cpu 20

Per corridor: the default plan (``corridor plan``'s: seeded GSPSODE P = I = 100, stall 20, the
refinement, required clearance = UAV radius + 0.25 m tracking margin) and its CPU time
(``time.process_time``: problem, reference paths, kernel grids, plan; the numba kernels loaded
before on another problem), then the large-budget peers on the same legs and the same objective
(the plan's cost: F with the required-clearance penalty): CMA-ES started from the plan
(``peer-cpu`` s CPU per leg), OMPL BIT* (same budget) and GSPSODE at the paper's budget (P = I =
500, random initialisation). ``best`` is the lowest cost of any of them or of the plan; ``ratio``
is plan / best (target <= 1.01), ``plan CPU`` the target <= 1 s.

Scan corridors (``mapping.scan_corridors``: noise, occlusion holes, dust, open ends) are built
from the dust-filtered cloud (``mapping.loaders.remove_dust``) at 0.1 m (``Map.from_scan``'s
outside mask would also block the mission points next to the open ends), their own mission points,
l = 0.5 m, r = 0.25 m; ``--seeds`` draws other noise, holes and dust.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mapping import Map, load_scene  # noqa: E402
from mapping.loaders import remove_dust  # noqa: E402
from mapping.scan_corridors import CORRIDORS, make_scan_corridor  # noqa: E402
from planner import (  # noqa: E402
    RouteProblem,
    plan_route,
)

MARGIN = 0.25  # flight.profile.PX4_TRACKING_MARGIN_M (benchmarks may import flight; kept literal to show it)


def problems(corridors: list[str], seeds: list[int], scenes: list[str]):
    """(label, factory) per corridor: the factory builds the RouteProblem afresh (timed)."""
    for name in corridors:
        for seed in seeds:
            sc = make_scan_corridor(name, seed)
            m = Map.from_points(remove_dust(sc.points)[0], 0.1, name=name)
            yield f"{name} (seed {seed})", (lambda m=m, sc=sc: RouteProblem(
                m, sc.fixed_points, safety_distance=0.5, uav_radius=sc.uav_radius, name=m.name,
                required_clearance=sc.uav_radius + MARGIN))
    for name in scenes:
        sc = load_scene(name)
        yield name, (lambda sc=sc: RouteProblem.from_scene(sc, required_clearance=sc.uav_radius + MARGIN))


def default_plan(factory):
    c0 = time.process_time()
    problem = factory()
    res = plan_route(problem, "gspsode", 100, 100, seed=0, lower_bound=False, stall="auto")  # reference paths from scratch
    return problem, res, time.process_time() - c0


def peer_costs(problem, plan, cpu: float, methods: list[str]) -> dict[str, float]:
    from planner.peers import _bitstar_leg, _cma_leg
    from planner.thirdparty import TubeEncoding

    out = {}
    fi = plan.fixed_index
    if "cma-plan" in methods:
        legs = [_cma_leg(TubeEncoding(leg, plan.path[fi[k] + 1:fi[k + 1]]), cpu, 0, sigma=0.1)
                for k, leg in enumerate(problem.legs)]
        out["cma-plan"] = problem.breakdown(problem.join(legs)[0])["cost"]
    if "bitstar" in methods:
        legs = [_bitstar_leg(problem.map, leg, cpu, 0) for leg in problem.legs]
        out["bitstar"] = problem.breakdown(problem.join(legs)[0])["cost"]
    if "paper" in methods:
        out["paper"] = plan_route(problem, "gspsode", 500, 500, seed=0, lower_bound=False, init="random").cost
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corridors", nargs="*", default=[c for c in CORRIDORS if c != "wall-gap-u"] + ["wall-gap-u"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--scenes", nargs="*", default=["scene1", "scene2", "scene3"])
    ap.add_argument("--peer-cpu", type=float, default=5.0, help="CPU seconds per leg for CMA-ES and BIT* (default 5)")
    ap.add_argument("--peers", nargs="*", default=["cma-plan", "bitstar", "paper"])
    a = ap.parse_args()
    # the numba kernels load once per process (not planning)
    sc1 = load_scene("scene1")
    plan_route(RouteProblem.from_scene(sc1, required_clearance=0.5), "gspsode", 8, 2, lower_bound=False)
    print(f"default plan vs large-budget peers ({', '.join(a.peers)}; {a.peer_cpu:g} s CPU per leg), "
          "same legs, cost = F + required-clearance penalty of the joined path, one core\n")
    print("| corridor | legs | default plan | best found (by) | plan / best | plan CPU (s) | plan min clearance (m) | "
          "low-clearance places (narrow) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    ratios, cpus = [], []
    for label, factory in problems(a.corridors, a.seeds, a.scenes):
        problem, plan, cpu = default_plan(factory)
        peers = peer_costs(problem, plan, a.peer_cpu, a.peers)
        best_by, best = min(peers.items(), key=lambda kv: kv[1]) if peers else ("plan", plan.cost)
        if plan.cost <= best:
            best_by, best = "plan", plan.cost
        ratio = plan.cost / best
        ratios.append(ratio)
        cpus.append(cpu)
        narrow = sum(p.narrow for p in plan.low_clearance)
        others = ", ".join(f"{k} {v:.2f}" for k, v in peers.items())
        print(f"| {label} | {problem.n_legs} | {plan.cost:.2f} | {best:.2f} ({best_by}; {others}) | {ratio:.4f} | "
              f"{cpu:.2f} | {plan.breakdown['min_clearance']:.3f} | {len(plan.low_clearance)} ({narrow}) |", flush=True)
    print(f"\nworst ratio {max(ratios):.4f}, mean {np.mean(ratios):.4f}; plan CPU max {max(cpus):.2f} s, "
          f"mean {np.mean(cpus):.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
