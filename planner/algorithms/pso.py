"""PSO: classic global-best particle swarm on the Cartesian waypoints (the paper's PSO baseline, [19]).

A particle is a leg's N waypoints (N, 3), bounded by the leg's Cartesian search box
(``LegProblem.box``) and initialised by ``LegProblem.random_cartesian``. Update, with
element-wise uniform r1, r2:

    v <- w_k v + eta1 r1 (pbest - x) + eta2 r2 (gbest - x),   x <- x + v

Table 2: w = 1, eta1 = eta2 = 1.5. For a fair comparison with SPSO the swarm mechanics are
exactly SPSO's (``planner.algorithms.spso``): inertia damped geometrically (w_k = w * 0.98^k,
``w_damp=1`` gives the literal undamped reading), velocities clamped to +- ``vmax_frac`` of
each coordinate's range, particles that leave the box mirrored back with the velocity
component reversed. The only difference from SPSO is the encoding (waypoints instead of
segment vectors), which is what the paper compares.

Initial population (``init``, shared by PSO, GA and ACO through ``initial_paths``):
``"spherical"`` (default) draws the same distribution of initial paths as SPSO, DE and GSPSODE
(random segment vectors in the leg's spherical bounds, chained from the leg start), converted
to waypoints and mirrored into the box, so all six algorithms start from the same kind of
paths and differ only in encoding and operators. ``"box"`` is uniform in the box, sorted along
the chord (``LegProblem.random_cartesian``); on the benchmark scenes almost none of those
paths is feasible (the box spans both corridor levels and the rock around them), and with the
default small budgets the Cartesian methods then often end infeasible.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.algorithms.base import Algorithm, AlgorithmParams, Tracker, clamp_velocity, mirror
from planner.algorithms.spso import SPSOParams
from planner.errors import PlanError
from planner.problem import LegProblem


@dataclass(frozen=True)
class PSOParams(AlgorithmParams):
    """Classic PSO on Cartesian waypoints with SPSO's weights; ``init``: ``spherical`` (random
    spherical paths mapped to Cartesian) or ``box`` (uniform in the leg's box)."""

    w: float = SPSOParams.w
    w_damp: float = SPSOParams.w_damp
    eta1: float = SPSOParams.eta1
    eta2: float = SPSOParams.eta2
    vmax_frac: float = SPSOParams.vmax_frac
    init: str = "spherical"

    CHOICES = {"init": ("spherical", "box")}


DEFAULTS = PSOParams().as_dict()

INITS = ("spherical", "box")


def box_bounds(problem: LegProblem) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) lower and upper bounds of the waypoints: the leg's Cartesian search box."""
    N = problem.n_waypoints
    return np.tile(problem.box[0], (N, 1)), np.tile(problem.box[1], (N, 1))


def initial_paths(problem: LegProblem, population: int, rng: np.random.Generator, init: str) -> np.ndarray:
    """(P, N, 3) initial waypoints of the Cartesian methods (see the module docstring)."""
    if init == "spherical":
        lo, hi = box_bounds(problem)
        return mirror(problem.to_cartesian(problem.random_spherical(population, rng)), lo, hi)
    if init == "box":
        return problem.random_cartesian(population, rng)
    raise PlanError(f"init must be one of {', '.join(INITS)}, got {init!r}")


def seeded_paths(problem: LegProblem, n: int, rng: np.random.Generator, init: str, seeds: np.ndarray | None) -> np.ndarray:
    """(n, N, 3) initial waypoints of the Cartesian methods: ``initial_paths`` with the first
    members replaced by the (K, N, 3) Cartesian seed paths, if any."""
    x = initial_paths(problem, n, rng, init)
    if seeds is not None and len(seeds):
        x[:min(len(seeds), len(x))] = seeds[:len(x)]
    return x


class PSOSwarm:
    """The swarm; ``step`` is one iteration (n evaluations)."""

    def __init__(self, problem: LegProblem, tracker: Tracker, n: int, rng: np.random.Generator, params: PSOParams,
                 seeds: np.ndarray | None = None) -> None:
        self.tracker, self.rng, self.p = tracker, rng, params
        self.lo, self.hi = box_bounds(problem)
        self.vmax = params.vmax_frac * (self.hi - self.lo)
        self.x = seeded_paths(problem, n, rng, params.init, seeds)
        self.v = np.zeros_like(self.x)
        cost = tracker.evaluate(self.x)
        self.pbest, self.pbest_cost = self.x.copy(), cost.copy()
        self.w = float(params.w)

    def step(self) -> None:
        p, x = self.p, self.x
        g = int(np.argmin(self.pbest_cost))
        r1 = self.rng.random(x.shape)
        r2 = self.rng.random(x.shape)
        v = self.w * self.v + p.eta1 * r1 * (self.pbest - x) + p.eta2 * r2 * (self.pbest[g] - x)
        v = clamp_velocity(v, self.vmax)
        self.x, self.v = mirror(x + v, self.lo, self.hi, v)
        self.w *= p.w_damp
        cost = self.tracker.evaluate(self.x)
        better = cost < self.pbest_cost
        self.pbest[better] = self.x[better]
        self.pbest_cost[better] = cost[better]

    def finish(self) -> dict[str, Any]:
        return {}


run = Algorithm("pso", PSOSwarm, PSOParams)
