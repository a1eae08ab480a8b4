"""``CorridorMap``: what every map the product plans on offers its consumers.

Two storages implement it, with no inheritance between them:

- ``mapping.Map``: a dense occupancy grid with a whole-map distance field (the scenes, uploaded
  point clouds and box maps);
- ``mapping.SparseMap``: the occupied voxels and the reachable free space in bricks, distances
  computed per region on demand (a 1 km corridor whose bounding box is too large for a grid).

The planner (leg fields, reference paths), the flight side (waypoint simplification, the floor
under a point for anchoring and landing, acceptance radii, the tracking report's clearance) and
the service (validation, views) use only the names below, so a map kind that lacks one is a type
error (``mypy`` covers mapping, planner and flight), not an ``AttributeError`` in production.

Clearance is one definition for every kind: metres from a point to the nearest obstacle voxel
(an occupied voxel, or free space not reachable from the mission points on a restricted map),
measured centre to centre and less half a voxel; 0 outside the map. ``nearest`` reads the value
of the voxel holding the point (up to half a voxel diagonal off); ``linear`` interpolates
trilinearly between voxel centres. A sparse map caps values at its ``cap`` (at least the safety
distance + 1 m where the planner asks), which changes no cost term and no feasibility verdict.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

from mapping.errors import MapError

if TYPE_CHECKING:
    from mapping.octree import OctreeStats

#: the interpolation modes of ``CorridorMap.clearance``
ClearanceMethod = Literal["nearest", "linear"]
CLEARANCE_METHODS: tuple[str, ...] = ("nearest", "linear")


@dataclass(frozen=True)
class LegField:
    """The clearance field of one leg's region, the way the planner's cost kernel reads it.

    Centre distances (metres, as ``DistanceField.centre_distance``) of the voxels of an index box
    of the map, each capped by its centre's distance to the box's border plus half a voxel
    (leaving the region is like meeting an obstacle). Either ``dense`` ((nx, ny, nz) float32) or
    ``bricks`` ((table, blocks, shape): a table of slots per 8^3 brick, -1 where the brick holds
    no reachable voxel, and the float32 blocks). ``origin``: the box's minimum corner, metres."""

    origin: np.ndarray
    dense: np.ndarray | None = None
    bricks: tuple[np.ndarray, np.ndarray, tuple[int, int, int]] | None = None

    def __post_init__(self) -> None:
        if (self.dense is None) == (self.bricks is None):
            raise ValueError("a LegField holds either a dense grid or bricks")


class CorridorMap(Protocol):
    """A corridor map as its consumers see it (see the module docstring)."""

    name: str
    #: lat (deg), lon (deg), alt (m AMSL) of the map origin, or None
    georef: tuple[float, float, float] | None
    #: points removed as dust when the map was built from a scan (``mapping.loaders.remove_dust``),
    #: None when no filter ran (boxes, a filter turned off, a sparse scene)
    dust_removed: int | None

    @property
    def resolution(self) -> float:
        """Voxel edge, metres."""
        ...

    @property
    def origin(self) -> np.ndarray:
        """(3,) metres: the minimum corner of voxel (0, 0, 0)."""
        ...

    @property
    def shape(self) -> tuple[int, int, int]:
        """Voxels per axis of the map's box."""
        ...

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) metres: the minimum and maximum corner of the map's box."""
        ...

    @property
    def occupied_count(self) -> int:
        ...

    @property
    def restricted(self) -> bool:
        """True when only the free space reachable from the mission points counts as free."""
        ...

    #: the largest margin (metres) of a leg's region around its two ends (inf: no limit)
    leg_margin_cap: float

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Bool per point: inside the map's box."""
        ...

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        """Bool per point: in an occupied voxel (outside the map counts as occupied)."""
        ...

    def clearance(self, points: np.ndarray, method: ClearanceMethod = "nearest") -> np.ndarray:
        """Clearance in metres (see the module docstring) for points of shape (..., 3)."""
        ...

    def floor_below(self, point: np.ndarray) -> float:
        """Height of the floor under ``point``: the top of the highest occupied voxel below it,
        the median over the 3 x 3 columns around it. Raises MapError when the point is outside
        the map or in an obstacle, or there is no floor under it."""
        ...

    def components(self, points: np.ndarray) -> np.ndarray:
        """Free-space component of each point (0: not in reachable free space)."""
        ...

    def for_mission(self, seeds: np.ndarray) -> CorridorMap:
        """The map a mission through ``seeds`` is planned and flown on (restricted to the free
        space the seeds are in). MapError when a seed is outside or in an obstacle."""
        ...

    def distance_grid(self) -> np.ndarray | None:
        """The whole map's centre-distance grid (float32, metres) when the map holds one (dense
        maps), None when distances exist per region only (sparse maps)."""
        ...

    def leg_field(self, lo: np.ndarray, hi: np.ndarray, safety_distance: float) -> LegField:
        """The field of the region [lo, hi] (metres, clipped to the map) for one leg's cost,
        exact at least up to ``safety_distance`` + 1 m."""
        ...

    def occupied_indices(self) -> np.ndarray:
        """(M, 3) int voxel indices of the occupied voxels."""
        ...

    def octree_stats(self) -> OctreeStats | None:
        """The octree's statistics; None for a map not converted to an octree (a sparse map:
        its bounding box is too large)."""
        ...

    def projection(self, axis: int) -> np.ndarray:
        """Occupied voxels per column along ``axis`` (a picture's shade; may be binned)."""
        ...

    def summary(self, with_octree: bool = True, seeds: np.ndarray | None = None) -> dict[str, Any]:
        ...

    def save(self, path: str | Path, with_distance: bool = False) -> Path:
        ...


def checked_georef(georef: Sequence[float] | np.ndarray | None) -> tuple[float, float, float] | None:
    """A map's georeference as three floats, or None when missing or not finite."""
    if georef is None or not np.isfinite(np.asarray(georef, dtype=np.float64)).all():
        return None
    lat, lon, alt = (float(v) for v in georef)
    return lat, lon, alt


def check_method(method: str) -> None:
    if method not in CLEARANCE_METHODS:
        raise ValueError(f"method must be 'nearest' or 'linear', got {method!r}")


def median_floor(tops: list[float], point: np.ndarray) -> float:
    """The floor height from the columns' tops (``CorridorMap.floor_below``'s last step)."""

    if not tops:
        raise MapError(f"no floor under the point {np.round(point, 3).tolist()} in the map")
    return float(np.median(tops))
