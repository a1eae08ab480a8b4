"""``Map``: one corridor map = occupancy grid + octree + distance field, with a file format.

File format (``.npz``, numpy's zip of arrays, readable without this package):

- ``format``: the string ``corridor-map/1``
- ``occupied_bits``: ``numpy.packbits`` of the C-ordered bool grid
- ``shape`` (3,) int64, ``origin`` (3,) float64 metres (ENU), ``resolution`` () float64 metres
- ``georef`` (3,) float64: lat (deg), lon (deg), alt (m AMSL) of the origin, or NaN if none
- ``name`` str
- ``distance`` (optional) float32 grid of ``DistanceField.centre_distance`` (a cache)
- ``reachable_bits`` (optional) ``numpy.packbits`` of the reachable-free-space mask (see
  ``Map.restricted_to``)
- ``outside_bits`` (optional) ``numpy.packbits`` of the free voxels outside the scanned
  surfaces (``mapping.enclosure``; maps built from a scan)
- ``dust_removed`` (optional) int: points the dust filter took out of the scan
  (``mapping.loaders.remove_dust``)

The octree is not stored: it is rebuilt from the grid exactly (``Map.octree``); ``save_octree``
writes open3d's own octree file for users who want it.
"""
from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mapping.distance import DistanceField
from mapping.enclosure import enclosed
from mapping.errors import MapError
from mapping.grid import DEFAULT_MAX_CELLS, DEFAULT_RESOLUTION, OccupancyGrid, OnGrid, voxelize
from mapping.interface import ClearanceMethod, CorridorMap, LegField, median_floor
from mapping.interface import checked_georef as _georef
from mapping.loaders import load_points, remove_dust
from mapping.octree import OctreeStats, build_octree, octree_stats

if TYPE_CHECKING:
    import open3d as o3d

FORMAT = "corridor-map/1"
#: readers of other map file formats, by their ``format`` string; ``mapping.sparse_map``
#: registers ``corridor-map-sparse/1`` (so this module need not import it)
FORMAT_READERS: dict[str, Callable[..., CorridorMap]] = {}


class Map(OnGrid):
    """A dense corridor map (implements ``mapping.interface.CorridorMap``). Cheap to construct;
    the octree and distance field are built on first use."""

    grid: OccupancyGrid

    #: a dense map's leg regions grow with the leg (``CorridorMap.leg_margin_cap``)
    leg_margin_cap: float = float("inf")

    def __init__(self, grid: OccupancyGrid, name: str = "map",
                 georef: tuple[float, float, float] | None = None,
                 distance: DistanceField | None = None,
                 reachable: np.ndarray | None = None, dust_removed: int | None = None,
                 outside: np.ndarray | None = None) -> None:
        self.grid = grid
        self.name = name
        #: None, or a bool grid of the free voxels outside what a scan enclosed (behind its
        #: walls, beyond its open ends; ``mapping.enclosure``): never free space to plan in
        self.outside = None if outside is None else np.ascontiguousarray(outside, dtype=bool)
        #: points the dust filter removed from the scan this map was built from (None: no
        #: scan, or the filter was off)
        self.dust_removed = dust_removed
        #: None, or a bool grid of the free voxels a vehicle can reach from the mission points;
        #: the rest (the void behind a scanned wall, which a surface scan leaves "free") is
        #: treated as an obstacle by the distance field.
        self.reachable = None if reachable is None else np.ascontiguousarray(reachable, dtype=bool)
        self.georef: tuple[float, float, float] | None = _georef(georef)
        if distance is not None:
            self.__dict__["distance"] = distance

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_points(cls, points: np.ndarray, resolution: float = DEFAULT_RESOLUTION, *,
                    name: str = "map", padding: float | None = None,
                    bounds: np.ndarray | None = None, max_cells: int = DEFAULT_MAX_CELLS,
                    georef: tuple[float, float, float] | None = None) -> Map:
        return cls(voxelize(points, resolution, padding=padding, bounds=bounds, max_cells=max_cells),
                   name=name, georef=georef)

    @classmethod
    def from_scan(cls, points: np.ndarray, resolution: float = DEFAULT_RESOLUTION, *,
                  name: str = "scan", max_cells: int = DEFAULT_MAX_CELLS, dust_filter: bool = True,
                  georef: tuple[float, float, float] | None = None) -> Map:
        """A map of a LiDAR scan: without its dust (``mapping.loaders.remove_dust``) unless
        ``dust_filter`` is False, and with the free space outside the scanned surfaces marked
        ``outside`` (``mapping.enclosure``), so that no path leaves the scan through a wall gap,
        a hole or an open end."""
        removed = None
        if dust_filter:
            points, removed = remove_dust(points)
        m = cls.from_points(points, resolution, name=name, max_cells=max_cells, georef=georef)
        m.dust_removed = removed
        m.outside = ~m.grid.occupied & ~enclosed(m.grid.occupied)
        return m

    @classmethod
    def from_file(cls, path: str | Path, resolution: float = DEFAULT_RESOLUTION, *,
                  file_format: str | None = None, max_cells: int = DEFAULT_MAX_CELLS,
                  dust_filter: bool = True, **kw: Any) -> CorridorMap:
        """A saved map (``.npz``) or a point cloud (PLY, PCD, XYZ, PTS, NPY) voxelised at
        ``resolution`` as a scan (``from_scan``: dust filtered unless ``dust_filter`` is False,
        the space outside the scan not free)."""
        path = Path(path)
        if path.suffix.lower() == ".npz" and file_format is None:
            return cls.load(path)
        pts = load_points(path, file_format)
        return cls.from_scan(pts, resolution, name=kw.pop("name", path.stem), max_cells=max_cells,
                             dust_filter=dust_filter, **kw)

    @classmethod
    def from_boxes(cls, boxes: list[dict[str, Any]] | np.ndarray, bounds: np.ndarray,
                   resolution: float = DEFAULT_RESOLUTION, *, name: str = "boxes",
                   max_cells: int = DEFAULT_MAX_CELLS) -> Map:
        """Map from axis-aligned solid boxes: each ``{"min": [x,y,z], "max": [x,y,z]}`` or a
        (B, 2, 3) array, inside ``bounds`` ((2, 3) metres). A voxel is occupied if its centre
        lies in a box."""
        b = np.asarray(bounds, dtype=np.float64)
        if b.shape != (2, 3) or not np.isfinite(b).all() or np.any(b[1] <= b[0]):
            raise MapError(f"bounds must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] with max > min, got {np.asarray(bounds).tolist()}")
        res = float(resolution)
        # Reuse voxelize's checks and sizing with the two bound corners as the "cloud".
        grid = voxelize(b, res, bounds=b, max_cells=max_cells)
        grid.occupied[:] = False
        arr = _boxes_array(boxes)
        centres_axes = [grid.origin[a] + (np.arange(grid.shape[a]) + 0.5) * res for a in range(3)]
        for lo, hi in arr:
            sl = []
            for a in range(3):
                c = centres_axes[a]
                sl.append(slice(int(np.searchsorted(c, lo[a], "left")), int(np.searchsorted(c, hi[a], "right"))))
            grid.occupied[tuple(sl)] = True
        return cls(grid, name=name)

    # -- derived structures -------------------------------------------------------------
    @cached_property
    def distance(self) -> DistanceField:
        blocked = ~self.reachable if self.reachable is not None else self.outside
        return DistanceField(self.grid, blocked=blocked)

    @property
    def _free(self) -> np.ndarray:
        """The free voxels: reachable ones if restricted, else the unoccupied ones the scan (if
        any) enclosed."""
        if self.reachable is not None:
            return self.reachable
        return ~self.grid.occupied if self.outside is None else ~self.grid.occupied & ~self.outside

    def restricted_to(self, seeds: np.ndarray) -> Map:
        """The same map with only the free space face-connected to ``seeds`` counted as free.

        A LiDAR sees surfaces, so the rock behind a corridor wall voxelises as free space with
        metres of "clearance"; a planner whose straight chord crosses two walls would then see
        a short cut through it. Unknown space is not safe: here it becomes an obstacle for the
        distance field (the occupancy grid and octree stay as scanned). Raises MapError if a
        seed is outside the map or in an occupied voxel.
        """
        seeds = np.asarray(seeds, dtype=np.float64).reshape(-1, 3)
        inside = self.grid.contains(seeds)
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            raise MapError(f"point {i} {seeds[i].round(3).tolist()} is outside the map bounds {self.bounds.round(3).tolist()}")
        occ = self.grid.is_occupied(seeds)
        if occ.any():
            i = int(np.flatnonzero(occ)[0])
            raise MapError(f"point {i} {seeds[i].round(3).tolist()} lies in an occupied voxel")
        if self.outside is not None:
            out = self.outside[tuple(self.grid.world_to_index(seeds).T)]
            for i in np.flatnonzero(out)[:1]:
                raise MapError(f"point {int(i)} {seeds[i].round(3).tolist()} lies outside the scanned space "
                               "(behind a wall or beyond an open end of the scan)")
        labels = self._free_labels
        idx = self.grid.world_to_index(seeds)
        keep = tuple(sorted({int(v) for v in labels[tuple(idx.T)]} - {0}))
        cache = self.__dict__.setdefault("_restricted", {})
        if keep not in cache:  # the same components -> the same map (and its distance field)
            cache[keep] = Map(self.grid, name=self.name, georef=self.georef,
                              reachable=np.isin(labels, np.asarray(keep, dtype=labels.dtype)),
                              dust_removed=self.dust_removed)
        result: Map = cache[keep]
        return result

    def for_mission(self, seeds: np.ndarray) -> Map:
        """The map a mission through ``seeds`` is planned on: this one if it is already
        restricted (scenes are), else ``restricted_to(seeds)``."""
        return self if self.reachable is not None else self.restricted_to(seeds)

    def components(self, points: np.ndarray) -> np.ndarray:
        """Label of the free-space component each point is in (0: an occupied voxel)."""
        result: np.ndarray = self._free_labels[tuple(self.grid.world_to_index(np.asarray(points, dtype=np.float64).reshape(-1, 3)).T)]
        return result

    @cached_property
    def _free_labels(self) -> np.ndarray:
        """Face-connected components of the free space (0 = not free), computed once."""
        from scipy import ndimage  # lazy: scipy (~0.4 s) where a grid is computed, not to load a map

        result: np.ndarray = ndimage.label(self._free)[0]
        return result

    @cached_property
    def octree(self) -> o3d.geometry.Octree:
        return build_octree(self.grid)

    def octree_stats(self) -> OctreeStats:
        return octree_stats(self.octree)

    # -- queries used by the planner and the flight report (mapping.interface.CorridorMap) ---
    @property
    def restricted(self) -> bool:
        return self.reachable is not None

    def clearance(self, points: np.ndarray, method: ClearanceMethod = "nearest") -> np.ndarray:
        """Metres from each point to the nearest occupied voxel; 0 outside the map."""
        return self.distance.clearance(points, method)

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        return self.grid.is_occupied(points)

    def floor_below(self, point: np.ndarray) -> float:
        g = self.grid
        p = np.asarray(point, dtype=np.float64).reshape(3)
        if not bool(g.contains(p[None])[0]):
            raise MapError(f"point {p.round(3).tolist()} lies outside the map bounds {g.bounds.round(3).tolist()}")
        i, j, k = (int(v) for v in g.world_to_index(p[None])[0])
        if g.occupied[i, j, k]:
            raise MapError(f"point {p.round(3).tolist()} lies inside an obstacle")
        nx, ny, _ = g.shape
        tops = []
        for a in range(max(i - 1, 0), min(i + 2, nx)):
            for b in range(max(j - 1, 0), min(j + 2, ny)):
                occ = np.flatnonzero(g.occupied[a, b, :k])
                if occ.size:
                    tops.append(float(g.origin[2] + (occ[-1] + 1) * g.resolution))
        return median_floor(tops, p)

    def distance_grid(self) -> np.ndarray:
        return self.distance.centre_distance

    def leg_field(self, lo: np.ndarray, hi: np.ndarray, safety_distance: float = 0.0) -> LegField:  # noqa: ARG002 (the interface's signature)
        """The region's ``DistanceField.centre_distance`` (whole voxels covering [lo, hi], clipped
        to the map), capped by each voxel centre's distance to the region's border, so that
        leaving the region is like meeting an obstacle (unknown space is not safe) and the cost
        kernel's skip-ahead never crosses the border. Exact everywhere (``safety_distance`` is
        the sparse map's cap; a dense field has none)."""
        g = self.grid
        shape = np.asarray(g.shape)
        i0 = np.clip(np.floor((np.asarray(lo) - g.origin) / g.resolution + 1e-9).astype(np.int64), 0, shape)
        i1 = np.clip(np.ceil((np.asarray(hi) - g.origin) / g.resolution - 1e-9).astype(np.int64), 0, shape)
        i1 = np.maximum(i1, i0 + 1)
        f = np.array(self.distance.centre_distance[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]], dtype=np.float32)
        res = g.resolution
        for ax in range(3):
            n = f.shape[ax]
            k = np.arange(n)
            border = (np.minimum(k, n - 1 - k) + 1.0) * res  # centre -> border plus the half voxel clearance() removes
            sh = [1, 1, 1]
            sh[ax] = n
            np.minimum(f, border.reshape(sh).astype(np.float32), out=f)
        return LegField(g.origin + i0 * res, dense=f)

    def projection(self, axis: int) -> np.ndarray:
        result: np.ndarray = self.grid.occupied.sum(axis=axis)
        return result

    def occupied_indices(self) -> np.ndarray:
        return self.grid.occupied_indices()

    # -- summary ------------------------------------------------------------------------
    def free_space(self, seeds: np.ndarray | None = None) -> np.ndarray:
        """Bool grid of free voxels; with ``seeds`` ((K, 3) metres) only the free voxels
        face-connected to a seed: the corridor's inside, not the void behind its walls."""
        free = self._free
        if seeds is None:
            return free
        labels = self._free_labels
        seeds = np.asarray(seeds, dtype=np.float64).reshape(-1, 3)
        idx = self.grid.world_to_index(seeds[self.grid.contains(seeds)])
        keep = np.unique(labels[tuple(idx.T)])
        return np.isin(labels, keep[keep > 0])

    def summary(self, with_octree: bool = True, seeds: np.ndarray | None = None) -> dict[str, Any]:
        """Figures for people and the API; clearance statistics over the free space reachable
        from ``seeds`` (e.g. the mission points) when given, else over all free voxels."""
        g = self.grid
        free = self.free_space(seeds)
        clear = self.distance.centre_distance[free] - 0.5 * g.resolution if free.any() else np.zeros(1)
        out = {
            "name": self.name,
            "bounds_m": g.bounds.round(4).tolist(),
            "resolution_m": g.resolution,
            "shape": list(g.shape),
            "cells": int(np.prod(g.shape)),
            "occupied_cells": g.occupied_count,
            "memory_bytes": {"grid_bool": g.nbytes, "grid_packed": int(np.ceil(g.occupied.size / 8)),
                             "distance_field": self.distance.nbytes},
            "free_clearance_m": {"max": float(clear.max()), "mean": float(clear.mean()),
                                 "p50": float(np.percentile(clear, 50)),
                                 "free_cells": int(free.sum()),
                                 "over": "free space reachable from the mission points" if seeds is not None else "all free voxels"},
            "georef": list(self.georef) if self.georef else None,
            "dust_points_removed": self.dust_removed,
        }
        if with_octree:
            st = self.octree_stats()
            out["octree"] = st.as_dict()
            out["memory_bytes"]["octree_estimated"] = st.estimated_bytes
        return out

    # -- files --------------------------------------------------------------------------
    def save(self, path: str | Path, with_distance: bool = False) -> Path:
        path = Path(path)
        g = self.grid
        arrays = {"format": np.array(FORMAT), "occupied_bits": np.packbits(g.occupied.ravel()),
                      "shape": np.asarray(g.shape, dtype=np.int64), "origin": g.origin,
                      "resolution": np.float64(g.resolution), "name": np.array(self.name),
                      "georef": np.asarray(self.georef if self.georef else (np.nan,) * 3, dtype=np.float64)}
        if with_distance:
            arrays["distance"] = self.distance.centre_distance
        if self.reachable is not None:
            arrays["reachable_bits"] = np.packbits(self.reachable.ravel())
        if self.outside is not None:
            arrays["outside_bits"] = np.packbits(self.outside.ravel())
        if self.dust_removed is not None:
            arrays["dust_removed"] = np.int64(self.dust_removed)
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> CorridorMap:
        """A map file of any kind: the dense format, or one registered in ``FORMAT_READERS``."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                if "format" in z and str(z["format"]) in FORMAT_READERS:  # e.g. the sparse format
                    return FORMAT_READERS[str(z["format"])](z, path)
                if "format" not in z or str(z["format"]) != FORMAT:
                    raise MapError(f"{path.name}: not a corridor map file (expected format {FORMAT})")
                shape = tuple(int(s) for s in z["shape"])
                occ = np.unpackbits(z["occupied_bits"], count=int(np.prod(shape))).astype(bool).reshape(shape)
                grid = OccupancyGrid(occ, z["origin"], float(z["resolution"]))
                dist = DistanceField(grid, z["distance"]) if "distance" in z else None
                reach = None
                if "reachable_bits" in z:
                    reach = np.unpackbits(z["reachable_bits"], count=occ.size).astype(bool).reshape(shape)
                dust = int(z["dust_removed"]) if "dust_removed" in z else None
                outside = None
                if "outside_bits" in z:
                    outside = np.unpackbits(z["outside_bits"], count=occ.size).astype(bool).reshape(shape)
                return cls(grid, name=str(z["name"]), georef=tuple(z["georef"]), distance=dist, reachable=reach,
                           dust_removed=dust, outside=outside)
        except MapError:
            raise
        except Exception as exc:
            raise MapError(f"{path.name}: cannot read map file ({exc})") from exc

    def save_octree(self, path: str | Path) -> Path:
        """open3d's own octree file (JSON; large: about 400 bytes per occupied voxel)."""
        import open3d as o3d  # lazy: open3d takes ~1 s to import; only octree and point-file paths need it

        if not o3d.io.write_octree(str(path), self.octree):  # type: ignore[arg-type]
            raise MapError(f"{path}: open3d could not write the octree")
        return Path(path)


def _boxes_array(boxes: list[dict[str, Any]] | np.ndarray) -> np.ndarray:
    if isinstance(boxes, np.ndarray):
        arr = boxes.astype(np.float64)
    else:
        try:
            arr = np.asarray([[b["min"], b["max"]] for b in boxes], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise MapError(f"boxes must be a list of {{'min': [x, y, z], 'max': [x, y, z]}} ({exc})") from exc
    if arr.ndim != 3 or arr.shape[1:] != (2, 3):
        raise MapError(f"boxes must have shape (B, 2, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise MapError("boxes: coordinates must be finite numbers")
    bad = np.flatnonzero(np.any(arr[:, 1] < arr[:, 0], axis=1))
    if len(bad):
        raise MapError(f"boxes[{int(bad[0])}]: max must be >= min on every axis, got {arr[bad[0]].tolist()}")
    return arr
