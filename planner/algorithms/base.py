"""What every algorithm shares: the driver, the run signature, the result, budget bookkeeping, bounds.

The split follows pymoo's ``minimize`` over an algorithm's ``_initialize_infill`` /
``_infill``/``_advance`` and scipy's ``differential_evolution`` (one small public function
returning a result object): an algorithm is a **player** (one population on one leg) and a
parameter class; ``drive`` owns everything else (argument checks, the ``Tracker``, the loop,
the termination, the result), so no algorithm module repeats it::

    run = Algorithm("spso", SPSOPlayer, SPSOParams)      # in planner/algorithms/spso.py
    run(problem, population, iterations, rng, params=None, callback=None, seeds=None,
        stall=None) -> AlgorithmResult                  # = drive(SPSOPlayer, SPSOParams, ...)

A player (``Player``) is built by ``factory(problem, tracker, population, rng, params, seeds)``,
which evaluates its initial population through the tracker; ``step()`` is one iteration;
``finish()`` returns the algorithm's own result fields (``AlgorithmResult.extra``).

``params``: a dict of the algorithm's tuning parameters (or its ``AlgorithmParams`` dataclass,
``SPSOParams``, ``DEParams``...; ``DEFAULTS`` is the dict of their defaults), checked by
``AlgorithmParams.from_dict``. The smallest population of each algorithm is the registry's
(``planner.algorithms.min_population``).

Budget rule (the same for all algorithms): a run gets exactly ``population * iterations`` cost
evaluations, ``population`` per iteration, and the evaluation of the initial population IS
iteration 1. So an algorithm evaluates its initial population, then does ``iterations - 1``
update steps of ``population`` evaluations each. GSPSODE splits the population between its
two players (P//2 for SPSO, P - P//2 for DE), so it uses the same P per iteration.
``callback(iteration, best_cost)`` is called after every iteration (1-based); returning True
stops the run (``AlgorithmResult.stopped``). ``curve[i]`` is the best cost found up to and
including iteration i + 1.

``Tracker`` does the counting and refuses to go over budget, so no algorithm can take more
evaluations than another.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Protocol, TypeVar, overload

import numpy as np

from planner.algorithms import min_population
from planner.errors import PlanError

if TYPE_CHECKING:  # annotations only: a leg's result (AlgorithmResult) unpickles without the cost kernels
    from planner.problem import LegProblem

Callback = Callable[[int, float], "bool | None"]


@dataclass
class AlgorithmResult:
    best_w: np.ndarray  # (N, 3) Cartesian waypoints of the best path found
    best_cost: float
    curve: list[float]  # best cost so far after each iteration
    evaluations: int
    wall_s: float
    stopped: bool = False  # True if the callback stopped the run early
    algorithm: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    message: str = ""  # why the run ended: budget used, no improvement (``stall``), stopped by request


def check_run_args(population: int, iterations: int, smallest_population: int) -> tuple[int, int]:
    """``population`` (at least ``smallest_population``) and ``iterations`` (at least 1) as ints."""
    for name, val, lo in (("population", population, smallest_population), ("iterations", iterations, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise PlanError(f"{name} must be an integer >= {lo}, got {val!r}")
    return int(population), int(iterations)


P = TypeVar("P", bound="AlgorithmParams")
Pc = TypeVar("Pc", bound="AlgorithmParams", contravariant=True)


@dataclass(frozen=True)
class AlgorithmParams:
    """An algorithm's tuning parameters: one frozen dataclass per algorithm (``SPSOParams``,
    ``DEParams``...), whose defaults are the algorithm's. Users pass a plain dict (CLI, REST,
    benchmarks); ``from_dict`` turns it into the dataclass and refuses unknown names (a typo
    silently ignored would make a benchmark compare the wrong thing), values of the wrong type
    and, through each class's ``CHOICES``, strings outside their options."""

    #: allowed values of the string parameters
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {}

    @classmethod
    def from_dict(cls: type[P], params: Mapping[str, Any] | AlgorithmParams | None, algorithm: str) -> P:
        if isinstance(params, cls):
            return params
        if isinstance(params, AlgorithmParams):
            params = params.as_dict()
        kinds = {f.name: str(f.type) for f in fields(cls)}
        values = {}
        for k, v in (params or {}).items():
            if k not in kinds:
                raise PlanError(f"{algorithm}: unknown parameter {k!r} (known: {', '.join(sorted(kinds))})")
            values[k] = _checked(algorithm, k, v, kinds[k], cls.CHOICES.get(k))
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _checked(algorithm: str, name: str, value: Any, kind: str, choices: tuple[str, ...] | None) -> Any:
    """``value`` as the parameter's type (``float``, ``int``, ``str``; ``| None`` allows None)."""
    if value is None and "None" in kind:
        return None
    if kind.startswith("float"):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(value)):
            raise PlanError(f"{algorithm}: parameter {name!r} must be a finite number, got {value!r}")
        return float(value)
    if kind.startswith("int"):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise PlanError(f"{algorithm}: parameter {name!r} must be an integer, got {value!r}")
        return int(value)
    if choices is not None and value not in choices:
        raise PlanError(f"{algorithm}: {name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


@dataclass(frozen=True)
class SeedParams(AlgorithmParams):
    """A seeded initial population (``seeded_spherical``): the share of members that start as
    noisy copies of the seeds and the noise, as a fraction of each variable's range."""

    seed_frac: float = 0.5
    seed_sigma: float = 0.01


class Tracker:
    """Counts evaluations against the budget, keeps the best path, the curve and the clock."""

    def __init__(self, problem: LegProblem, population: int, iterations: int, callback: Callback | None = None,
                 algorithm: str = "", seeds: np.ndarray | None = None, stall: int | None = None) -> None:
        """``seeds``: (K, N, 3) Cartesian seed paths (``planner.seeding``), scored first, outside
        the P x I budget (counted as ``seed_evaluations``, not in ``evaluations``), so the run's
        best can never cost more than its best seed.
        ``stall``: end the run when ``stall`` iterations in a row did not lower the best cost
        (None: always use the whole budget, the paper's protocol)."""
        if stall is not None and (isinstance(stall, bool) or not isinstance(stall, (int, np.integer)) or stall < 1):
            raise PlanError(f"stall must be an integer >= 1 or None, got {stall!r}")
        self.stall = stall
        self.message = ""
        self.problem = problem
        self.population, self.iterations = population, iterations
        n_seeds = 0 if seeds is None else len(seeds)
        self.budget = population * iterations
        self.callback = callback
        self.algorithm = algorithm
        self.evaluations = 0
        self.iteration = 0
        self.best_cost = np.inf
        self.best_w = problem.straight_line()
        self.curve: list[float] = []
        self.stopped = False
        self.t0 = time.perf_counter()
        self.seed_cost: np.ndarray | None = None
        self.seed_evaluations = 0
        if n_seeds:
            self.seed_cost = self._score_seeds(np.asarray(seeds, dtype=np.float64))

    def _score_seeds(self, W: np.ndarray) -> np.ndarray:
        costs = self.problem.evaluate(W)
        self.seed_evaluations += len(W)
        self._keep_best(costs, lambda i: W[i])
        return costs

    def evaluate(self, W: np.ndarray) -> np.ndarray:
        """Score Cartesian waypoint sets (P, N, 3), counting them and updating the best."""
        return self._counted(W, self.problem.evaluate, lambda i: W[i])

    def evaluate_spherical(self, S: np.ndarray) -> np.ndarray:
        """Score spherical vectors (P, N, 3) (SPSO/DE/GSPSODE), counting and updating the best."""
        return self._counted(S, self.problem.evaluate_spherical, lambda i: self.problem.to_cartesian(S[i:i + 1])[0])

    def _counted(self, X: np.ndarray, score: Callable[[np.ndarray], np.ndarray],
                 waypoints_of: Callable[[int], np.ndarray]) -> np.ndarray:
        """``score(X)``, refused if it would exceed the budget, counted, the best kept."""
        n = X.shape[0]
        if self.evaluations + n > self.budget:
            raise RuntimeError(f"{self.algorithm}: evaluation budget {self.budget} exceeded")
        costs = score(X)
        self.evaluations += n
        self._keep_best(costs, waypoints_of)
        return costs

    def _keep_best(self, costs: np.ndarray, waypoints_of: Callable[[int], np.ndarray]) -> None:
        """Take member ``i = argmin(costs)`` as the best path if it beats it; ``waypoints_of(i)``
        gives its (N, 3) Cartesian waypoints (converted only when it is kept)."""
        i = int(np.argmin(costs))
        if costs[i] < self.best_cost:
            self.best_cost = float(costs[i])
            self.best_w = np.array(waypoints_of(i), dtype=np.float64)

    def end_iteration(self) -> bool:
        """Close an iteration: record the curve, report; True if the run must stop."""
        self.iteration += 1
        self.curve.append(self.best_cost)
        if self.callback is not None and self.callback(self.iteration, self.best_cost):
            self.stopped = self.iteration < self.iterations
            self.message = "stopped by request" if self.stopped else self._budget_message()
            return True
        if self.iteration >= self.iterations:
            self.message = self._budget_message()
            return True
        s = self.stall
        if s is not None and len(self.curve) > s and self.curve[-1 - s] - self.curve[-1] <= 1e-9 * max(1.0, abs(self.curve[-1])):
            self.message = f"no improvement in {s} iterations (iteration {self.iteration} of {self.iterations})"
            return True
        return False

    def _budget_message(self) -> str:
        return f"evaluation budget used ({self.population} x {self.iterations})"

    def result(self, **extra: Any) -> AlgorithmResult:
        if self.seed_cost is not None:
            extra.setdefault("seed_costs", [float(c) for c in self.seed_cost])
            extra.setdefault("seed_evaluations", self.seed_evaluations)
        return AlgorithmResult(best_w=self.best_w, best_cost=float(self.best_cost), curve=list(self.curve),
                               evaluations=self.evaluations, wall_s=time.perf_counter() - self.t0,
                               stopped=self.stopped, algorithm=self.algorithm, extra=extra,
                               message=self.message)


class Player(Protocol):
    """One population of an algorithm on one leg (pymoo's ``Algorithm`` state). Its factory
    evaluates the initial population through the tracker (iteration 1)."""

    def step(self) -> object:
        """One iteration: ``population`` evaluations through the tracker."""
        ...

    def finish(self) -> dict[str, Any]:
        """The algorithm's own result fields (``AlgorithmResult.extra``), when the run ends."""
        ...


class PlayerFactory(Protocol[Pc]):
    """Builds a player (usually the player class itself) from the leg, the run's tracker, the
    population size, the run's generator, the checked parameters and the seed paths."""

    def __call__(self, problem: LegProblem, tracker: Tracker, n: int, rng: np.random.Generator, params: Pc,
                 seeds: np.ndarray | None, /) -> Player: ...


def drive(name: str, player_factory: PlayerFactory[P], params_cls: type[P], problem: LegProblem, population: int, iterations: int,
          rng: np.random.Generator, params: Mapping[str, Any] | AlgorithmParams | None = None,
          callback: Callback | None = None, seeds: np.ndarray | None = None,
          stall: int | None = None) -> AlgorithmResult:
    """Run algorithm ``name`` on one leg: check the arguments (the population against the
    registry's minimum, the parameters against ``params_cls``), build the player (its initial
    population is iteration 1), step it until the tracker ends the run (budget, stall, stop
    request) and return the tracker's result with the player's own fields."""
    population, iterations = check_run_args(population, iterations, min_population(name))
    p = params_cls.from_dict(params, name)
    tracker = Tracker(problem, population, iterations, callback, name, seeds=seeds, stall=stall)
    player = player_factory(problem, tracker, population, rng, p, seeds)
    while not tracker.end_iteration():
        player.step()
    return tracker.result(**player.finish())


@dataclass(frozen=True)
class Algorithm(Generic[P]):
    """An algorithm as the registry names it: its player and its parameter class. Calling it
    (the common run signature, see the module docstring) is ``drive``."""

    name: str
    player: PlayerFactory[P]
    params: type[P]

    def __call__(self, problem: LegProblem, population: int, iterations: int, rng: np.random.Generator,
                 params: Mapping[str, Any] | AlgorithmParams | None = None, callback: Callback | None = None,
                 seeds: np.ndarray | None = None, stall: int | None = None) -> AlgorithmResult:
        """``seeds``: (K, N, 3) Cartesian seed paths, scored first outside the budget and put in
        the initial population (None: the paper's random initialisation)."""
        return drive(self.name, self.player, self.params, problem, population, iterations, rng, params,
                     callback, seeds, stall)


class Run(Protocol):
    """The common run signature (module docstring) of every registry entry: an ``Algorithm``, or
    a plain function (``grid``)."""

    def __call__(self, problem: LegProblem, population: int, iterations: int, rng: np.random.Generator,
                 params: Mapping[str, Any] | AlgorithmParams | None = None, callback: Callback | None = None,
                 seeds: np.ndarray | None = None, stall: int | None = None) -> AlgorithmResult: ...


def seeded_spherical(problem: LegProblem, seeds: np.ndarray | None, n: int, rng: np.random.Generator,
                     frac: float = SeedParams.seed_frac, sigma: float = SeedParams.seed_sigma,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Initial spherical population of ``n`` members and its bounds (x, lo, hi).

    Without seeds: ``problem.random_spherical(n, rng)`` in the leg's bounds (the paper's
    random initialisation; the generator is used exactly as before). With (K, N, 3) Cartesian
    seeds: the same random draw, then members 0..K-1 are the seeds themselves and the next
    ``frac * n`` are seeds with Gaussian noise on every segment vector (standard deviation
    ``sigma`` times each variable's range, scaled down by up to 20x per member so some stay
    very close), the rest stay random. The bounds are widened just enough to hold the seeds
    (a reference path can turn more than the bounds centred on the chord allow)."""
    lo, hi = problem.sph_lo, problem.sph_hi
    x = problem.random_spherical(n, rng)
    if seeds is None or len(seeds) == 0:
        return x, lo, hi
    S = problem.to_spherical_near(seeds)
    lo, hi = np.minimum(lo, S.min(axis=0)), np.maximum(hi, S.max(axis=0))
    k = min(len(S), n)
    x[:k] = S[:k]
    m = min(n - k, int(round(frac * n)))
    if m > 0:
        base = S[np.arange(m) % len(S)]
        scale = sigma * 20.0 ** -rng.uniform(0.0, 1.0, size=(m, 1, 1))
        noisy = base + rng.normal(0.0, 1.0, base.shape) * scale * (hi - lo)
        x[k:k + m] = mirror(noisy, lo, hi)
    return x, lo, hi


@overload
def mirror(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, v: None = None) -> np.ndarray: ...


@overload
def mirror(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def mirror(x: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           v: np.ndarray | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Reflect positions that left [lo, hi] back inside (x -> 2 lo - x), flip the velocity of
    those components, and clip what is still out (a step longer than the box). Returns x (and v)."""
    below, above = x < lo, x > hi
    x = np.where(below, 2 * lo - x, np.where(above, 2 * hi - x, x))
    inside: np.ndarray = np.clip(x, lo, hi)
    if v is None:
        return inside
    return inside, np.where(below | above, -v, v)


def clamp_velocity(v: np.ndarray, vmax: np.ndarray) -> np.ndarray:
    clamped: np.ndarray = np.clip(v, -vmax, vmax)
    return clamped
