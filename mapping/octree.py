"""The occupancy grid as an open3d ``Octree``: the storage the paper uses (Section 2.1).

The octree's root cube is anchored at the grid origin with edge ``resolution * 2**depth``, so
every leaf at full depth is exactly one voxel of the grid (a user can open it in open3d and
get the same cells). open3d's own ``create_from_voxel_grid`` sizes the root to the grid's
extent, which makes leaves smaller than voxels; we insert voxel centres instead.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mapping.grid import OccupancyGrid

if TYPE_CHECKING:
    import open3d as o3d

# Per-node sizes of open3d's C++ octree (shared_ptr children array, control blocks, heap
# overhead, colour payload), fitted to the RSS growth measured by benchmarks/bench_mapping.py
# (about 31 MB for scene 1's 283 k nodes); used to report an estimate, since open3d exposes no
# memory figure.
_INTERNAL_NODE_BYTES = 160
_LEAF_NODE_BYTES = 100


def octree_depth(grid: OccupancyGrid) -> int:
    return max(1, int(np.ceil(np.log2(max(grid.shape)))))


def build_octree(grid: OccupancyGrid) -> o3d.geometry.Octree:
    """open3d Octree whose full-depth leaves are the occupied voxels of ``grid``."""
    import open3d as o3d  # lazy: open3d takes ~1 s to import; only octree and point-file paths need it

    depth = octree_depth(grid)
    tree = o3d.geometry.Octree(depth, grid.origin, grid.resolution * 2 ** depth)
    init = o3d.geometry.OctreeColorLeafNode.get_init_function()
    update = o3d.geometry.OctreeColorLeafNode.get_update_function(np.zeros(3))
    for centre in grid.occupied_centres():
        tree.insert_point(centre, init, update)
    return tree


@dataclass
class OctreeStats:
    depth: int
    internal_nodes: int
    leaf_nodes: int
    estimated_bytes: int

    def as_dict(self) -> dict[str, int]:
        return {"depth": self.depth, "internal_nodes": self.internal_nodes,
                "leaf_nodes": self.leaf_nodes, "nodes": self.internal_nodes + self.leaf_nodes,
                "estimated_bytes": self.estimated_bytes}


def octree_leaves(tree: o3d.geometry.Octree) -> np.ndarray:
    """(M, 3) metres: origin corner of every leaf (for agreement checks and export)."""
    import open3d as o3d  # lazy: open3d takes ~1 s to import; only octree and point-file paths need it

    corners: list[np.ndarray] = []

    def visit(node: o3d.geometry.OctreeNode, info: o3d.geometry.OctreeNodeInfo) -> bool:
        if isinstance(node, o3d.geometry.OctreeLeafNode):
            corners.append(np.asarray(info.origin, dtype=np.float64).copy())
        return False

    tree.traverse(visit)
    return np.asarray(corners).reshape(-1, 3)


def octree_stats(tree: o3d.geometry.Octree) -> OctreeStats:
    import open3d as o3d  # lazy: open3d takes ~1 s to import; only octree and point-file paths need it

    counts = {"internal": 0, "leaf": 0}

    def visit(node: o3d.geometry.OctreeNode, _info: o3d.geometry.OctreeNodeInfo) -> bool:
        counts["leaf" if isinstance(node, o3d.geometry.OctreeLeafNode) else "internal"] += 1
        return False

    tree.traverse(visit)
    est = counts["internal"] * _INTERNAL_NODE_BYTES + counts["leaf"] * _LEAF_NODE_BYTES
    return OctreeStats(int(tree.max_depth), counts["internal"], counts["leaf"], est)
