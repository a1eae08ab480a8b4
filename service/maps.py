"""Maps held by the service: the benchmark scenes registered at start, uploaded point clouds
and box maps. Each map is a ``.npz`` map file (with its distance field) in ``<data>/maps``;
the store row carries its summary so listing maps never loads a grid."""
from __future__ import annotations

import json
import logging
import os
import shutil
import threading
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mapping import Map, MapError, load_scene
from mapping.interface import CorridorMap
from mapping.loaders import load_points
from service.store import Store
from service.workers import worker_map

MAX_CACHED_MAPS = 6

log = logging.getLogger("corridor.maps")


def map_row_summary(m: CorridorMap) -> dict[str, Any]:
    return {"bounds": m.bounds.round(6).tolist(), "resolution": m.resolution, "shape": list(m.shape),
            "cells": int(np.prod(m.shape)), "occupied_cells": m.occupied_count, "georef": list(m.georef) if m.georef else None,
            "dust_points_removed": m.dust_removed}


class MapRegistry:
    """Loads map files on demand and keeps the last few in memory (the API validates points
    against them; a scene map is ~10 MB with its distance field)."""

    def __init__(self, store: Store, data_dir: Path) -> None:
        self.store = store
        self.dir = Path(data_dir) / "maps"
        self.dir.mkdir(parents=True, exist_ok=True)
        self._cache: OrderedDict[str, CorridorMap] = OrderedDict()
        self._lock = threading.Lock()
        self._octree_lock = threading.Lock()
        self._voxels: dict[tuple[str, int], dict[str, Any]] = {}
        self._scene_files: dict[str, Path] = {}  # scene map id -> its file in the scene cache

    # -- registration ---------------------------------------------------------------------
    def register_scenes(self, names: list[str]) -> list[str]:
        """Make sure every scene is a map (``scene1``...), with its mission points. Idempotent:
        a scene already in the store with its file is left alone."""

        done = []
        for name in names:
            row = self.store.get_map(name)
            path = self.dir / f"{name}.npz"
            if row and Path(row["path"]).is_file():
                continue
            sc = load_scene(name)
            tmp = self.dir / f"{name}.tmp.npz"
            octree = None
            if sc.map_file is not None:  # the scene cache's file: no second compression
                shutil.copyfile(sc.map_file, tmp)
                self._scene_files[name] = sc.map_file
                octree = _read_json(_octree_sidecar(sc.map_file))
            else:
                sc.map.save(tmp, with_distance=True)
            tmp.replace(path)
            scene = {"start": sc.start.tolist(), "inspection_points": sc.inspection_points.tolist(),
                     "end": sc.end.tolist(), "safety_distance": sc.safety_distance, "uav_radius": sc.uav_radius,
                     "description": " ".join(sc.description.split())}
            self.store.add_map(name, sc.name, "scene", str(path), map_row_summary(sc.map), scene=scene, replace=True,
                               octree=octree)
            with self._lock:
                self._cache[name] = sc.map
            done.append(name)
        return done

    def add(self, map_id: str, m: CorridorMap, kind: str) -> dict[str, Any]:
        path = self.dir / f"{map_id}.npz"
        save_map_file(m, path)
        self.store.add_map(map_id, m.name, kind, str(path), map_row_summary(m))
        with self._lock:
            self._cache[map_id] = m
            self._trim()
        return self.store.get_map(map_id)  # type: ignore[return-value]  # the row written just above

    # -- access ---------------------------------------------------------------------------
    def path(self, map_id: str) -> Path | None:
        row = self.store.get_map(map_id)
        return Path(row["path"]) if row else None

    def load(self, map_id: str) -> CorridorMap:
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

    def forget(self, map_id: str) -> None:
        with self._lock:
            self._cache.pop(map_id, None)
            for k in [k for k in self._voxels if k[0] == map_id]:
                self._voxels.pop(k, None)

    def _trim(self) -> None:
        while len(self._cache) > MAX_CACHED_MAPS:
            self._cache.popitem(last=False)

    def add_file(self, map_id: str, path: Path, name: str, kind: str, summary: dict[str, Any]) -> dict[str, Any]:
        """Register a map file a worker built (``build_points_map``) without loading it here."""
        self.store.add_map(map_id, name, kind, str(path), summary)
        return self.store.get_map(map_id)  # type: ignore[return-value]  # the row written just above

    def octree(self, map_id: str, run: Callable[..., Any] | None = None) -> dict[str, Any] | None:
        """Octree statistics (None for a map without an octree), computed once and stored. ``run(fn, *args)`` runs the work (the
        worker pool: a 20 M-cell map takes about a minute of CPU, which the API process must
        not spend); without it, here."""
        row = self.store.get_map(map_id)
        if row and row.get("octree"):
            stored: dict[str, Any] = row["octree"]
            return stored
        with self._octree_lock:
            row = self.store.get_map(map_id)
            if row and row.get("octree"):
                computed: dict[str, Any] = row["octree"]  # by another request meanwhile
                return computed
            path = _path_of(row, map_id)
            st = run(octree_stats, path) if run is not None else octree_stats(path)
            if st is None:  # a map without an octree (a sparse map)
                return None
            self.store.set_map_octree(map_id, st)
            if map_id in self._scene_files:  # the next server with a fresh data folder reuses it
                _write_json(_octree_sidecar(self._scene_files[map_id]), st)
            return st

    def voxels(self, map_id: str, max_points: int, run: Callable[..., Any] | None = None) -> dict[str, Any]:
        """Occupied-voxel centres decimated to at most ``max_points`` (for viewers), computed by
        ``run`` (the worker pool) and kept."""
        key = (map_id, max_points)
        if key in self._voxels:
            return self._voxels[key]
        path = _path_of(self.store.get_map(map_id), map_id)
        out = run(decimated_voxels, path, max_points) if run is not None else decimated_voxels(path, max_points)
        out = {"id": map_id, **out}
        if len(self._voxels) > 32:
            self._voxels.clear()
        self._voxels[key] = out
        return out


def _octree_sidecar(scene_file: Path) -> Path:
    """Where a scene's octree statistics are kept beside its cached map file: the file name
    carries the scene's content hash, so the statistics can never belong to another map."""
    return scene_file.with_name(scene_file.name.removesuffix(".npz") + ".octree.json")


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    try:
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(doc))
        tmp.replace(path)
    except OSError as exc:  # a cache: computed again next time
        log.warning("could not keep the octree statistics in %s: %s", path, exc)


def _map_at(path: str) -> CorridorMap:

    return worker_map(str(path))


def _path_of(row: dict[str, Any] | None, map_id: str) -> str:
    """The map file of ``row``; a map deleted since the caller found it is a ``KeyError`` (the
    API's 404), not a TypeError (a 500)."""
    if row is None:
        raise KeyError(f"map {map_id!r} was deleted")
    return str(row["path"])


def octree_stats(path: str) -> dict[str, Any] | None:
    """(worker task) the octree statistics of the map file at ``path`` (None: the map has no octree)."""
    st = _map_at(path).octree_stats()
    return None if st is None else st.as_dict()


def decimated_voxels(path: str, max_points: int) -> dict[str, Any]:
    """(worker task) one centre per occupied ``step^3`` block, the smallest step that fits."""
    g = _map_at(path)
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
    return {"total_occupied": int(len(idx)), "count": int(len(blocks)), "step": step,
            "voxel_size": step * g.resolution, "centres": np.round(centres, 4).tolist()}


def build_points_map(tmp: str, fname: str, fmt: str | None, name: str, resolution: float, max_cells: int,
                     out_path: str, dust_filter: bool = True) -> dict[str, Any]:
    """(worker task) a point-cloud upload -> map file with its distance field at ``out_path``,
    without the scan's dust unless ``dust_filter`` is False; returns the store summary. Errors
    name the upload, never the server's temporary path."""

    tmp_p = Path(tmp)
    try:
        pts = load_points(tmp_p, fmt)
    except MapError as exc:
        raise MapError(str(exc).replace(str(tmp_p), fname).replace(tmp_p.name, fname)) from None
    check_cells(pts.min(axis=0) - resolution, pts.max(axis=0) + resolution, resolution, max_cells, f"file {fname!r}")
    m = Map.from_scan(pts, resolution, name=name, max_cells=max_cells, dust_filter=dust_filter)
    save_map_file(m, Path(out_path))
    return map_row_summary(m)


def build_boxes_map(boxes: list[dict[str, Any]], bounds: ArrayLike, resolution: float, name: str, max_cells: int,
                    out_path: str) -> dict[str, Any]:
    """(worker task) a box map -> map file with its distance field; returns the store summary."""
    b = np.asarray(bounds, float)
    if np.any(b[1] <= b[0]):
        raise MapError(f"bounds: max must be > min on every axis, got {b.tolist()}")
    check_cells(b[0], b[1], resolution, max_cells, "boxes map")
    m = Map.from_boxes(boxes, b, resolution, name=name, max_cells=max_cells)
    save_map_file(m, Path(out_path))
    return map_row_summary(m)


def save_map_file(m: CorridorMap, out: Path) -> None:
    """Write the map file through a temporary name; a write that fails (a full disk) removes
    the half-written file instead of leaving it behind."""
    part = out.with_name(out.stem + ".tmp.npz")
    try:
        m.save(part, with_distance=True)
        part.replace(out)
    except BaseException:
        part.unlink(missing_ok=True)
        raise


class TooManyCells(MapError):
    """The map would need more voxels than the server allows (413)."""


def check_cells(lo: np.ndarray, hi: np.ndarray, res: float, limit: int, what: str) -> None:
    with np.errstate(over="ignore", invalid="ignore"):
        shape = np.maximum(np.ceil((hi - np.floor(lo / res) * res) / res - 1e-9), 1)
        cells = float(np.prod(shape))
    if not np.isfinite(cells) or cells > limit:
        raise TooManyCells(f"{what}: {np.round(hi - lo, 2).tolist()} m at {res} m resolution needs "
                           f"{cells:,.0f} voxels, over the server's limit of {limit:,}; use a coarser "
                           "resolution or crop the cloud")


def check_points_in_free_space(m: CorridorMap, points: dict[str, np.ndarray], radius: float) -> None:
    """Raise MapError naming the first point outside the map or closer than ``radius`` to an
    obstacle (the UAV would not fit there)."""
    lo, hi = m.bounds
    for label, p in points.items():
        p = np.asarray(p, float)
        if not m.contains(p[None])[0]:
            raise MapError(f"{label} {np.round(p, 3).tolist()} is outside map {m.name!r} "
                           f"(bounds {np.round(lo, 2).tolist()} .. {np.round(hi, 2).tolist()})")
        c = float(m.clearance(p[None], "linear")[0])
        if m.is_occupied(p[None])[0] or c < radius:
            raise MapError(f"{label} {np.round(p, 3).tolist()} is not in free space: clearance {c:.2f} m "
                           f"to the nearest obstacle, the UAV needs at least {radius:.2f} m")
