"""ACO: ant colony optimisation for continuous domains (ACO_R, Socha & Dorigo 2008) on the
Cartesian waypoints (the paper's ACO baseline, [32]), vectorised over the ants.

The pheromone is an archive of the k best paths found so far (each a leg's N waypoints in the
leg's search box), sorted by cost. Each iteration P ants build P new paths (P evaluations,
the common budget rule): ant a picks a guiding archive path l, then samples every coordinate
from a Gaussian centred on that path's coordinate with standard deviation

    sigma_l,i = xi * sum_e |s_e,i - s_l,i| / (k - 1)

(the archive's spread around path l: wide early, narrowing as the archive converges, which
plays the role of pheromone evaporation). The new paths join the archive and the k best
survive. Coordinates leaving the box are mirrored back. The first iteration's P paths
(``planner.algorithms.pso.initial_paths``: by default the same initial path distribution as
SPSO/DE/GSPSODE) fill the archive with their k best.

Table 2's parameters, as far as they apply: the choice of the guiding path is the ant's
transition rule p_l ~ tau_l^alpha * eta_l^beta with

- tau_l the pheromone of archive rank l: ACO_R's rank weight exp(-(l-1)^2 / (2 q^2 k^2)),
  q = 0.5; alpha = 10 (Table 2) sharpens it (the same as q / sqrt(alpha) = 0.16: strongly
  elitist, as a pheromone factor of 10 is on a lattice);
- eta_l the heuristic desirability 1 / cost_l, beta = 1 (Table 2).

The guiding factor gamma = 1 and initial pheromone tau0 = 1.2 belong to lattice ACO (a guide
towards the goal node, a uniform initial table); ACO_R has neither (its paths end at b by
construction, its initial pheromone is the random first archive), so they are not used.

Archive size and xi: Socha & Dorigo use k = 50 and xi = 0.85. We keep k = 50; xi sets the
trade-off here. Jittering all 75 coordinates by the archive spread at once easily makes a path
longer and sharper than its guide, so with a large xi the archive improves rarely (at 0.85 some
legs never improve on their initial best), while a small xi collapses the archive early (at
0.1 every scene-2 leg ends infeasible). xi = 0.5 was the best of {0.1, 0.2, 0.35, 0.5, 0.7,
0.85} on scenes 1 and 2 at P = I = 100-200 (tuned up, not down). A lattice ACO with all four
Table 2 parameters was also tried and dropped: with P x M x N node choices per iteration
(M ~ 150 lattice nodes per station) it ran ~30x slower than the cost evaluations and ended
infeasible on the stair legs.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.algorithms.base import Algorithm, AlgorithmParams, Tracker, mirror
from planner.algorithms.pso import seeded_paths
from planner.errors import PlanError
from planner.problem import LegProblem


@dataclass(frozen=True)
class ACOParams(AlgorithmParams):
    """See the module docstring: rank weight locality ``q`` sharpened by ``alpha``, heuristic
    1 / cost to the power ``beta``, sampling spread ``xi``, an archive of ``archive`` paths
    (None: the population)."""

    alpha: float = 10.0
    beta: float = 1.0
    q: float = 0.5
    xi: float = 0.5
    archive: int | None = 50
    init: str = "spherical"

    CHOICES = {"init": ("spherical", "box")}

    def __post_init__(self) -> None:
        # every population is >= 4, so the archive min(P, archive) holds >= 2 paths iff this does
        if self.archive is not None and self.archive < 2:
            raise PlanError(f"aco: archive must hold at least 2 paths, got {self.archive}")


DEFAULTS = ACOParams().as_dict()


class ACOArchive:
    """The archive of the k best paths (the pheromone); ``step`` is one iteration of n ants."""

    def __init__(self, problem: LegProblem, tracker: Tracker, n: int, rng: np.random.Generator, params: ACOParams,
                 seeds: np.ndarray | None = None) -> None:
        self.tracker, self.n, self.rng, self.p = tracker, n, rng, params
        self.k = min(n, int(params.archive)) if params.archive is not None else n
        self.N = problem.n_waypoints
        self.lo = np.tile(problem.box[0], self.N)
        self.hi = np.tile(problem.box[1], self.N)
        x = seeded_paths(problem, n, rng, params.init, seeds)
        cost = tracker.evaluate(x)
        order = np.argsort(cost, kind="stable")[:self.k]
        self.arch, self.arch_cost = x.reshape(n, -1)[order], cost[order]

    def step(self) -> None:
        p, k, n = self.p, self.k, self.n
        prob = guide_probabilities(self.arch_cost, float(p.alpha), float(p.beta), float(p.q))
        guide = self.rng.choice(k, size=n, p=prob)
        rows, inv = np.unique(guide, return_inverse=True)
        sigma = float(p.xi) * _spread(self.arch, rows)[inv]
        ants = self.arch[guide] + sigma * self.rng.normal(0.0, 1.0, sigma.shape)
        ants = mirror(ants, self.lo, self.hi)
        acost = self.tracker.evaluate(ants.reshape(n, self.N, 3))
        pool = np.concatenate([self.arch, ants])
        pool_cost = np.concatenate([self.arch_cost, acost])
        keep = np.argsort(pool_cost, kind="stable")[:k]
        self.arch, self.arch_cost = pool[keep], pool_cost[keep]

    def finish(self) -> dict[str, Any]:
        return {}


run = Algorithm("aco", ACOArchive, ACOParams)


def guide_probabilities(cost_sorted: np.ndarray, alpha: float, beta: float, q: float) -> np.ndarray:
    """p_l ~ tau_l^alpha eta_l^beta over an archive sorted by cost (best first)."""
    k = len(cost_sorted)
    rank = np.arange(k)
    log_tau = -(rank ** 2) / (2.0 * (q * k) ** 2)
    # eta = 1 / cost; costs are > 0 for any real path (length > 0), guard anyway
    log_eta = -np.log(np.maximum(cost_sorted, 1e-12))
    lp = alpha * log_tau + beta * log_eta
    p = np.exp(lp - lp.max())
    prob: np.ndarray = p / p.sum()
    return prob


def _spread(archive: np.ndarray, rows: np.ndarray, chunk: int = 64) -> np.ndarray:
    """sum_e |s_e - s_l| / (k - 1) for each l in ``rows`` -> (len(rows), D)."""
    k = len(archive)
    out = np.empty((len(rows), archive.shape[1]))
    for s in range(0, len(rows), chunk):
        r = rows[s:s + chunk]
        out[s:s + chunk] = np.abs(archive[None, :, :] - archive[r][:, None, :]).sum(axis=1) / max(k - 1, 1)
    return out
