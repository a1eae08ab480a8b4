"""Read point clouds from the files LiDAR tools write (PLY, PCD, XYZ/PTS) and from numpy ``.npy``.

open3d does the parsing of the point-cloud formats; we only check what comes back, because
open3d returns an empty cloud (with a warning on stderr) instead of raising on a bad file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mapping.errors import MapError

POINT_CLOUD_SUFFIXES = {".ply": "ply", ".pcd": "pcd", ".xyz": "xyz", ".pts": "pts",
                        ".xyzn": "xyzn", ".xyzrgb": "xyzrgb", ".npy": "npy"}


def check_points(points: np.ndarray, where: str = "point cloud") -> np.ndarray:
    """Return ``points`` as a float64 (N, 3) array, or raise MapError saying what is wrong."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MapError(f"{where}: expected an N x 3 array of x, y, z, got shape {pts.shape}")
    if not np.issubdtype(pts.dtype, np.number):
        raise MapError(f"{where}: coordinates must be numbers, got dtype {pts.dtype}")
    if len(pts) == 0:
        raise MapError(f"{where}: the point cloud is empty (0 points)")
    pts = pts.astype(np.float64, copy=False)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise MapError(f"{where}: {int(bad.sum())} point(s) have NaN or infinite coordinates "
                       f"(first at row {first}: {pts[first].tolist()})")
    return pts


def load_points(path: str | Path, file_format: str | None = None) -> np.ndarray:
    """Load an (N, 3) float64 array of points in metres from a point-cloud file.

    ``file_format`` overrides the suffix (``ply``, ``pcd``, ``xyz``, ``pts``, ``npy``), for
    uploads whose name says nothing.
    """
    path = Path(path)
    fmt = (file_format or POINT_CLOUD_SUFFIXES.get(path.suffix.lower(), "")).lower().lstrip(".")
    if not fmt:
        raise MapError(f"{path.name}: unknown point-cloud format {path.suffix!r}; "
                       f"use one of {', '.join(sorted(POINT_CLOUD_SUFFIXES))}")
    if not path.is_file():
        raise MapError(f"{path}: no such file")
    if fmt == "npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as exc:  # numpy raises several types for a corrupt file
            raise MapError(f"{path.name}: not a readable .npy array ({exc})") from exc
        return check_points(arr, path.name)
    if fmt in ("xyz", "pts"):
        return check_points(_load_text_xyz(path, fmt), path.name)
    import open3d as o3d

    try:
        cloud = o3d.io.read_point_cloud(str(path), format=fmt)
    except Exception as exc:
        raise MapError(f"{path.name}: open3d could not read it as {fmt} ({exc})") from exc
    pts = np.asarray(cloud.points)
    if len(pts) == 0:
        raise MapError(f"{path.name}: no points could be read as {fmt} "
                       "(empty, truncated or not a point cloud)")
    return check_points(pts, path.name)


def _load_text_xyz(path: Path, fmt: str) -> np.ndarray:
    """XYZ/PTS text: open3d reads these too, but it silently skips bad lines, which would hide
    a corrupt scan; numpy tells us the line. PTS files may start with a point count line."""
    try:
        with open(path, "r", encoding="utf-8", errors="strict") as fh:
            lines = fh.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{path.name}: not a readable text point cloud ({exc})") from exc
    rows = []
    for lineno, line in enumerate(lines, start=1):
        fields = line.replace(",", " ").split()
        if not fields or fields[0].startswith("#"):
            continue
        if fmt == "pts" and len(fields) == 1 and not rows:
            continue  # the optional point-count header
        if len(fields) < 3:
            raise MapError(f"{path.name}: line {lineno} has {len(fields)} value(s), needs x y z")
        try:
            rows.append((float(fields[0]), float(fields[1]), float(fields[2])))
        except ValueError as exc:
            raise MapError(f"{path.name}: line {lineno}: {exc}") from exc
    if not rows:
        raise MapError(f"{path.name}: the point cloud is empty (0 points)")
    return np.asarray(rows, dtype=np.float64)


def save_points(path: str | Path, points: np.ndarray) -> Path:
    """Write points with open3d (PLY/PCD/XYZ/PTS by suffix) or numpy (.npy)."""
    path = Path(path)
    pts = check_points(points, path.name)
    if path.suffix.lower() == ".npy":
        np.save(path, pts)
        return path
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if not o3d.io.write_point_cloud(str(path), cloud, write_ascii=path.suffix.lower() != ".ply"):
        raise MapError(f"{path}: open3d could not write the point cloud")
    return path
