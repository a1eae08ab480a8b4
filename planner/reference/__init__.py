"""Reference paths: a deterministic grid planner beside the optimisers.

For each leg (two consecutive fixed points) the reference path is the shortest path found in
the free space eroded by a clearance threshold ``c`` (the safety distance ``l``; or the UAV
radius near an end point, or for the whole leg when the safety-eroded space does not join its
ends, reported per leg as ``clearance_used`` and ``note``). It seeds the plan (``planner.seeding``:
the optimisers start from it, so no plan is worse than it) and its length is reported beside
the plan's: an *upper* bound on the true continuous optimum at that clearance and, after the
any-angle shortcutting, typically within ~1-2 % of it (the tests check it against
hand-computed shortest lengths). It is a lower bound only for paths that keep the full safety
distance, and only up to that residual gap, so an optimiser that cuts into the safety margin
(paying F2) can come out slightly shorter.

How (one module per step):

1. ``cells``: the free coarse cells. The voxel grid is coarsened by an integer factor ``f``
   (automatic: the smallest that keeps at most ~1.5 M coarse cells, so scene 3's 9.9 M-cell grid
   becomes 1.2 M cells); a cell is free when every voxel in it keeps ``c``. Dense (a map's whole
   field or a crop of it) or bricked (a sparse map's leg field).
2. ``search``: exact Dijkstra over the 26-connected graph of those cells, Euclidean weights.
3. ``shortcut``: string pulling and an elastic band make the grid path any-angle; every line of
   sight is an exact per-voxel check (``clearance.segment_min_clearance``).
4. ``paths``: which searches run for a leg (chord, leg region, whole map, relaxed near a tight
   end point, fine grid, UAV radius); ``cache``: one problem's paths per clearance, owned by
   the caller that plans.
"""
from planner.reference.cache import ReferenceCache
from planner.reference.clearance import ClearanceSource, LegClearance, segment_min_clearance
from planner.reference.paths import (
    MAX_COARSE_CELLS,
    MAX_LEG_CELLS,
    NEAR_END_SAFETY_FACTOR,
    auto_coarsen,
    leg_reference,
    problem_reference_paths,
    route_reference_lengths,
    route_reference_paths,
)
from planner.reference.result import LegReference

__all__ = ["ReferenceCache", "ClearanceSource", "LegClearance", "segment_min_clearance", "MAX_COARSE_CELLS",
           "MAX_LEG_CELLS", "NEAR_END_SAFETY_FACTOR", "auto_coarsen", "leg_reference",
           "problem_reference_paths", "route_reference_lengths", "route_reference_paths", "LegReference"]
