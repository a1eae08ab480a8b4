"""Benchmark corridors: a ``scene.yaml`` describes the tunnel, its fittings and the mission.

A scene's geometry is a union of free-space ``rooms`` (axis-aligned boxes: the tunnel's inner
volume, so junctions and two-level sections are just overlapping rooms) and solid ``obstacles``
(boxes, cylinders along an axis, and staircases). The generator samples the *surfaces* a LiDAR
would see (room walls where they are not inside another room, obstacle skins inside the
rooms), adds Gaussian range noise, writes a binary PLY and voxelises it through the very loader
a user's scan goes through (``mapping.loaders.load_points``). It is deterministic: the scene's
``seed`` fixes the noise.

Built maps are cached as ``.npz`` (with the distance field) under ``$CORRIDOR_CACHE_DIR``
(default ``~/.cache/corridor-planner``), keyed by a hash of the scene file, because the
planner, the tests and the service all load the same three maps over and over.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mapping.corridor_map import Map
from mapping.errors import MapError
from mapping.grid import DEFAULT_MAX_CELLS
from mapping.interface import CorridorMap
from mapping.loaders import load_points, save_points
from mapping.sparse_map import SparseMap


def _scenes_dir() -> Path:
    """Where the benchmark scenes live: ``$CORRIDOR_SCENES_DIR`` if set; else the copy an
    installed package carries (``mapping/scene_files``, written by setup.py's build step); else
    the checkout's ``missions/scenes`` (editable installs and running from the repository)."""
    env = os.environ.get("CORRIDOR_SCENES_DIR")
    if env:
        return Path(env).expanduser()
    packaged = Path(__file__).resolve().parent / "scene_files"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / "missions" / "scenes"


SCENES_DIR = _scenes_dir()
GENERATOR_VERSION = "2"


@dataclass
class Scene:
    name: str
    description: str
    map: CorridorMap
    start: np.ndarray  # (3,) metres ENU
    inspection_points: np.ndarray  # (K, 3), in visiting order
    end: np.ndarray  # (3,)
    safety_distance: float  # metres (the paper's l)
    uav_radius: float
    resolution: float
    path: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: the cache file the map was read from (``Map.save`` with its distance field), if any: the
    #: service copies it instead of compressing the same arrays again at every start
    map_file: Path | None = None

    @property
    def fixed_points(self) -> np.ndarray:
        """(K + 2, 3): start, inspection points, end."""
        return np.vstack([self.start, self.inspection_points, self.end])

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description,
                "start": self.start.tolist(), "inspection_points": self.inspection_points.tolist(),
                "end": self.end.tolist(), "safety_distance": self.safety_distance,
                "uav_radius": self.uav_radius, "resolution": self.resolution}


def scene_names() -> list[str]:
    return sorted(p.parent.name for p in SCENES_DIR.glob("*/scene.yaml"))


def resolve_scene_path(ref: str | Path) -> Path | None:
    """``scene1``, ``missions/scenes/scene1`` or ``.../scene.yaml`` -> the yaml; None if not a scene."""
    p = Path(ref)
    for cand in (p / "scene.yaml" if p.is_dir() else p, SCENES_DIR / str(ref) / "scene.yaml"):
        if cand.is_file() and cand.suffix in (".yaml", ".yml"):
            return cand
    return None


def load_scene(ref: str | Path, resolution: float | None = None, *, use_cache: bool = True) -> Scene:
    path = resolve_scene_path(ref)
    if path is None:
        raise MapError(f"{ref}: not a scene (expected a folder with scene.yaml, or one of {scene_names()})")
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise MapError(f"{path}: invalid YAML ({exc})") from exc
    res = float(resolution or spec.get("resolution", 0.1))
    map_file = _cache_file(path, spec, res) if use_cache else None
    m = _cached_map(map_file, spec, res) if map_file is not None else build_scene_map(spec, res)
    if not m.restricted:  # restrict even when the cache is bypassed
        m = m.for_mission(_fixed_points(spec))
    sc = Scene(name=spec["name"], description=spec.get("description", ""), map=m,
               start=np.asarray(spec["start"], float), end=np.asarray(spec["end"], float),
               inspection_points=np.asarray(spec["inspection_points"], float).reshape(-1, 3),
               safety_distance=float(spec["safety_distance"]), uav_radius=float(spec.get("uav_radius", 0.25)),
               resolution=res, path=path, extra={k: v for k, v in spec.items() if k in ("georef",)},
               map_file=map_file if map_file is not None and map_file.is_file() else None)
    return sc


def _fixed_points(spec: dict[str, Any]) -> np.ndarray:
    return np.vstack([spec["start"], np.asarray(spec["inspection_points"], float).reshape(-1, 3), spec["end"]])


def _cache_dir() -> Path:
    d = Path(os.environ.get("CORRIDOR_CACHE_DIR", Path.home() / ".cache" / "corridor-planner"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def _cache_file(path: Path, spec: dict[str, Any], res: float) -> Path:
    key = hashlib.sha256(path.read_bytes() + f"|{res}|{GENERATOR_VERSION}".encode()).hexdigest()[:16]
    return _cache_dir() / f"{spec['name']}-{key}.npz"


def _cached_map(f: Path, spec: dict[str, Any], res: float) -> CorridorMap:
    """The scene's map from its cache file ``f``, built (and cached, PLY beside it) if missing."""
    if f.exists():
        try:
            return Map.load(f)
        except MapError:
            f.unlink(missing_ok=True)
    m = build_scene_map(spec, res, cloud_path=f.with_suffix(".ply"))
    m = m.for_mission(_fixed_points(spec))
    tmp = f.with_suffix(".tmp.npz")
    m.save(tmp, with_distance=True)
    os.replace(tmp, f)
    return m


def build_scene_map(spec: dict[str, Any], resolution: float, cloud_path: Path | None = None) -> CorridorMap:
    """Sample the scene's surfaces, write them as PLY, load that PLY and voxelise it."""
    pts = sample_scene_cloud(spec)
    if cloud_path is None:

        cloud_path = Path(tempfile.mkdtemp()) / f"{spec['name']}.ply"
    save_points(cloud_path, pts)
    cloud = load_points(cloud_path)
    rooms = _rooms(spec)
    lo = rooms[:, 0].min(axis=0) - 0.5
    hi = rooms[:, 1].max(axis=0) + 0.5
    georef = tuple(spec["georef"]) if spec.get("georef") else None
    if _box_cells(lo, hi, resolution) > DEFAULT_MAX_CELLS:
        # a corridor whose bounding box is too large for a dense grid (the 1 km scenes with
        # bends): stored sparsely, restricted to the free space the mission points are in
        return SparseMap.from_points(cloud, resolution, seeds=_fixed_points(spec), name=spec["name"],
                                     bounds=np.stack([lo, hi]), georef=georef)
    return Map.from_points(cloud, resolution, name=spec["name"], bounds=np.stack([lo, hi]), georef=georef)


def _box_cells(lo: np.ndarray, hi: np.ndarray, res: float) -> int:
    origin = np.floor(lo / res) * res
    return int(np.prod(np.maximum(np.ceil((hi - origin) / res - 1e-9), 1)))


def scene_cloud_path(ref: str | Path, resolution: float | None = None) -> Path:
    """Path of the generated PLY of a scene (built if needed): the service serves it."""
    path = resolve_scene_path(ref)
    if path is None:
        raise MapError(f"{ref}: not a scene")
    spec = yaml.safe_load(path.read_text())
    res = float(resolution or spec.get("resolution", 0.1))
    ply = _cache_file(path, spec, res).with_suffix(".ply")
    if not ply.exists():
        save_points(ply, sample_scene_cloud(spec))
    return ply


# ---------------------------------------------------------------------------------------------
# Surface sampling


def _rooms(spec: dict[str, Any]) -> np.ndarray:
    return np.asarray([[r["min"], r["max"]] for r in spec["geometry"]["rooms"]], dtype=np.float64)


def _grid_on_rect(u0: float, u1: float, v0: float, v1: float, h: float,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Jittered grid of (u, v) over a rectangle with spacing h (what a scanner sweep gives)."""
    nu = max(int(np.ceil((u1 - u0) / h)), 1)
    nv = max(int(np.ceil((v1 - v0) / h)), 1)
    uu, vv = np.meshgrid((np.arange(nu) + 0.5) / nu, (np.arange(nv) + 0.5) / nv, indexing="ij")
    uu = uu.ravel() + rng.uniform(-0.3, 0.3, uu.size) / nu
    vv = vv.ravel() + rng.uniform(-0.3, 0.3, vv.size) / nv
    return u0 + np.clip(uu, 0, 1) * (u1 - u0), v0 + np.clip(vv, 0, 1) * (v1 - v0)


def _box_faces(lo: np.ndarray, hi: np.ndarray, h: float, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Points and outward normals on the six faces of a box."""
    out = []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        u, v = _grid_on_rect(lo[a], hi[a], lo[b], hi[b], h, rng)
        for side, val in ((-1, lo[axis]), (1, hi[axis])):
            p = np.empty((u.size, 3))
            p[:, a], p[:, b], p[:, axis] = u, v, val
            n = np.zeros_like(p)
            n[:, axis] = side
            out.append((p, n))
    return out


def _cylinder_surface(ob: dict[str, Any], h: float, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    axis = "xyz".index(ob["axis"])
    a, b = [i for i in range(3) if i != axis]
    c = np.asarray(ob["centre"], float)  # the two coordinates off the axis
    r = float(ob["radius"])
    s0, s1 = ob["span"]
    t, s = _grid_on_rect(0, 2 * np.pi, s0, s1, h / max(r, 1e-3), rng)
    # the angular spacing h/r makes the arc spacing ~h; recompute s spacing with h
    t, s = _grid_on_rect(0, 2 * np.pi * r, s0, s1, h, rng)
    ang = t / r
    p = np.empty((t.size, 3))
    p[:, axis] = s
    p[:, a] = c[0] + r * np.cos(ang)
    p[:, b] = c[1] + r * np.sin(ang)
    n = np.zeros_like(p)
    n[:, a], n[:, b] = np.cos(ang), np.sin(ang)
    return [(p, n)]


def _stair_boxes(ob: dict[str, Any]) -> list[tuple[np.ndarray, np.ndarray]]:
    """A straight staircase as solid step boxes: ``along`` axis x or y, from ``start`` to ``end``
    (metres on that axis), steps of ``rise`` going from ``top`` down to ``bottom``."""
    axis = "xyz".index(ob["along"])
    other = 1 - axis if axis < 2 else 0
    s0, s1 = ob["start"], ob["end"]
    top, bottom = ob["top"], ob["bottom"]
    n = int(ob["steps"])
    w0, w1 = ob["width"]
    boxes = []
    for i in range(n):
        lo = np.zeros(3)
        hi = np.zeros(3)
        a0 = s0 + (s1 - s0) * i / n
        a1 = s0 + (s1 - s0) * (i + 1) / n
        lo[axis], hi[axis] = min(a0, a1), max(a0, a1)
        lo[other], hi[other] = w0, w1
        lo[2] = bottom
        hi[2] = top - (top - bottom) * i / n
        boxes.append((lo, hi))
    return boxes


def obstacle_boxes(spec: dict[str, Any]) -> list[tuple[np.ndarray, np.ndarray]]:
    """All solid boxes of the scene (boxes and stair steps), for tests and pictures."""
    out = []
    for ob in spec["geometry"].get("obstacles", []):
        if ob["type"] == "box":
            out.append((np.asarray(ob["min"], float), np.asarray(ob["max"], float)))
        elif ob["type"] == "stairs":
            out.extend(_stair_boxes(ob))
    return out


def sample_scene_cloud(spec: dict[str, Any]) -> np.ndarray:
    g = spec["geometry"]
    rng = np.random.default_rng(int(g.get("seed", 0)))
    h = float(g.get("point_spacing", 0.05))
    noise = float(g.get("noise_std", 0.01))
    rooms = _rooms(spec)
    eps = 1e-6

    def strictly_inside_rooms(p: np.ndarray, skip: int | None = None) -> np.ndarray:
        inside = np.zeros(len(p), bool)
        for i, (lo, hi) in enumerate(rooms):
            if i == skip:
                continue
            inside |= np.all((p > lo + eps) & (p < hi - eps), axis=1)
        return inside

    def in_any_room(p: np.ndarray) -> np.ndarray:
        inside = np.zeros(len(p), bool)
        for lo, hi in rooms:
            inside |= np.all((p >= lo - eps) & (p <= hi + eps), axis=1)
        return inside

    chunks = []
    for i, (lo, hi) in enumerate(rooms):  # walls: a room face not inside another room
        for p, n in _box_faces(lo, hi, h, rng):
            keep = ~strictly_inside_rooms(p, skip=i)
            chunks.append((p[keep], n[keep]))
    solid_boxes = []
    for ob in g.get("obstacles", []):
        kind = ob["type"]
        if kind == "box":
            solid_boxes.append((np.asarray(ob["min"], float), np.asarray(ob["max"], float)))
        elif kind == "stairs":
            solid_boxes.extend(_stair_boxes(ob))
        elif kind == "cylinder":
            for p, n in _cylinder_surface(ob, h, rng):
                keep = in_any_room(p)
                chunks.append((p[keep], n[keep]))
        else:
            raise MapError(f"scene {spec.get('name')}: unknown obstacle type {kind!r}")
    for lo, hi in solid_boxes:
        for p, n in _box_faces(lo, hi, h, rng):
            keep = in_any_room(p)
            chunks.append((p[keep], n[keep]))
    pts = np.vstack([c[0] for c in chunks])
    nrm = np.vstack([c[1] for c in chunks])
    # range noise mostly along the surface normal, a little in-plane (beam footprint)
    pts = pts + nrm * rng.normal(0, noise, (len(pts), 1)) + rng.normal(0, noise * 0.3, pts.shape)
    result: np.ndarray = pts
    return result
