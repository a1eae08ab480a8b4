"""Euclidean distance field: metres from any point to the nearest occupied voxel.

Computed once per map with ``scipy.ndimage.distance_transform_edt`` (exact, linear time) and
stored as float32, so the planner's clearance query is one array lookup per point instead of a
neighbourhood search (the paper's l^3 - 1 neighbour scan) per waypoint.

Definition: ``centre_distance[i, j, k]`` is the distance in metres from the centre of voxel
(i, j, k) to the centre of the nearest occupied voxel (0 in an occupied voxel). ``clearance(p)``
is that distance at ``p`` (nearest voxel or trilinear) minus half a voxel, i.e. the distance to
the nearest occupied voxel's face along an axis. ``linear`` interpolates between voxel centres
(exact along an axis, within a few mm elsewhere); ``nearest`` takes the value at the centre of
the voxel holding the point, so it can be off by up to half a voxel diagonal (0.087 m at 0.1 m
resolution): callers that need a guarantee add that margin. Points outside the grid get
clearance 0 (unknown space is not safe).
"""
from __future__ import annotations

import numpy as np

from mapping.grid import OccupancyGrid

#: Value used where the grid has no occupied voxel at all.
NO_OBSTACLE = np.float32(1e6)


class DistanceField:
    def __init__(self, grid: OccupancyGrid, centre_distance: np.ndarray | None = None,
                 blocked: np.ndarray | None = None) -> None:
        """``blocked``: extra voxels to treat as obstacles (e.g. unreachable free space)."""
        self.grid = grid
        if centre_distance is None:
            centre_distance = self.compute(grid, blocked)
        self.centre_distance = np.ascontiguousarray(centre_distance, dtype=np.float32)
        self._flat = self.centre_distance.ravel()
        self._shape = np.asarray(grid.shape, dtype=np.int64)
        self._strides = np.array([grid.shape[1] * grid.shape[2], grid.shape[2], 1], dtype=np.int64)

    @staticmethod
    def compute(grid: OccupancyGrid, blocked: np.ndarray | None = None) -> np.ndarray:
        obstacle = grid.occupied if blocked is None else (grid.occupied | blocked)
        if not obstacle.any():
            return np.full(grid.shape, NO_OBSTACLE, dtype=np.float32)
        from scipy import ndimage  # lazy: scipy (~0.4 s) where a grid is computed, not to load a map

        d = ndimage.distance_transform_edt(~obstacle, sampling=grid.resolution)
        result: np.ndarray = d.astype(np.float32)
        return result

    @property
    def nbytes(self) -> int:
        return int(self.centre_distance.nbytes)

    def clearance(self, points: np.ndarray, method: str = "nearest") -> np.ndarray:
        """Clearance in metres for points of any shape (..., 3); 0 outside the grid.

        ``method``: ``nearest`` (one lookup, fastest: the planner's default) or ``linear``
        (trilinear between voxel centres, smooth).
        """
        pts = np.asarray(points, dtype=np.float64)
        lead = pts.shape[:-1]
        flat = pts.reshape(-1, 3)
        g = self.grid
        if method == "nearest":
            idx = np.floor((flat - g.origin) * (1.0 / g.resolution)).astype(np.int64)
            inside = np.all((idx >= 0) & (idx < self._shape), axis=1)
            lin = idx @ self._strides
            out = np.where(inside, self._flat[np.where(inside, lin, 0)], 0.0)
        elif method == "linear":
            from scipy import ndimage  # lazy: scipy (~0.4 s) at the first such query, not to load a map

            coords = ((flat - g.origin) / g.resolution - 0.5).T
            out = ndimage.map_coordinates(self.centre_distance, coords, order=1, mode="nearest")
            out = np.where(g.contains(flat), out, 0.0)
        else:
            raise ValueError(f"method must be 'nearest' or 'linear', got {method!r}")
        out = np.maximum(out - 0.5 * g.resolution, 0.0)
        return out.reshape(lead)
