"""SPSO: spherical-vector particle swarm optimisation (paper Section 3.2, Eqs. 9-12; Phung & Ha 2021).

A particle is a leg's N segment vectors (rho, psi, phi) (``planner.encoding``), bounded by the
leg's spherical bounds, centred on its direction. Update (Eq. 10), element-wise random r1, r2:

    v <- w_k v + eta1 r1 (pbest - x) + eta2 r2 (leader - x),   x <- x + v

``leader`` is the swarm's global best (GSPSODE replaces it by the bargained x2*, Eq. 20).
Velocities are clamped to +- ``vmax_frac`` of each variable's range; a particle leaving the
bounds is mirrored back inside and its velocity component reversed.

Table 2 gives w = 1, eta1 = eta2 = 1.5. With w = 1 and no damping the swarm diverges (the
velocity only grows until the clamp), so, as in Phung & Ha's reference code, the inertia is damped
geometrically: w_k = w * w_damp^k with w_damp = 0.98 (set ``w_damp=1`` for the literal reading).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.algorithms.base import Algorithm, SeedParams, Tracker, seeded_spherical
from planner.encoding import _jit
from planner.problem import LegProblem


@dataclass(frozen=True)
class SPSOParams(SeedParams):
    """Eq. 10: inertia ``w`` (multiplied by ``w_damp`` every iteration), cognitive and social
    weights ``eta1``/``eta2``, velocity limit as a fraction of each spherical variable's range."""

    w: float = 1.0
    w_damp: float = 0.98
    eta1: float = 1.5
    eta2: float = 1.5
    vmax_frac: float = 0.2


DEFAULTS = SPSOParams().as_dict()


@_jit
def spso_move(x: np.ndarray, v: np.ndarray, pbest: np.ndarray, lead: np.ndarray, r1: np.ndarray, r2: np.ndarray,
              w: float, eta1: float, eta2: float, vmax: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """In place: Eq. 10 velocity update, clamp to +-vmax, move, mirror at the bounds (the same
    rule as ``base.mirror``: reflect, reverse that velocity component, clip). One pass instead
    of a dozen numpy temporaries: the swarm update is a large share of a run's time."""
    P, N, K = x.shape
    for p in range(P):
        for j in range(N):
            for k in range(K):
                xi = x[p, j, k]
                vi = (w * v[p, j, k] + eta1 * r1[p, j, k] * (pbest[p, j, k] - xi)
                      + eta2 * r2[p, j, k] * (lead[j, k] - xi))
                vm = vmax[j, k]
                if vi > vm:
                    vi = vm
                elif vi < -vm:
                    vi = -vm
                xn = xi + vi
                a = lo[j, k]
                b = hi[j, k]
                if xn < a:
                    xn = 2 * a - xn
                    vi = -vi
                elif xn > b:
                    xn = 2 * b - xn
                    vi = -vi
                if xn < a:
                    xn = a
                elif xn > b:
                    xn = b
                x[p, j, k] = xn
                v[p, j, k] = vi


class SPSOPlayer:
    """One swarm; ``step`` is one iteration (n evaluations). Used by SPSO and GSPSODE."""

    def __init__(self, problem: LegProblem, tracker: Tracker, n: int, rng: np.random.Generator, params: SPSOParams,
                 seeds: np.ndarray | None = None) -> None:
        """``seeds``: (K, N, 3) Cartesian seed paths for the initial swarm (``base.seeded_spherical``)."""
        self.problem, self.tracker, self.n, self.rng, self.p = problem, tracker, n, rng, params
        self.x, self.lo, self.hi = seeded_spherical(problem, seeds, n, rng, params.seed_frac,
                                                    params.seed_sigma)
        self.vmax = params.vmax_frac * (problem.sph_hi - problem.sph_lo)
        self.w = float(params.w)
        self.v = np.zeros_like(self.x)
        cost = tracker.evaluate_spherical(self.x)
        self.pbest, self.pbest_cost = self.x.copy(), cost.copy()
        self._set_gbest()
        self.last_best = (self.x[int(np.argmin(cost))].copy(), float(cost.min()))

    def _set_gbest(self) -> None:
        g = int(np.argmin(self.pbest_cost))
        self.gbest, self.gbest_cost = self.pbest[g].copy(), float(self.pbest_cost[g])

    def step(self, leader: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """One iteration. Returns the best particle of this iteration's population (Eq. 15)."""
        lead = self.gbest if leader is None else leader
        r = self.rng.random((2,) + self.x.shape, dtype=np.float32)
        spso_move(self.x, self.v, self.pbest, np.ascontiguousarray(lead, dtype=np.float64), r[0], r[1],
                  float(self.w), float(self.p.eta1), float(self.p.eta2), self.vmax, self.lo, self.hi)
        self.w *= self.p.w_damp
        cost = self.tracker.evaluate_spherical(self.x)
        better = cost < self.pbest_cost
        self.pbest[better] = self.x[better]
        self.pbest_cost[better] = cost[better]
        self._set_gbest()
        i = int(np.argmin(cost))
        self.last_best = (self.x[i].copy(), float(cost[i]))
        return self.last_best

    def finish(self) -> dict[str, Any]:
        return {}


run = Algorithm("spso", SPSOPlayer, SPSOParams)
