"""Corridor scale: map and plan the 1 km scenes at the default budget, one core.

    .venv/bin/python benchmarks/bench_corridor_scale.py                       # both 1 km scenes
    .venv/bin/python benchmarks/bench_corridor_scale.py --scenes corridor1km_straight

Each scene runs in its own child process (peak RSS is per process): load the scene (sample the
surfaces, voxelise, distance field; a scene whose bounding box is over the dense limit is
built as a ``mapping.SparseMap``: reachable space in bricks, distances per leg region), then `corridor plan`'s default (GSPSODE P = I = 100
seeded with the grid reference path, stall 20). Prints wall and CPU time per stage, the peak
RSS, and per leg its length, cost, feasibility and min clearance; or the error that stopped it.
Targets (issue 10): within 2 GB peak and 60 s, every leg feasible.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_one(name: str) -> dict:
    from mapping import load_scene
    from planner import RouteProblem, plan_route

    out: dict = {"scene": name}
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sc = load_scene(name, use_cache=False)
        out["map"] = {"shape": list(sc.map.grid.shape), "wall_s": time.perf_counter() - t0,
                      "cpu_s": time.process_time() - c0, "peak_mb": peak_mb(),
                      "sparse": bool(getattr(sc.map, "sparse", False))}
        if out["map"]["sparse"]:
            out["map"].update(reachable=sc.map.reachable_count, bricks=int(sc.map.brick_keys.size))
        t1, c1 = time.perf_counter(), time.process_time()
        problem = RouteProblem.from_scene(sc)
        r = plan_route(problem, "gspsode", 100, 100, seed=0, lower_bound=False, stall="auto")
        out["plan"] = {"wall_s": time.perf_counter() - t1, "cpu_s": time.process_time() - c1, "cost": r.cost,
                       "feasible": r.feasible, "length": r.length,
                       "legs": [{k: leg.get(k) for k in ("length", "cost", "feasible", "min_clearance", "iterations")}
                                for leg in r.legs]}
    except Exception as exc:  # the figure is what stopped it
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["total_wall_s"] = time.perf_counter() - t0
    out["total_cpu_s"] = time.process_time() - c0
    out["peak_mb"] = peak_mb()
    return out


def show(d: dict) -> None:
    print(f"{d['scene']}: total wall {d['total_wall_s']:.1f} s, CPU {d['total_cpu_s']:.1f} s, peak RSS {d['peak_mb']:.0f} MB")
    if "map" in d:
        m = d["map"]
        kind = (f"sparse: {m['reachable']:,} reachable voxels in {m['bricks']:,} bricks of 8^3" if m.get("sparse")
                else "dense")
        print(f"  map: grid {' x '.join(map(str, m['shape']))} ({kind}), {m['wall_s']:.1f} s wall / "
              f"{m['cpu_s']:.1f} s CPU, peak {m['peak_mb']:.0f} MB")
    if "plan" in d:
        p = d["plan"]
        print(f"  plan: {p['wall_s']:.1f} s wall / {p['cpu_s']:.1f} s CPU, cost {p['cost']:.2f}, length {p['length']:.1f} m, "
              f"feasible {p['feasible']}")
        for i, leg in enumerate(p["legs"]):
            print(f"    leg {i:2d}: length {leg['length']:7.2f} m  cost {leg['cost']:9.2f}  "
                  f"{'feasible' if leg['feasible'] else 'INFEASIBLE'}  min clearance {leg['min_clearance']:.3f} m  "
                  f"iterations {leg['iterations']}")
    if "error" in d:
        print(f"  stopped: {d['error']}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["corridor1km_straight", "corridor1km"])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(run_one(a.child)))
        return 0
    for name in a.scenes:
        p = subprocess.run([sys.executable, __file__, "--child", name], capture_output=True, text=True, cwd=ROOT)
        lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
        if not lines:
            print(f"{name}: child failed (exit {p.returncode}): {p.stderr.strip().splitlines()[-1:]}")
            continue
        show(json.loads(lines[-1]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
