"""Occupancy grid: the voxelised corridor, with an explicit origin, resolution and shape.

Frame: ENU metres (x east, y north, z up). Voxel (i, j, k) covers
``origin + [i, i+1) * resolution`` on x (likewise y, z); its centre is
``origin + (i + 0.5) * resolution``. Every occupied voxel is an obstacle (paper, Section 2.1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mapping.errors import MapError
from mapping.loaders import check_points

#: Refuse grids larger than this many cells unless the caller raises the limit (50 M cells is
#: 50 MB of occupancy and 200 MB of float32 distance field).
DEFAULT_MAX_CELLS = 50_000_000
DEFAULT_RESOLUTION = 0.1


class GridFrame:
    """Where a grid's voxels are: origin, resolution and shape, and the index <-> metres
    arithmetic on them. One place for the dense ``OccupancyGrid`` and the sparse map's grid
    (``mapping.sparse_map.SparseGrid``), which store their occupied voxels differently."""

    origin: np.ndarray  # (3,) float64, metres: the minimum corner of voxel (0, 0, 0)
    resolution: float  # metres per voxel edge

    @property
    def shape(self) -> tuple[int, int, int]:
        raise NotImplementedError

    @property
    def occupied_count(self) -> int:
        raise NotImplementedError

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): min and max corner of the grid in metres."""
        return np.stack([self.origin, self.origin + np.asarray(self.shape) * self.resolution])

    def index_to_world(self, idx: np.ndarray) -> np.ndarray:
        result: np.ndarray = self.origin + (np.asarray(idx, dtype=np.float64) + 0.5) * self.resolution
        return result

    def world_to_index(self, points: np.ndarray) -> np.ndarray:
        """Integer voxel index of each point (may lie outside the grid; see ``contains``)."""
        result: np.ndarray = np.floor((np.asarray(points, dtype=np.float64) - self.origin) / self.resolution).astype(np.int64)
        return result

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Bool mask: which points lie inside the grid's bounds."""
        idx = self.world_to_index(points)
        result: np.ndarray = np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)
        return result


class OnGrid:
    """A map's grid geometry, read from its grid: the ``CorridorMap`` properties both map kinds
    answer the same way."""

    grid: GridFrame

    @property
    def resolution(self) -> float:
        return self.grid.resolution

    @property
    def origin(self) -> np.ndarray:
        return self.grid.origin

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.grid.shape

    @property
    def bounds(self) -> np.ndarray:
        return self.grid.bounds

    @property
    def occupied_count(self) -> int:
        return self.grid.occupied_count

    def contains(self, points: np.ndarray) -> np.ndarray:
        return self.grid.contains(points)


@dataclass
class OccupancyGrid(GridFrame):
    occupied: np.ndarray  # bool, shape (nx, ny, nz)
    origin: np.ndarray  # (3,) float64, metres: the minimum corner of voxel (0, 0, 0)
    resolution: float  # metres per voxel edge

    def __post_init__(self) -> None:
        self.occupied = np.ascontiguousarray(self.occupied, dtype=bool)
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        self.resolution = float(self.resolution)
        if self.occupied.ndim != 3:
            raise MapError(f"occupancy grid must be 3-D, got shape {self.occupied.shape}")
        check_resolution(self.resolution)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.occupied.shape)  # type: ignore[return-value]

    @property
    def occupied_count(self) -> int:
        return int(np.count_nonzero(self.occupied))

    def occupied_indices(self) -> np.ndarray:
        """(M, 3) int indices of occupied voxels."""
        return np.argwhere(self.occupied)

    def occupied_centres(self) -> np.ndarray:
        """(M, 3) metres: centres of occupied voxels."""
        return self.index_to_world(self.occupied_indices())

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        """Bool mask: point lies in an occupied voxel (points outside the grid count as occupied)."""
        pts = np.asarray(points, dtype=np.float64)
        inside = self.contains(pts)
        out = np.ones(pts.shape[:-1], dtype=bool)
        idx = self.world_to_index(pts[inside])
        out[inside] = self.occupied[idx[:, 0], idx[:, 1], idx[:, 2]]
        return out

    @property
    def nbytes(self) -> int:
        return int(self.occupied.nbytes)


def check_resolution(resolution: float) -> float:
    if not np.isfinite(resolution) or resolution <= 0:
        raise MapError(f"resolution must be a positive number of metres, got {resolution}")
    return float(resolution)


def grid_box(pts: np.ndarray, res: float, *, padding: float | None = None,
             bounds: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lo, hi, origin, shape): the box's corners and the grid over checked points ``pts`` at resolution ``res``: the
    cloud's box grown by ``padding`` (default one voxel), or ``bounds``, snapped to whole voxels."""
    if bounds is None:
        pad = res if padding is None else float(padding)
        lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    else:
        b = np.asarray(bounds, dtype=np.float64)
        if b.shape != (2, 3) or not np.isfinite(b).all() or np.any(b[1] <= b[0]):
            raise MapError(f"bounds must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] with max > min, got {b.tolist()}")
        lo, hi = b
    origin = np.floor(lo / res) * res
    return lo, hi, origin, np.maximum(np.ceil((hi - origin) / res - 1e-9).astype(np.int64), 1)


def voxelize(points: np.ndarray, resolution: float = DEFAULT_RESOLUTION, *,
             padding: float | None = None, bounds: np.ndarray | None = None,
             max_cells: int = DEFAULT_MAX_CELLS) -> OccupancyGrid:
    """Turn an (N, 3) cloud into an occupancy grid: a voxel is occupied if any point falls in it.

    The grid spans the cloud's bounding box grown by ``padding`` metres (default one voxel), or
    the given ``bounds`` ((2, 3) min and max corner), snapped to whole voxels.
    Raises MapError for an empty/NaN cloud, a bad resolution or a grid over ``max_cells``.
    """
    pts = check_points(points)
    res = check_resolution(resolution)
    lo, hi, origin, shape = grid_box(pts, res, padding=padding, bounds=bounds)
    cells = int(np.prod(shape))
    if cells > max_cells:
        ext = (hi - lo).round(2).tolist()
        raise MapError(f"map of {ext} m at {res} m resolution needs {shape.tolist()} = {cells:,} voxels, "
                       f"over the limit of {max_cells:,}; use a coarser resolution or crop the cloud")
    idx = np.floor((pts - origin) / res).astype(np.int64)
    keep = np.all((idx >= 0) & (idx < shape), axis=1)
    idx = idx[keep]
    occ = np.zeros(tuple(shape), dtype=bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return OccupancyGrid(occ, origin, res)
