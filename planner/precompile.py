"""Compile the planner's numba kernels into numba's on-disk cache once, at install time
(``scripts/setup.sh``, the Docker image's build), instead of in the first plan after it.

Why: the kernels are compiled with ``cache=True`` (``planner.encoding._jit``), into the
``__pycache__`` folders beside the sources, so only the first process that plans compiles them:
about 26 CPU-s for scene 1's plan on this project's 2-core machines (a fresh clone,
``corridor plan missions/scenes/scene1``: 30.5 s with an empty numba cache, 4.7 s with a full
one). In a fresh install that first process is a server's first plan, which the operator waits
for; several processes starting their first plan at once (a server's two workers, the two
workers of the test suite) each compiled the same kernels before one had written the cache.

Two tiny plans compile what every plan runs: one on a dense map and one on a sparse (bricked)
map, each with the default algorithm, its seeding by the grid reference and the refinement;
what a plan runs only on some maps is compiled directly: the coarse reference search of bigger
maps (cells of 2^3 voxels and more), and the spherical encoding's conversions, which a swarm
calls only once it beats its seed (on these tiny corridors the seed is already the best).
Run as ``python -m planner.precompile``; a second run finds everything cached and takes a few
seconds."""
from __future__ import annotations

import time

import numpy as np

from mapping import Map, SparseMap
from mapping.interface import CorridorMap
from planner import RouteProblem, plan_route
from planner.encoding import cartesian_to_spherical, spherical_to_cartesian
from planner.reference.cells import block_min_clearance

#: a 6 x 3 x 3 m box corridor with one block to plan around
_BOUNDS = np.array([[0.0, 0.0, 0.0], [6.0, 3.0, 3.0]])
_BOXES = [{"min": [2.5, 0.0, 0.0], "max": [3.5, 1.8, 3.0]}]
_POINTS = [[0.6, 0.6, 1.5], [3.0, 2.4, 1.5], [5.4, 0.6, 1.5]]


def compile_kernels() -> dict[str, float]:
    """Plan the small corridor on its dense and its sparse map; returns the seconds each took."""
    dense = Map.from_boxes(_BOXES, _BOUNDS, 0.1, name="precompile")
    maps: dict[str, CorridorMap] = {"dense": dense, "sparse": SparseMap.from_dense(dense, np.asarray(_POINTS))}
    took = {}
    for kind, corridor_map in maps.items():
        t0 = time.perf_counter()
        problem = RouteProblem(corridor_map, _POINTS, n_waypoints=4, safety_distance=0.4, uav_radius=0.25,
                               name=f"precompile-{kind}")
        plan_route(problem, population=8, iterations=3, seed=0)
        took[kind] = time.perf_counter() - t0
    block_min_clearance(dense.distance_grid(), dense.resolution, 2)
    population = np.zeros((2, 4, 3))
    cartesian_to_spherical(spherical_to_cartesian(population, np.zeros(3)), np.zeros(3))
    return took


def main() -> None:
    took = compile_kernels()
    print("planner kernels compiled into numba's cache: "
          + ", ".join(f"{kind} map plan {s:.1f} s" for kind, s in took.items()))


if __name__ == "__main__":
    main()
