"""Shared by the peer examples: leg 0 of a scene, its grid reference path and how to score."""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from mapping import load_scene  # noqa: E402
from planner import RouteProblem  # noqa: E402
from planner.reference import ReferenceCache  # noqa: E402


def scene_leg(scene: str = "scene3", index: int = 3):
    """(map, leg, reference polyline) of one leg of a benchmark scene (scene3 leg 3: the T junction)."""
    sc = load_scene(scene)
    problem = RouteProblem.from_scene(sc)
    refs = ReferenceCache(problem).at(problem.safety_distance)
    return problem.map, problem.legs[index], refs[index].path
