"""The checks of a route that need no leg region: the arguments, and the mission's fixed points
against the map (inside it, connected through free space, clear of obstacles by the UAV radius).
``RouteProblem`` runs them first; ``POST /plans`` runs them in the API process before it queues a
plan, which is why they live apart from the cost kernels (``planner.problem``: numba, scipy)."""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from mapping.interface import CorridorMap
from planner.errors import PlanError


def check_route(corridor_map: CorridorMap, fixed_points: npt.ArrayLike, n_waypoints: int = 25, safety_distance: float = 0.5,
                uav_radius: float = 0.25, sample_spacing: float | None = None) -> tuple[np.ndarray, CorridorMap]:
    """Every check of a route that needs no leg region (``POST /plans`` runs it before it
    queues a plan; the job builds the legs): the arguments, and the fixed points against the
    map (``check_mission_points``). Returns (fixed points (K, 3), the map to plan on)."""
    try:
        fp = np.asarray(fixed_points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PlanError(f"fixed points must be a list of [x, y, z] in metres ({exc})") from exc
    if fp.ndim != 2 or fp.shape[1] != 3 or len(fp) < 2:
        raise PlanError(f"fixed points must be at least two [x, y, z] (start and end), got shape {fp.shape}")
    if not np.isfinite(fp).all():
        raise PlanError("fixed points must be finite numbers")
    if not isinstance(n_waypoints, (int, np.integer)) or n_waypoints < 1:
        raise PlanError(f"n_waypoints must be an integer >= 1, got {n_waypoints!r}")
    r, l = float(uav_radius), float(safety_distance)
    if not (math.isfinite(r) and r >= 0):
        raise PlanError(f"uav_radius must be >= 0 metres, got {uav_radius}")
    if not (math.isfinite(l) and l >= r):
        raise PlanError(f"safety_distance must be >= uav_radius ({r} m), got {safety_distance}")
    if sample_spacing is not None and not (math.isfinite(sample_spacing) and sample_spacing > 0):
        raise PlanError(f"sample_spacing must be a positive number of metres, got {sample_spacing}")
    corridor_map = check_mission_points(corridor_map, fp, r)
    names = point_names(len(fp))
    for i in range(len(fp) - 1):
        if np.linalg.norm(fp[i + 1] - fp[i]) < 1e-6:
            raise PlanError(f"{names[i]} and {names[i + 1]} are the same point: a leg needs two distinct ends")
    return fp, corridor_map


def check_clearance(clear: np.ndarray, fp: np.ndarray, names: list[str], r: float) -> None:
    """PlanError naming the first fixed point closer than the UAV radius ``r`` to an obstacle."""
    for k in np.flatnonzero(clear < r):
        raise PlanError(f"{names[k]} {fp[k].round(3).tolist()} is {clear[k]:.2f} m from an obstacle, "
                        f"closer than the UAV radius {r} m (inside or touching an obstacle)")


def check_mission_points(corridor_map: CorridorMap, fp: np.ndarray, uav_radius: float) -> CorridorMap:
    """The checks of a mission's fixed points that need no leg region (``POST /plans`` runs them
    before it queues a plan; ``RouteProblem`` runs them first): inside the map; on a map not yet
    restricted, or one without a whole-map field (which may hold several pieces of free space),
    every leg's ends in one connected piece of free space; and, where the map has a whole-map
    field, clear of obstacles by the UAV radius (a sparse map's clearance is checked on the legs'
    own fields). Returns the map the mission is planned on (``CorridorMap.for_mission``)."""
    fp = np.asarray(fp, dtype=np.float64)
    names = point_names(len(fp))
    for k in np.flatnonzero(~corridor_map.contains(fp)):
        raise PlanError(f"{names[k]} {fp[k].round(3).tolist()} is outside the map "
                        f"(bounds {np.round(corridor_map.bounds, 3).tolist()})")
    if not corridor_map.restricted:
        # A scan leaves the void behind the walls "free"; only the free space the mission
        # points are in counts as free, and every leg's ends must lie in one connected piece of it.
        _check_connected(corridor_map.components(fp), fp, names)
        corridor_map = corridor_map.for_mission(fp)
    if corridor_map.distance_grid() is None:
        _check_connected(corridor_map.components(fp), fp, names)
    else:
        check_clearance(corridor_map.clearance(fp), fp, names, float(uav_radius))
    return corridor_map


def _check_connected(comp: np.ndarray, fp: np.ndarray, names: list[str]) -> None:
    for k in np.flatnonzero(comp == 0):
        raise PlanError(f"{names[k]} {fp[k].round(3).tolist()} is not in the map's free space: it lies in an "
                        "occupied voxel (inside or touching an obstacle) or outside the free space the map was "
                        "restricted to")
    for i in range(len(fp) - 1):
        if comp[i] != comp[i + 1]:
            raise PlanError(f"{names[i]} {fp[i].round(3).tolist()} and {names[i + 1]} {fp[i + 1].round(3).tolist()} "
                            "are not connected through free space (the map has no way between them)")


def point_names(n: int) -> list[str]:
    return ["start"] + [f"inspection point {i}" for i in range(1, n - 1)] + ["end"]
