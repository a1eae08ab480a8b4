"""DE: differential evolution, rand/1/bin with greedy selection (paper Section 3.3, Eqs. 13-14).

    U_i = X_r1 + F (X_r2 - X_r3),  i, r1, r2, r3 distinct             (Eq. 13)
    X'_i,j = U_i,j if rand_j <= CR or j = j_rand, else X_i,j          (Eq. 14)
    X_i <- X'_i if cost(X'_i) <= cost(X_i)                            (greedy selection)

On the spherical encoding of ``planner.encoding`` by default (the same one SPSO and GSPSODE
use, so DE, SPSO and GSPSODE differ only in their search operators); ``encoding="cartesian"``
runs it on the waypoints directly. Trial components outside the bounds are mirrored back.
Table 2: CR = 0.9, F = 0.5. Its "r = 0.98" is not explained in the paper and is not used.
GSPSODE passes ``base`` (the bargained x1*) to replace X_r1 (Eq. 19).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.algorithms.base import Algorithm, SeedParams, Tracker, seeded_spherical
from planner.encoding import _jit
from planner.errors import PlanError
from planner.problem import LegProblem


@dataclass(frozen=True)
class DEParams(SeedParams):
    """DE/rand/1/bin: crossover rate ``CR``, differential weight ``F``; ``encoding`` spherical
    (the paper's segment vectors) or cartesian (waypoints in the leg's box)."""

    CR: float = 0.9
    F: float = 0.5
    encoding: str = "spherical"

    CHOICES = {"encoding": ("spherical", "cartesian")}


DEFAULTS = DEParams().as_dict()


def distinct_indices(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """(n, k) indices: row i holds k distinct values in [0, n), all different from i, drawn
    uniformly without rejection (draw from the n - 1 - j values left, then step over the
    already excluded ones in ascending order)."""
    if n < k + 1:
        raise PlanError(f"DE needs a population of at least {k + 1}, got {n}")
    out = np.empty((n, k), dtype=np.int64)
    _distinct(rng.random((n, k)), out)
    return out


@_jit
def _distinct(u: np.ndarray, out: np.ndarray) -> None:
    n, k = out.shape
    excl = np.empty(k + 1, dtype=np.int64)
    for i in range(n):
        excl[0] = i
        m = 1
        for j in range(k):
            d = int(u[i, j] * (n - 1 - j))
            for q in range(m):  # excl[:m] is sorted ascending
                if d >= excl[q]:
                    d += 1
            out[i, j] = d
            q = m  # insert d keeping excl sorted
            while q > 0 and excl[q - 1] > d:
                excl[q] = excl[q - 1]
                q -= 1
            excl[q] = d
            m += 1


@_jit
def de_trial(x: np.ndarray, r: np.ndarray, base: np.ndarray, use_base: bool, F: float, ucross: np.ndarray,
             CR: np.float32, jrand: np.ndarray, lo: np.ndarray, hi: np.ndarray, out: np.ndarray) -> None:
    """Trial vectors (Eqs. 13-14, or 19 with ``use_base``), mirrored into the bounds. Component
    (j, k) of trial i comes from the mutant if ucross[i, 3j + k] <= CR or 3j + k == jrand[i]."""
    n, N, K = x.shape
    for i in range(n):
        for j in range(N):
            for k in range(K):
                if ucross[i, j * K + k] <= CR or j * K + k == jrand[i]:
                    b = base[j, k] if use_base else x[r[i, 0], j, k]
                    u = b + F * (x[r[i, 1], j, k] - x[r[i, 2], j, k])
                    a = lo[j, k]
                    h = hi[j, k]
                    if u < a:
                        u = 2 * a - u
                    elif u > h:
                        u = 2 * h - u
                    if u < a:
                        u = a
                    elif u > h:
                        u = h
                else:
                    u = x[i, j, k]
                out[i, j, k] = u


class DEPlayer:
    """One DE population; ``step`` is one generation (n evaluations). Used by DE and GSPSODE."""

    def __init__(self, problem: LegProblem, tracker: Tracker, n: int, rng: np.random.Generator, params: DEParams,
                 seeds: np.ndarray | None = None) -> None:
        """``seeds``: (K, N, 3) Cartesian seed paths for the initial population."""
        self.problem, self.tracker, self.n, self.rng, self.p = problem, tracker, n, rng, params
        self.spherical = params.encoding == "spherical"
        if params.encoding not in ("spherical", "cartesian"):
            raise PlanError(f"de: encoding must be 'spherical' or 'cartesian', got {params.encoding!r}")
        N = problem.n_waypoints
        if self.spherical:
            self.x, self.lo, self.hi = seeded_spherical(problem, seeds, n, rng, params.seed_frac,
                                                        params.seed_sigma)
        else:
            self.lo, self.hi = problem.xl.reshape(N, 3), problem.xu.reshape(N, 3)
            self.x = problem.random_cartesian(n, rng)
            if seeds is not None and len(seeds):
                k = min(len(seeds), n)
                self.x[:k] = seeds[:k]
        self.cost = self._evaluate(self.x)
        i = int(np.argmin(self.cost))
        self.last_best = (self.x[i].copy(), float(self.cost[i]))

    def _evaluate(self, x: np.ndarray) -> np.ndarray:
        if self.spherical:
            return self.tracker.evaluate_spherical(x)
        return self.tracker.evaluate(x)

    def step(self, base: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """One generation; ``base`` replaces X_r1 for every trial (GSPSODE, Eq. 19). Returns the
        best individual of the population after selection (Eq. 15)."""
        n, D = self.n, self.x.shape[1] * 3
        r = distinct_indices(n, 3, self.rng)
        ucross = self.rng.random((n, D), dtype=np.float32)
        jrand = self.rng.integers(0, D, size=n)
        trial = np.empty_like(self.x)
        de_trial(self.x, r, self.x[0] if base is None else np.ascontiguousarray(base, dtype=np.float64),
                 base is not None, float(self.p.F), ucross, np.float32(self.p.CR), jrand, self.lo, self.hi, trial)
        tc = self._evaluate(trial)
        keep = tc <= self.cost
        self.x[keep] = trial[keep]
        self.cost[keep] = tc[keep]
        i = int(np.argmin(self.cost))
        self.last_best = (self.x[i].copy(), float(self.cost[i]))
        return self.last_best

    def finish(self) -> dict[str, Any]:
        return {}


run = Algorithm("de", DEPlayer, DEParams)
