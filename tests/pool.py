"""Fixtures' pure computations on both cores.

pytest runs one test at a time, so a module whose fixtures fly nine recorded missions offline or
replay nine tlogs keeps one of the machine's two cores idle. ``map_in_processes`` runs such a
computation for every parameter at once in forked worker processes (deterministic: the same
function on the same input, in another process), and the parametrised fixture picks its result.
"""
from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor

WORKERS = 2


def map_in_processes(fn: Callable, items: Iterable, workers: int = WORKERS) -> dict:
    """{item: fn(item)} computed in ``workers`` forked processes (``fn`` and the results must
    pickle; an exception in ``fn`` is raised here)."""
    items = list(items)
    with ProcessPoolExecutor(max_workers=min(workers, max(len(items), 1)),
                             mp_context=multiprocessing.get_context("fork")) as ex:
        return dict(zip(items, ex.map(fn, items), strict=True))
