"""pymoo on a leg: the leg is a real pymoo Problem (tube encoding around the reference path).

    .venv/bin/python docs/examples/peer_pymoo.py
"""
from __future__ import annotations

import numpy as np
from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.optimize import minimize

from planner.thirdparty import pymoo_problem


def solve(leg, reference_path, generations: int = 30, seed: int = 0) -> np.ndarray:
    """Waypoints (N, 3) found by pymoo's GA; score them with ``leg.evaluate``."""
    problem = pymoo_problem(leg, reference_path=reference_path)  # x in [-1, 1]^(3N), x = 0 is the reference
    res = minimize(problem, GA(pop_size=50), ("n_gen", generations), seed=seed, verbose=False)
    return problem.decode(res.X)


if __name__ == "__main__":
    from _leg import scene_leg

    m, leg, ref = scene_leg()
    w = solve(leg, ref)
    print(f"pymoo GA: cost {leg.evaluate(w[None])[0]:.3f}, min clearance {m.clearance(w).min():.3f} m")
