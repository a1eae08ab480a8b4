"""scipy's differential evolution (vectorised) on a leg's tube encoding.

    .venv/bin/python docs/examples/peer_scipy_de.py
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import differential_evolution

from planner.thirdparty import TubeEncoding


def solve(leg, reference_path, maxiter: int = 30, seed: int = 0) -> np.ndarray:
    enc = TubeEncoding.around_reference(leg, reference_path)
    res = differential_evolution(enc.scipy_objective, enc.scipy_bounds, vectorized=True, updating="deferred",
                                 maxiter=maxiter, popsize=4, seed=seed, x0=np.zeros(enc.dim), polish=False)
    return enc.decode(res.x)


if __name__ == "__main__":
    from _leg import scene_leg

    m, leg, ref = scene_leg()
    w = solve(leg, ref)
    print(f"scipy DE: cost {leg.evaluate(w[None])[0]:.3f}, min clearance {m.clearance(w).min():.3f} m")
