"""CMA-ES (``cma``) on a leg, started at the grid reference path (x = 0 of the tube encoding).

    .venv/bin/python docs/examples/peer_cma.py
"""
from __future__ import annotations

import cma
import numpy as np

from planner.thirdparty import TubeEncoding


def solve(leg, reference_path, iterations: int = 40, sigma: float = 0.05, seed: int = 0) -> np.ndarray:
    enc = TubeEncoding.around_reference(leg, reference_path)
    es = cma.CMAEvolutionStrategy(np.zeros(enc.dim), sigma, {"bounds": [-1, 1], "verbose": -9, "seed": seed + 1})
    for _ in range(iterations):
        X = es.ask()
        es.tell(X, enc.objective(np.asarray(X)).tolist())  # one vectorised call per population
    x = es.result.xbest
    return enc.decode(np.asarray(x if x is not None else np.zeros(enc.dim)))


if __name__ == "__main__":
    from _leg import scene_leg

    m, leg, ref = scene_leg()
    w = solve(leg, ref)
    print(f"CMA-ES: cost {leg.evaluate(w[None])[0]:.3f}, min clearance {m.clearance(w).min():.3f} m")
