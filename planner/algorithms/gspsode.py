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
from typing import Any

import numpy as np

from planner.algorithms import de as de_mod
from planner.algorithms import spso as spso_mod
from planner.algorithms.base import Algorithm, Tracker
from planner.errors import PlanError
from planner.problem import LegProblem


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

    def __post_init__(self) -> None:
        n_round = self.n_round
        if isinstance(n_round, bool) or not isinstance(n_round, (int, np.integer)) or n_round < 1:
            raise PlanError(f"gspsode: n_round must be an integer >= 1, got {n_round!r}")
        if self.base_scope not in ("round", "first"):
            raise PlanError(f"gspsode: base_scope must be 'round' or 'first', got {self.base_scope!r}")

    def de_player(self) -> de_mod.DEParams:
        return de_mod.DEParams(CR=self.CR, F=self.F, encoding="spherical", seed_frac=self.seed_frac,
                               seed_sigma=self.seed_sigma)


DEFAULTS = GSPSODEParams().as_dict()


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


Solution = tuple[np.ndarray, float]  # a spherical vector and its cost


class Game:
    """The two players and their bargaining (steps I-VI of the module docstring); ``step`` is
    one iteration of both players (P evaluations), and a round's last step bargains."""

    def __init__(self, problem: LegProblem, tracker: Tracker, n: int, rng: np.random.Generator, params: GSPSODEParams,
                 seeds: np.ndarray | None = None) -> None:
        """``seeds``: (K, N, 3) Cartesian seed paths for both players (None: the paper's random
        initialisation)."""
        self.p = params
        n1 = n // 2  # step I: both players on the same encoding, P evaluations per iteration
        self.swarm = spso_mod.SPSOPlayer(problem, tracker, n1, rng, params, seeds)
        self.dep = de_mod.DEPlayer(problem, tracker, n - n1, rng, params.de_player(), seeds)
        # step II: first disagreement point = the better initial best, for both players
        self.v1 = self.v2 = min(self.swarm.last_best, self.dep.last_best, key=lambda s: s[1])
        self.leader: np.ndarray | None = None
        self.base: np.ndarray | None = None
        self.M1: list[Solution] = []  # this round's elites (Eq. 15)
        self.M2: list[Solution] = []
        self.history: list[tuple[int, int, float, float]] = []

    def step(self) -> None:
        """Step III: one iteration of both players, steered by the bargained pair in the round's
        first iteration (or all of it, ``base_scope="round"``)."""
        use = not self.M1 or self.p.base_scope == "round"
        self.M1.append(self.swarm.step(self.leader if use else None))
        self.M2.append(self.dep.step(self.base if use else None))
        if len(self.M1) == self.p.n_round:
            self._bargain()

    def _bargain(self) -> None:
        """Steps IV-VI: bargain over the round's elites, hand each player the other's elite,
        swap the disagreement points."""
        i, j = nash_bargain(np.array([m[1] for m in self.M1]), np.array([m[1] for m in self.M2]),
                            self.v1[1], self.v2[1])
        x1 = self.v1 if i < 0 else self.M1[i]
        x2 = self.v2 if j < 0 else self.M2[j]
        self.base, self.leader = x1[0], x2[0]  # Eqs. 19, 20
        self.v1, self.v2 = x2, x1  # Eq. 21
        self.history.append((i, j, x1[1], x2[1]))
        self.M1, self.M2 = [], []

    def finish(self) -> dict[str, Any]:
        """A round cut short by the budget, a stall or a stop request is bargained too, so
        ``bargains`` records every round played."""
        if self.M1:
            self._bargain()
        return {"rounds": len(self.history), "bargains": self.history}


run = Algorithm("gspsode", Game, GSPSODEParams)
