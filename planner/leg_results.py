"""``collect_legs``: a route's legs' results gathered as they arrive from wherever they ran (a
``leg_map``: a process pool, Ray, the service's workers), with the progress and stop checks that
run per arrival there (the workers cannot call back).

Apart from ``planner.route`` so that what only waits for legs (the service's plan driver, in the
API process: ``service.plan_driver``) needs neither the cost kernels nor numba and scipy."""
from __future__ import annotations

from collections.abc import Callable, Iterable

from planner.algorithms.base import AlgorithmResult


def collect_legs(results: Iterable[AlgorithmResult], n: int, progress: Callable[[float, float], None] | None = None,
                 should_stop: Callable[[], bool] | None = None) -> tuple[list[AlgorithmResult | None], bool]:
    """The legs' results as they arrive from a ``leg_map`` (in leg order; workers cannot call
    back: progress and the stop check run as each leg's result arrives); (results, stopped),
    None for the legs not collected."""
    out: list[AlgorithmResult | None] = [None] * n
    done_cost = 0.0
    for k, lr in enumerate(results):
        out[k] = lr
        done_cost += lr.best_cost
        if progress is not None:
            progress((k + 1) / n, done_cost)
        if should_stop is not None and should_stop() and k + 1 < n:
            return out, True
    return out, False
