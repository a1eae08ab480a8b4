"""Corridor maps: point clouds -> occupancy grid (+ open3d octree) -> distance field.

Pure computation: numpy in, numpy out. Never imports ``planner``, ``flight`` or ``service``.
"""
from mapping.errors import MapError
from mapping.loaders import load_points
from mapping.grid import OccupancyGrid, voxelize, DEFAULT_MAX_CELLS
from mapping.distance import DistanceField
from mapping.corridor_map import Map
from mapping.sparse_map import SparseMap
from mapping.scenes import Scene, load_scene

__all__ = [
    "MapError", "load_points", "OccupancyGrid", "voxelize", "DEFAULT_MAX_CELLS",
    "DistanceField", "Map", "SparseMap", "Scene", "load_scene",
]
