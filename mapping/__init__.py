"""Corridor maps: point clouds -> occupancy grid (+ open3d octree) -> distance field.

Pure computation: numpy in, numpy out. Never imports ``planner``, ``flight`` or ``service``.
"""
from mapping.corridor_map import Map
from mapping.distance import DistanceField
from mapping.errors import MapError
from mapping.grid import DEFAULT_MAX_CELLS, OccupancyGrid, voxelize
from mapping.loaders import load_points
from mapping.scenes import Scene, load_scene
from mapping.sparse_map import SparseMap

__all__ = [
    "MapError", "load_points", "OccupancyGrid", "voxelize", "DEFAULT_MAX_CELLS",
    "DistanceField", "Map", "SparseMap", "Scene", "load_scene",
]
