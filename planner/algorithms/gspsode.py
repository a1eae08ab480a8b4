"""GSPSODE: SPSO and DE as two players of a Nash bargaining game (paper Section 3.4, Eqs. 15-21).

Procedure as implemented:

1. Both players start on the same spherical encoding (``planner.encoding``): player 1 is the
   SPSO swarm (``P // 2`` particles), player 2 the DE population (``P - P // 2``), so one
   iteration costs P evaluations like every other algorithm (``planner.algorithms.base``).
   Their initial evaluation is iteration 1.
2. The disagreement point of the first round is the better of the two players' best initial
   solutions, for both players: v1 = v2 (step II).
3. A round: both players run ``n_round`` iterations; after each iteration each stores its
   population's best solution and cost (M1 for SPSO, M2 for DE; Eq. 15).
4. The feasible set is M1 x M2 (Eq. 16). The bargaining solution (Eqs. 17-18) maximises the
   product of gains (v1 - c1)(v2 - c2) over pairs whose gains are both >= 0 (individual
   rationality, Eq. 8's x >= v read for minimisation: a gain is v - cost).
5. x1* (an SPSO elite) becomes DE's base vector (Eq. 19, replacing X_r1 of rand/1) and x2* (a
   DE elite) becomes SPSO's leader (Eq. 20, replacing the global best) in the next iteration,
   the first of the next round; then both players use their own operators again (rand/1,
   global best). The disagreement point of the next round is swapped: v1 = x2*, v2 = x1*
   (Eq. 21).
6. The result is the best path evaluated during the whole run (never worse than the better
   of x1*, x2*, step VII).

Interpretations of the paper's text (it leaves these open):

- Which player is "first": SPSO (the paper lists "SPSO and DE"); Eqs. 19-20 then say each
  player is steered by the other's elite, which is the point of the game.
- "N" in steps III-V is the round length, not the waypoint count N = 25: ``n_round``, default
  10. Table 2's "MaxIter = 1000, MaxFES = 2000" cannot be reconciled with P = I = 500 and are
  not used; the budget is P x I evaluations like every algorithm.
- M_k holds min(pop_k) of each iteration (Eq. 15): for SPSO the best *current* particle, not
  the personal or global best; for DE (greedy selection) that is its best member. A
  disagreement point is a solution with its cost (x1*, x2* must be vectors for Eqs. 19-20).
- Gains for minimisation are v - cost. Eq. 8 requires the disagreement point to be in the
  feasible set, so each player's set is M_k plus its disagreement point (gain 0). When no
  elite of a player beats its disagreement point, that player's component stays v_k (Eq. 18
  is the case where neither does). Ties of the product (e.g. 0 when one player falls back)
  are broken by the larger sum of gains, then by the earliest iteration.
- Because the two gains depend on separate coordinates, the product is maximised by each
  player's best rational elite: the bargaining solution is (best of M1 u {v1}, best of
  M2 u {v2}) measured against the swapped disagreement point. ``nash_bargain`` nevertheless
  evaluates the product over the whole set, as the paper states it.
- x1*, x2* steer "the next iteration" (the paper's words): the first iteration of the next
  round only (``base_scope="first"``, the default). ``base_scope="round"`` uses them for every
  iteration of the round; measured on scenes 1 and 3 (P = I = 200, 3 seeds) that is much worse
  (mean cost 105 vs 81 and 115 vs 87): DE/best-style search around a fixed base vector and a
  swarm pulled to a fixed leader stagnate.
- SPSO's inertia w = 1 is damped by 0.98 per iteration (see ``planner.algorithms.spso``).
- The "protocol condition" of step VII is the evaluation budget (or a stop request).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.algorithms import de as de_mod
from planner.algorithms import spso as spso_mod
from planner.algorithms.base import AlgorithmResult, Tracker, check_run_args
from planner.errors import PlanError


@dataclass(frozen=True)
class GSPSODEParams(spso_mod.SPSOParams):
    """The SPSO player's parameters (with the seeding's), the DE player's ``CR`` and ``F``, the
    bargaining period ``n_round`` (iterations per round) and ``base_scope``: whether the DE
    player's base vector is the bargained leader of the ``first`` round only or of every ``round``."""

    CR: float = de_mod.DEParams.CR
    F: float = de_mod.DEParams.F
    n_round: int = 10
    base_scope: str = "first"

    CHOICES = {"base_scope": ("first", "round")}

    def de_player(self) -> de_mod.DEParams:
        return de_mod.DEParams(CR=self.CR, F=self.F, encoding="spherical", seed_frac=self.seed_frac,
                               seed_sigma=self.seed_sigma)


DEFAULTS = GSPSODEParams().as_dict()

#: smallest population: the DE player needs P - P//2 >= 4
MIN_POPULATION = 8


def nash_bargain(c1: np.ndarray, c2: np.ndarray, v1: float, v2: float) -> tuple[int, int]:
    """Nash bargaining over (M1 u {v1}) x (M2 u {v2}) for minimisation (Eqs. 16-18).

    ``c1``, ``c2``: costs of the elites in M1, M2. Returns (i, j): indices into M1 and M2, or
    -1 for "keep the disagreement point" on that side. Maximises (v1 - c1_i)(v2 - c2_j) over
    pairs with both gains >= 0; ties by the sum of gains, then by the smallest indices.
    """
    g1 = v1 - np.concatenate([np.asarray(c1, float), [v1]])  # last entry: the disagreement point
    g2 = v2 - np.concatenate([np.asarray(c2, float), [v2]])
    prod = np.outer(g1, g2)
    total = g1[:, None] + g2[None, :]
    rational = (g1[:, None] >= 0) & (g2[None, :] >= 0)  # (v1, v2) itself is always rational
    prod = np.where(rational, prod, -np.inf)
    best = prod.max()
    cand = np.argwhere(prod == best)
    k = int(np.argmax(total[cand[:, 0], cand[:, 1]]))  # first max: smallest indices among ties
    i, j = (int(x) for x in cand[k])
    return (-1 if i == len(g1) - 1 else i), (-1 if j == len(g2) - 1 else j)


def run(problem, population: int, iterations: int, rng: np.random.Generator,
        params: dict | None = None, callback=None, seeds: np.ndarray | None = None,
        stall: int | None = None) -> AlgorithmResult:
    """``seeds``: (K, N, 3) Cartesian seed paths for both players (None: the paper's random
    initialisation). Seeds are scored first, so the result never costs more than the best."""
    population, iterations = check_run_args(population, iterations, MIN_POPULATION)
    p = GSPSODEParams.from_dict(params, "gspsode")
    n_round = p.n_round
    if isinstance(n_round, bool) or not isinstance(n_round, (int, np.integer)) or n_round < 1:
        raise PlanError(f"gspsode: n_round must be an integer >= 1, got {n_round!r}")
    if p.base_scope not in ("round", "first"):
        raise PlanError(f"gspsode: base_scope must be 'round' or 'first', got {p.base_scope!r}")
    tr = Tracker(problem, population, iterations, callback, "gspsode", seeds=seeds, stall=stall)
    n1 = population // 2
    swarm = spso_mod.SPSOPlayer(problem, tr, n1, rng, p, seeds)
    dep = de_mod.DEPlayer(problem, tr, population - n1, rng,
                          p.de_player(), seeds)
    # step II: first disagreement point = the better initial best, for both players
    v = min(swarm.last_best, dep.last_best, key=lambda s: s[1])
    v1 = v2 = v
    leader = base = None
    rounds = 0
    history = []
    done = tr.end_iteration()
    while not done:
        M1, M2 = [], []
        for it in range(n_round):
            use = it == 0 or p.base_scope == "round"
            M1.append(swarm.step(leader if use else None))
            M2.append(dep.step(base if use else None))
            done = tr.end_iteration()
            if done:
                break
        i, j = nash_bargain(np.array([m[1] for m in M1]), np.array([m[1] for m in M2]), v1[1], v2[1])
        x1 = v1 if i < 0 else M1[i]
        x2 = v2 if j < 0 else M2[j]
        base, leader = x1[0], x2[0]  # Eqs. 19, 20
        v1, v2 = x2, x1  # Eq. 21
        rounds += 1
        history.append((i, j, x1[1], x2[1]))
    return tr.result(rounds=rounds, bargains=history)
