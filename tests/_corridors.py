"""Small box corridors that several test files plan or map on (none is a shipped scene): one
definition each, so a test of the planner and a test of the map kinds mean the same corridor."""
from __future__ import annotations

import numpy as np

from mapping import Map

#: 12 x 4 x 3 m with a block in y < 2.5 over 5 <= x <= 7 and a pillar at x = 9; the route's fixed points
BLOCK_AND_PILLAR_FIXED = [[1, 1, 1.5], [4, 3.2, 1.5], [8, 3.2, 1.2], [11, 1, 1.5]]


def block_and_pillar_map() -> Map:
    """The 12 x 4 x 3 m corridor with its block and pillar, at 0.1 m."""
    return Map.from_boxes([{"min": [5, 0, 0], "max": [7, 2.5, 3]}, {"min": [9, 1.5, 0], "max": [9.4, 2.5, 3]}],
                          [[0, 0, 0], [12, 4, 3]], 0.1, name="corridor")


# An L-bend of 0.3 m walls: a corridor east along y in [1, 4], then north along x in [26, 29],
# floor at 0.5 m, ceiling at 3.5 m. The space behind its walls (x < 25.7, y > 4.3) is free in
# the grid but not reachable from the corridor.
L_BEND_BOUNDS = np.array([[0.0, 0.0, 0.0], [30.0, 20.0, 4.0]])
L_BEND_SOLID = [
    {"min": [0, 0, 0.2], "max": [30, 20, 0.5]}, {"min": [0, 0, 3.5], "max": [30, 20, 3.8]},
    {"min": [0, 0.7, 0], "max": [30, 1, 4]}, {"min": [0, 4, 0], "max": [25.7, 4.3, 4]},
    {"min": [25.7, 4, 0], "max": [26, 20, 4]}, {"min": [29, 0, 0], "max": [29.3, 20, 4]},
    {"min": [0.7, 0, 0], "max": [1, 4.3, 4]}, {"min": [25.7, 19, 0], "max": [29.3, 19.3, 4]},
]
