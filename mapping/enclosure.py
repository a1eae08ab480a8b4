"""Which free voxels of a scan lie inside the scanned surfaces, not outside them.

A LiDAR sees surfaces. Voxelised, a tunnel scan is a shell of occupied voxels in a box of
"free" ones: the rock behind the walls, the void beyond an open end and the air around the
shell through any hole all count as free and connected to the inside. A planner may then cut
through a wall gap, or fly out of an open end and around. The space a scanner has actually
looked into is enclosed by what it saw: from a voxel inside a tunnel nearly every straight
line hits a wall (only the lines out of an open end escape), while from a voxel outside the
shell at least the half-space facing away from it is empty. ``enclosed`` counts, per free
voxel, the share of the 26 grid directions (faces, edges, corners) whose ray hits an occupied
voxel before leaving the grid, and keeps the voxels where that share is at least
``min_share``: the inside of the scan. The rays test a one-voxel dilation of the walls, so
that a diagonal ray cannot slip between the voxels of a diagonal one-voxel wall.
"""
from __future__ import annotations

import itertools

import numpy as np

#: share of the 26 directions that must hit a surface: inside a straight tube open at both
#: ends 24/26 do, at an open end's mouth 17/26; outside a wall at most 17/26 (the half-space
#: facing away from the wall escapes). Measured on mapping.scan_corridors (tests/test_mapping_enclosure.py).
MIN_SHARE = 0.7
DIRECTIONS: list[tuple[int, int, int]] = [(a, b, c) for a, b, c in itertools.product((-1, 0, 1), repeat=3)
                                          if (a, b, c) != (0, 0, 0)]


def hits_along(occupied: np.ndarray, d: tuple[int, int, int]) -> np.ndarray:
    """Bool grid: the ray from each voxel in direction ``d`` (one voxel step per axis with a
    non-zero component) meets an occupied voxel before leaving the grid. Swept slice by slice
    along the first axis ``d`` moves on: hit[v] = occ[v + d] or hit[v + d]."""
    a = next(i for i in range(3) if d[i])
    occ = np.moveaxis(occupied, a, 0)
    rest = [d[i] for i in range(3) if i != a]
    n = occ.shape[0]
    hit = np.zeros_like(occ)
    order = range(n - 2, -1, -1) if d[a] > 0 else range(1, n)
    for i in order:
        nxt = occ[i + d[a]] | hit[i + d[a]]
        hit[i] = _shift2d(nxt, rest[0], rest[1])
    return np.moveaxis(hit, 0, a)


def _shift2d(s: np.ndarray, du: int, dv: int) -> np.ndarray:
    """out[u, v] = s[u + du, v + dv], False beyond the edge (the ray left the grid)."""
    out = np.zeros_like(s)
    nu, nv = s.shape
    out[max(0, -du):nu - max(0, du), max(0, -dv):nv - max(0, dv)] = \
        s[max(0, du):nu - max(0, -du) if du < 0 else nu, max(0, dv):nv - max(0, -dv) if dv < 0 else nv]
    return out


def hit_share(occupied: np.ndarray) -> np.ndarray:
    """float32 grid: for each voxel, the share of the 26 directions whose ray hits a surface."""
    from scipy import ndimage  # lazy: scipy (~0.4 s) where a grid is computed, not to load a map

    walls = ndimage.binary_dilation(occupied)
    count = np.zeros(occupied.shape, dtype=np.uint8)
    for d in DIRECTIONS:
        count += hits_along(walls, d)
    return count.astype(np.float32) / len(DIRECTIONS)


def enclosed(occupied: np.ndarray, min_share: float = MIN_SHARE) -> np.ndarray:
    """Bool grid of the free voxels inside the scanned surfaces (see the module docstring)."""
    result: np.ndarray = ~occupied & (hit_share(occupied) >= min_share)
    return result
