"""Maps held by the service: the benchmark scenes registered at start, uploaded point clouds
and box maps. Each map is a ``.npz`` map file (with its distance field) in ``<data>/maps``;
the store row carries its summary so listing maps never loads a grid."""
from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from mapping import Map, MapError
from service.store import Store

MAX_CACHED_MAPS = 6


def map_row_summary(m: Map) -> dict:
    g = m.grid
    return {"bounds": g.bounds.round(6).tolist(), "resolution": g.resolution, "shape": list(g.shape),
            "cells": int(np.prod(g.shape)), "occupied_cells": g.occupied_count, "georef": list(m.georef) if m.georef else None}


class MapRegistry:
    """Loads map files on demand and keeps the last few in memory (the API validates points
    against them; a scene map is ~10 MB with its distance field)."""

    def __init__(self, store: Store, data_dir: Path) -> None:
        self.store = store
        self.dir = Path(data_dir) / "maps"
        self.dir.mkdir(parents=True, exist_ok=True)
        self._cache: OrderedDict[str, Map] = OrderedDict()
        self._lock = threading.Lock()
        self._octree_lock = threading.Lock()
        self._voxels: dict[tuple[str, int], dict] = {}

    # -- registration ---------------------------------------------------------------------
    def register_scenes(self, names: list[str]) -> list[str]:
        """Make sure every scene is a map (``scene1``...), with its mission points. Idempotent:
        a scene already in the store with its file is left alone."""
        from mapping import load_scene

        done = []
        for name in names:
            row = self.store.get_map(name)
            path = self.dir / f"{name}.npz"
            if row and Path(row["path"]).is_file():
                continue
            sc = load_scene(name)
            sc.map.save(path, with_distance=True)
            scene = {"start": sc.start.tolist(), "inspection_points": sc.inspection_points.tolist(),
                     "end": sc.end.tolist(), "safety_distance": sc.safety_distance, "uav_radius": sc.uav_radius,
                     "description": " ".join(sc.description.split())}
            self.store.add_map(name, sc.name, "scene", str(path), map_row_summary(sc.map), scene=scene, replace=True)
            with self._lock:
                self._cache[name] = sc.map
            done.append(name)
        return done

    def add(self, map_id: str, m: Map, kind: str) -> dict:
        path = self.dir / f"{map_id}.npz"
        tmp = self.dir / f"{map_id}.tmp.npz"
        m.save(tmp, with_distance=True)
        tmp.replace(path)
        self.store.add_map(map_id, m.name, kind, str(path), map_row_summary(m))
        with self._lock:
            self._cache[map_id] = m
            self._trim()
        return self.store.get_map(map_id)  # type: ignore[return-value]

    # -- access ---------------------------------------------------------------------------
    def path(self, map_id: str) -> Path | None:
        row = self.store.get_map(map_id)
        return Path(row["path"]) if row else None

    def load(self, map_id: str) -> Map:
        with self._lock:
            m = self._cache.get(map_id)
            if m is not None:
                self._cache.move_to_end(map_id)
                return m
        row = self.store.get_map(map_id)
        if row is None:
            raise KeyError(map_id)
        m = Map.load(row["path"])
        with self._lock:
            self._cache[map_id] = m
            self._trim()
        return m

    def _trim(self) -> None:
        while len(self._cache) > MAX_CACHED_MAPS:
            self._cache.popitem(last=False)

    def octree(self, map_id: str) -> dict:
        """Octree statistics, computed once (about a second for a scene) and stored."""
        row = self.store.get_map(map_id)
        if row and row.get("octree"):
            return row["octree"]
        with self._octree_lock:
            row = self.store.get_map(map_id)
            if row and row.get("octree"):
                return row["octree"]
            st = self.load(map_id).octree_stats().as_dict()
            self.store.set_map_octree(map_id, st)
            return st

    def voxels(self, map_id: str, max_points: int) -> dict:
        """Occupied-voxel centres decimated to at most ``max_points``: one centre per occupied
        ``step^3`` block, the smallest step that fits (for viewers)."""
        key = (map_id, max_points)
        if key in self._voxels:
            return self._voxels[key]
        m = self.load(map_id)
        g = m.grid
        idx = g.occupied_indices()

        def blocks_of(step: int) -> np.ndarray:
            b = idx // step
            dims = np.asarray(g.shape) // step + 1
            key = (b[:, 0] * dims[1] + b[:, 1]) * dims[2] + b[:, 2]  # one int per block: fast unique
            u = np.unique(key)
            return np.stack([u // (dims[1] * dims[2]), (u // dims[2]) % dims[1], u % dims[2]], axis=1)

        # smallest step whose block count fits: grow geometrically, then bisect
        lo, hi, blocks = 0, 1, idx
        while len(blocks) > max_points:
            lo, hi = hi, hi * 2
            blocks = blocks_of(hi)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            b = blocks_of(mid)
            if len(b) <= max_points:
                hi, blocks = mid, b
            else:
                lo = mid
        step = hi
        centres = g.origin + (blocks + 0.5) * step * g.resolution if len(blocks) else np.zeros((0, 3))
        out = {"id": map_id, "total_occupied": int(len(idx)), "count": int(len(blocks)), "step": step,
               "voxel_size": step * g.resolution, "centres": np.round(centres, 4).tolist()}
        if len(self._voxels) > 32:
            self._voxels.clear()
        self._voxels[key] = out
        return out


def check_points_in_free_space(m: Map, points: dict[str, np.ndarray], radius: float) -> None:
    """Raise MapError naming the first point outside the map or closer than ``radius`` to an
    obstacle (the UAV would not fit there)."""
    lo, hi = m.bounds
    for label, p in points.items():
        p = np.asarray(p, float)
        if not m.contains(p[None])[0]:
            raise MapError(f"{label} {np.round(p, 3).tolist()} is outside map {m.name!r} "
                           f"(bounds {np.round(lo, 2).tolist()} .. {np.round(hi, 2).tolist()})")
        c = float(m.clearance(p[None], "linear")[0])
        if m.grid.is_occupied(p[None])[0] or c < radius:
            raise MapError(f"{label} {np.round(p, 3).tolist()} is not in free space: clearance {c:.2f} m "
                           f"to the nearest obstacle, the UAV needs at least {radius:.2f} m")
