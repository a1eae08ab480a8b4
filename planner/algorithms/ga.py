"""GA: real-coded genetic algorithm on the Cartesian waypoints (the paper's GA baseline, [31]).

An individual is a leg's N waypoints (N, 3) in the leg's search box (``LegProblem.box``),
initialised like PSO's (``planner.algorithms.pso.initial_paths``: by default the same initial
path distribution as SPSO/DE/GSPSODE). One generation makes P offspring (P
evaluations, the common budget rule):

1. Selection: binary tournament (``tournament`` = 2) on cost, with replacement.
2. Crossover: consecutive selected parents are paired; with probability ``Pc`` (Table 2: 0.2)
   a pair is recombined by simulated binary crossover (SBX, Deb & Agrawal 1995, distribution
   index ``eta_c`` = 15, each gene recombined with probability 0.5), otherwise the children
   are copies of the parents.
3. Mutation: each gene (coordinate) mutates with probability ``Pm`` (Table 2: 0.2) by adding
   Gaussian noise N(0, (sigma_k * unit)^2), where ``unit`` is the leg's mean waypoint spacing
   chord / (N + 1) (``sigma_unit="spacing"``; ``"box"`` uses each axis' box extent) and
   sigma_k shrinks linearly from ``sigma`` to ``sigma_end`` over the run (the shrinking
   Gaussian mutation of MATLAB's ``ga``, the paper's platform). Genes leaving the box are
   mirrored back inside.
4. Survivor selection with elitism: parents and offspring are merged and the best P survive
   ((mu + lambda), so the best path is never lost).

Interpretations: Table 2 gives only Pc and Pm. Pc is read per parent pair and Pm per gene;
with Pm per individual 0.8 x 0.8 = 64 % of the offspring would be unchanged copies that
spend evaluations on known costs. SBX's eta_c = 15 is Deb's usual value. The mutation scale is
not in the paper; it was chosen to make the GA as good as we could on scenes 1 and 2 at
P = I = 100-200 (tuned up, not down): a fraction of the box range (0.1, a common textbook
start, ~40 % worse; 0.01 good on scene 1 but never feasible on scene 2, whose leg boxes are
60 m long, so 0.01 of x is 0.6 m but 0.045 m across) lost to the waypoint spacing unit, where
0.2 -> 0.005 was the best of {0.05, 0.1, 0.2, 0.3, 0.6} on both scenes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.algorithms.base import Algorithm, AlgorithmParams, Tracker, mirror
from planner.algorithms.pso import box_bounds, seeded_paths
from planner.errors import PlanError
from planner.problem import LegProblem


@dataclass(frozen=True)
class GAParams(AlgorithmParams):
    """Real-coded GA: crossover and mutation probabilities ``Pc``/``Pm``, SBX index ``eta_c``,
    Gaussian mutation step from ``sigma`` to ``sigma_end`` over the run in units of
    ``sigma_unit`` (``spacing``: the chord over N + 1; ``box``: the leg's box), tournament size."""

    Pc: float = 0.2
    Pm: float = 0.2
    eta_c: float = 15.0
    sigma: float = 0.2
    sigma_end: float = 0.005
    tournament: int = 2
    init: str = "spherical"
    sigma_unit: str = "spacing"

    CHOICES = {"init": ("spherical", "box"), "sigma_unit": ("spacing", "box")}


DEFAULTS = GAParams().as_dict()


def tournament_select(cost: np.ndarray, n: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` winners of ``size``-way tournaments (lowest cost wins)."""
    entrants = rng.integers(0, len(cost), size=(n, size))
    winners: np.ndarray = entrants[np.arange(n), np.argmin(cost[entrants], axis=1)]
    return winners


def sbx(p1: np.ndarray, p2: np.ndarray, eta: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Simulated binary crossover of parent arrays (same shape), each gene with probability 0.5
    (unbounded form; the caller mirrors children into the box)."""
    u = rng.random(p1.shape)
    beta = np.where(u <= 0.5, (2 * u) ** (1 / (eta + 1)), (1 / (2 * (1 - u))) ** (1 / (eta + 1)))
    swap = rng.random(p1.shape) < 0.5
    beta = np.where(swap, beta, 1.0)  # beta = 1 leaves the gene pair unchanged
    c1 = 0.5 * ((1 + beta) * p1 + (1 - beta) * p2)
    c2 = 0.5 * ((1 - beta) * p1 + (1 + beta) * p2)
    return c1, c2


class GAPopulation:
    """The population; ``step`` is one generation (n offspring, n evaluations)."""

    def __init__(self, problem: LegProblem, tracker: Tracker, n: int, rng: np.random.Generator, params: GAParams,
                 seeds: np.ndarray | None = None) -> None:
        self.tracker, self.n, self.rng, self.p = tracker, n, rng, params
        self.lo, self.hi = box_bounds(problem)
        if params.sigma_unit == "box":
            self.span = self.hi - self.lo
        elif params.sigma_unit == "spacing":
            self.span = np.full_like(self.lo, problem.chord / (problem.n_waypoints + 1))
        else:
            raise PlanError(f"ga: sigma_unit must be 'box' or 'spacing', got {params.sigma_unit!r}")
        self.x = seeded_paths(problem, n, rng, params.init, seeds)
        self.cost = tracker.evaluate(self.x)
        self.gen = 1

    def step(self) -> None:
        p, P, rng = self.p, self.n, self.rng
        frac = self.gen / max(self.tracker.iterations - 1, 1)
        sigma = p.sigma + (p.sigma_end - p.sigma) * frac
        sel = tournament_select(self.cost, P + (P % 2), int(p.tournament), rng)
        a, b = self.x[sel[0::2]], self.x[sel[1::2]]
        c1, c2 = sbx(a, b, float(p.eta_c), rng)
        do = rng.random(len(a)) < p.Pc
        c1 = np.where(do[:, None, None], c1, a)
        c2 = np.where(do[:, None, None], c2, b)
        kids = np.concatenate([c1, c2])[:P]
        mutate = rng.random(kids.shape) < p.Pm
        kids = kids + mutate * rng.normal(0.0, 1.0, kids.shape) * (sigma * self.span)
        kids = mirror(kids, self.lo, self.hi)
        kcost = self.tracker.evaluate(kids)
        pool = np.concatenate([self.x, kids])
        pool_cost = np.concatenate([self.cost, kcost])
        keep = np.argsort(pool_cost, kind="stable")[:P]
        self.x, self.cost = pool[keep], pool_cost[keep]
        self.gen += 1

    def finish(self) -> dict[str, Any]:
        return {}


run = Algorithm("ga", GAPopulation, GAParams)
