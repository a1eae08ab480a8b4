"""OMPL's BIT* on a leg: a state is valid when its clearance is >= the safety distance.

    .venv/bin/python docs/examples/peer_ompl_bitstar.py
"""
from __future__ import annotations

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planner.seeding import resample_polyline


def solve(m, leg, seconds: float = 0.5, seed: int = 0) -> np.ndarray:
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(seed + 1)
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):  # the leg's region box
        bounds.setLow(i, float(leg.box[0][i]))
        bounds.setHigh(i, float(leg.box[1][i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: bool(m.clearance(np.array([[s[0], s[1], s[2]]]))[0] >= leg.safety_distance))
    si.setStateValidityCheckingResolution(0.5 * leg.resolution / float(np.max(leg.box[1] - leg.box[0])))
    si.setup()
    start, goal = space.allocState(), space.allocState()
    for i in range(3):
        start[i], goal[i] = float(leg.a[i]), float(leg.b[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.BITstar(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    planner.solve(seconds)
    if not pdef.hasExactSolution():
        return leg.straight_line()
    path = pdef.getSolutionPath()
    poly = np.array([[path.getState(i)[k] for k in range(3)] for i in range(path.getStateCount())])
    return resample_polyline(poly, leg.n_waypoints)  # BIT*'s polyline as the leg's N waypoints


if __name__ == "__main__":
    from _leg import scene_leg

    m, leg, _ = scene_leg()
    w = solve(m, leg)
    print(f"OMPL BIT*: cost {leg.evaluate(w[None])[0]:.3f}, min clearance {m.clearance(w).min():.3f} m")
