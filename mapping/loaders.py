"""Read point clouds from the files LiDAR tools write (PLY, PCD, XYZ/PTS) and from numpy ``.npy``.

open3d does the parsing of the point-cloud formats; we only check what comes back, because
open3d returns an empty cloud (with a warning on stderr) instead of raising on a bad file.
"""
from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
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
    if not np.issubdtype(pts.dtype, np.number) or np.iscomplexobj(pts):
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
    expected = check_ply_size(path) if fmt == "ply" else check_pcd_size(path) if fmt == "pcd" else None
    import open3d as o3d  # lazy: open3d takes ~1 s to import; only octree and point-file paths need it

    try:
        cloud = o3d.io.read_point_cloud(path, format=fmt)
    except Exception as exc:
        raise MapError(f"{path.name}: open3d could not read it as {fmt} ({exc})") from exc
    pts = np.asarray(cloud.points)
    if len(pts) == 0:
        raise MapError(f"{path.name}: no points could be read as {fmt} "
                       "(empty, truncated or not a point cloud)")
    if expected is not None and len(pts) != expected:
        raise MapError(f"{path.name}: the header says {expected} {'vertices' if fmt == 'ply' else 'points'}, "
                       f"{len(pts)} could be read (truncated?)")
    return check_points(pts, path.name)


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


@dataclass
class _PlyElement:
    """One ``element`` line of a PLY header and the fixed-size properties after it."""

    name: str
    count: int
    row_bytes: int = 0


def check_ply_size(path: Path) -> int | None:
    """The vertex count a PLY header declares, after checking the body can hold it: open3d
    reads a truncated binary PLY without complaint and returns the vertices it got, so a cut
    upload would become a map with half its obstacles. Returns None if the header cannot be
    read (open3d then reports the file)."""
    header = _read_header(path, b"ply", b"end_header")
    if header is None:
        return None
    lines, body_start = header
    fmt, fixed = "", True
    elements: list[_PlyElement] = []
    for ln in lines:
        f = ln.split()
        if not f:
            continue
        if f[0] == "format" and len(f) > 1:
            fmt = f[1]
        elif f[0] == "element" and len(f) == 3 and f[2].isdigit():
            elements.append(_PlyElement(f[1], int(f[2])))
        elif f[0] == "property" and elements:
            if len(f) > 1 and f[1] == "list":
                fixed = False
            elif len(f) > 1 and f[1] in _PLY_SIZES:
                elements[-1].row_bytes += _PLY_SIZES[f[1]]
    vertices = next((e.count for e in elements if e.name == "vertex"), None)
    if vertices is None:
        return None
    body = path.stat().st_size - body_start
    if fmt.startswith("binary") and fixed:
        need = sum(e.count * e.row_bytes for e in elements)
        if body < need:
            raise MapError(f"{path.name}: truncated: the header declares {vertices} vertices "
                           f"({need:,} bytes of data), the file holds {max(body, 0):,} bytes")
    elif fmt == "ascii":
        rows = check_ascii_numbers(path, body_start, len(lines) + 1)
        total = sum(e.count for e in elements)
        if rows < total:
            raise MapError(f"{path.name}: truncated: the header declares {total} data lines "
                           f"({vertices} vertices), the file has {rows}")
    return vertices


MAX_HEADER_BYTES = 4 * 1024 * 1024


def _read_header(path: Path, magic: bytes, last: bytes) -> tuple[list[str], int] | None:
    """The header lines of a PLY or PCD file up to and including the line starting with
    ``last``, and the byte offset where the data begins; None if the file does not start with
    ``magic`` (not this format: open3d reports it). The whole header is read, however long
    (a header of 1,000 comment lines is over 64 KB); one without its end line within
    ``MAX_HEADER_BYTES`` is refused."""
    lines: list[str] = []
    seen = 0
    with open(path, "rb") as fh:
        raw = fh.readline(MAX_HEADER_BYTES)
        if not raw.startswith(magic):
            return None
        while True:
            seen += len(raw)
            text = raw.decode("ascii", "replace").strip()
            lines.append(text)
            if text.split()[:1] == [last.decode()]:
                return lines, seen
            if seen > MAX_HEADER_BYTES:
                raise MapError(f"{path.name}: no '{last.decode()}' line in the first {MAX_HEADER_BYTES:,} bytes "
                               "of the header")
            raw = fh.readline(MAX_HEADER_BYTES)
            if not raw:
                raise MapError(f"{path.name}: the header has no '{last.decode()}' line (truncated?)")


ASCII_CHUNK_BYTES = 8 << 20


def check_ascii_numbers(path: Path, body_start: int, first_line: int) -> int:
    """The number of non-empty data lines after the header, after checking every value on them
    is a number: open3d reads a value like ``a`` as 0, so a garbled file would become points at
    the origin. Raises MapError naming the first bad line (counted from the file's start)."""
    rows = 0
    lineno = first_line - 1
    with open(path, "rb") as fh:
        fh.seek(body_start)
        while True:
            chunk = fh.readlines(ASCII_CHUNK_BYTES)
            if not chunk:
                return rows
            try:
                np.array(b" ".join(chunk).split(), dtype=np.float64)
            except ValueError:
                _name_bad_line(path, chunk, lineno)
            rows += sum(1 for ln in chunk if ln.strip())
            lineno += len(chunk)


def _name_bad_line(path: Path, chunk: list[bytes], lineno: int) -> None:
    for i, ln in enumerate(chunk, start=lineno + 1):
        for tok in ln.split():
            try:
                float(tok)
            except ValueError:
                raise MapError(f"{path.name}: line {i}: {tok.decode('ascii', 'replace')[:40]!r} is not a number "
                               f"(data line: {ln.decode('ascii', 'replace').strip()[:80]!r})") from None


_PCD_SIZES = {"F": (4, 8), "I": (1, 2, 4, 8), "U": (1, 2, 4, 8)}
LZF_MAX_RATIO = 88  # LZF's longest back-reference: 264 bytes from a 3-byte token


def check_pcd_size(path: Path) -> int | None:
    """The point count a PCD header declares, after checking the data can hold it: open3d
    trusts the header, and a ``binary_compressed`` file declaring 20 M points with a 12-byte
    payload crashes it (SIGSEGV) in the worker. Checked here, before open3d sees the file:
    the fields' sizes and counts, POINTS against WIDTH x HEIGHT, and the data: binary holds
    POINTS rows, binary_compressed's sizes match the payload, ascii has POINTS numeric lines.
    Returns None for a file that is not PCD (open3d reports it)."""
    header = _read_header(path, b"", b"DATA")
    if header is None:
        return None
    lines, body_start = header
    h: dict[str, list[str]] = {}
    for ln in lines:
        f = ln.split()
        if f and not f[0].startswith("#"):
            h[f[0].upper()] = f[1:]
    if "FIELDS" not in h and "VERSION" not in h:
        return None  # not PCD: open3d says so
    where = f"{path.name}: PCD header"
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "DATA"):
        if not h.get(key):
            raise MapError(f"{where}: no {key} line")
    n_fields = len(h["FIELDS"])
    count = h.get("COUNT") or ["1"] * n_fields
    if not (len(h["SIZE"]) == len(h["TYPE"]) == len(count) == n_fields):
        raise MapError(f"{where}: FIELDS, SIZE, TYPE and COUNT must have one entry per field "
                       f"({n_fields} fields: {' '.join(h['FIELDS'])})")
    try:
        sizes, counts = [int(x) for x in h["SIZE"]], [int(x) for x in count]
        width, height = int(h["WIDTH"][0]), int(h["HEIGHT"][0])
        points = int(h["POINTS"][0]) if h.get("POINTS") else width * height
    except ValueError as exc:
        raise MapError(f"{where}: SIZE, COUNT, WIDTH, HEIGHT and POINTS must be whole numbers ({exc})") from None
    for t, size in zip(h["TYPE"], sizes, strict=True):
        if size not in _PCD_SIZES.get(t.upper(), ()):
            raise MapError(f"{where}: type {t!r} of size {size} is not a PCD type (F 4/8, I or U 1/2/4/8)")
    if min(counts + [width, height, points]) < 0 or points != width * height:
        raise MapError(f"{where}: POINTS {points} must be WIDTH x HEIGHT ({width} x {height})")
    row = sum(s * c for s, c in zip(sizes, counts, strict=True))
    need = points * row
    body = path.stat().st_size - body_start
    data = h["DATA"][0].lower()
    if data == "binary":
        if body < need:
            raise MapError(f"{path.name}: truncated: the header declares {points:,} points ({need:,} bytes of "
                           f"data), the file holds {max(body, 0):,} bytes")
    elif data == "binary_compressed":
        _check_pcd_compressed(path, body_start, body, points, need)
    elif data == "ascii":
        rows = check_ascii_numbers(path, body_start, len(lines) + 1)
        if rows < points:
            raise MapError(f"{path.name}: truncated: the header declares {points:,} points, the file has "
                           f"{rows:,} data lines")
    else:
        raise MapError(f"{where}: DATA {data!r} is not ascii, binary or binary_compressed")
    return points


def _check_pcd_compressed(path: Path, body_start: int, body: int, points: int, need: int) -> None:
    """binary_compressed data: two little-endian uint32 (compressed, uncompressed size), then the
    LZF payload. The uncompressed size must be what the header's points need, and the payload
    must be in the file."""

    if body < 8:
        raise MapError(f"{path.name}: truncated: binary_compressed data needs an 8-byte size prefix, "
                       f"the file holds {max(body, 0)} bytes after the header")
    with open(path, "rb") as fh:
        fh.seek(body_start)
        compressed, uncompressed = struct.unpack("<II", fh.read(8))
    if uncompressed != need:
        raise MapError(f"{path.name}: the header declares {points:,} points ({need:,} bytes), the compressed "
                       f"data unpacks to {uncompressed:,} bytes")
    if uncompressed > LZF_MAX_RATIO * compressed + 32:  # LZF cannot expand that much: open3d would read past it
        raise MapError(f"{path.name}: the header declares {points:,} points ({need:,} bytes), which "
                       f"{compressed:,} bytes of compressed data cannot hold")
    if compressed > body - 8 or (need and compressed == 0):
        raise MapError(f"{path.name}: truncated: the compressed data is {compressed:,} bytes, the file holds "
                       f"{body - 8:,} after its size prefix")


XYZ_CHUNK_LINES = 200_000


def _load_text_xyz(path: Path, fmt: str) -> np.ndarray:
    """XYZ/PTS text: open3d reads these too, but it silently skips bad lines, which would hide
    a corrupt scan; numpy tells us the line. Read in chunks of lines parsed by ``np.loadtxt``
    (a float64 array per chunk, not a Python tuple per line: a 63 MB file stays ~100 MB), with
    a line-by-line pass over a chunk numpy refuses, to name the bad line. PTS files may start
    with a point count line."""
    chunks: list[np.ndarray] = []
    first_data = [True]
    try:
        with open(path, encoding="utf-8", errors="strict") as fh:
            lineno = 0
            while True:
                lines = fh.readlines(XYZ_CHUNK_LINES * 40)
                if not lines:
                    break
                chunks.append(_parse_xyz_chunk(lines, lineno, fmt, path.name, first_data))
                lineno += len(lines)
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{path.name}: not a readable text point cloud ({exc})") from exc
    pts = np.concatenate(chunks) if chunks else np.zeros((0, 3))
    if not len(pts):
        raise MapError(f"{path.name}: the point cloud is empty (0 points)")
    return pts


def _parse_xyz_chunk(lines: list[str], offset: int, fmt: str, name: str, first_data: list[bool]) -> np.ndarray:
    text = [ln.replace(",", " ") for ln in lines]
    if fmt == "pts" and first_data[0]:  # the optional point-count header: the first data line, one field
        for i, ln in enumerate(text):
            f = ln.split()
            if f and not f[0].startswith("#"):
                if len(f) == 1:
                    text[i] = ""
                break
    if any(ln.split() and not ln.lstrip().startswith("#") for ln in text):
        first_data[0] = False
    try:

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "empty input" for a chunk of comments
            arr = np.loadtxt(text, dtype=np.float64, comments="#", usecols=(0, 1, 2), ndmin=2)
        return arr.reshape(-1, 3)
    except ValueError:
        pass
    rows = []  # numpy refused the chunk: find the line, and accept lines of >= 3 fields
    for i, line in enumerate(text, start=offset + 1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) < 3:
            raise MapError(f"{name}: line {i} has {len(fields)} value(s), needs x y z")
        try:
            rows.append((float(fields[0]), float(fields[1]), float(fields[2])))
        except ValueError as exc:
            raise MapError(f"{name}: line {i}: {exc}") from exc
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


@dataclass(frozen=True)
class DustFilter:
    """Statistical outlier removal (open3d's statistic), as map building from a scan applies it.

    A LiDAR in a tunnel records dust, spray and insects as isolated points in the air; each
    becomes an occupied voxel, i.e. an obstacle the planner keeps its distance from in the
    middle of the corridor. A wall, a pipe or a duct's hanger is a dense surface: a point's
    mean distance to its ``neighbours`` nearest points is a few centimetres there, and far
    larger for a point floating alone. Points whose mean distance exceeds the cloud's mean by
    more than ``std_ratio`` standard deviations are removed. 10 / 3.0 removed every dust point
    more than one voxel from a surface and no wall, pipe, duct or hanger point on the
    ``mapping.scan_corridors`` tunnels (tests/test_mapping_dust_filter.py); the tutorial's
    20 / 2.0 also took wall points at hole edges.
    """

    neighbours: int = 10
    std_ratio: float = 3.0


def remove_dust(points: np.ndarray, flt: DustFilter = DustFilter()) -> tuple[np.ndarray, int]:
    """``points`` without the isolated ones (see ``DustFilter``), and how many were removed.

    The statistic is open3d's ``remove_statistical_outlier`` (mean distance to the ``neighbours``
    nearest points, the point itself included; removed above the cloud's mean + ``std_ratio``
    standard deviations), computed with scipy's k-d tree because open3d's keeps a point only if
    its mean distance is strictly below the threshold and above zero: on a cloud with repeated
    points or a regular lattice (every mean equal, deviation 0) it removed every point."""
    pts = check_points(points)
    if len(pts) <= flt.neighbours:
        return pts, 0
    from scipy.spatial import cKDTree  # lazy: scipy (~0.4 s) where a scan is filtered, not to load a map

    dist, _ = cKDTree(pts).query(pts, k=flt.neighbours)
    mean = dist.mean(axis=1)
    kept = mean <= mean.mean() + flt.std_ratio * mean.std()
    return pts[kept], int(len(pts) - int(kept.sum()))


def save_points(path: str | Path, points: np.ndarray) -> Path:
    """Write points with open3d (PLY/PCD/XYZ/PTS by suffix) or numpy (.npy)."""
    path = Path(path)
    pts = check_points(points, path.name)
    if path.suffix.lower() == ".npy":
        np.save(path, pts)
        return path
    import open3d as o3d  # lazy: open3d takes ~1 s to import; only octree and point-file paths need it

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if not o3d.io.write_point_cloud(path, cloud, write_ascii=path.suffix.lower() != ".ply"):
        raise MapError(f"{path}: open3d could not write the point cloud")
    return path
