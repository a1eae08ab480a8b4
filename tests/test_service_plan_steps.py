"""A service plan's three steps (``service.plan_runner``: prepare, legs, join), each run in a
spawned process of its own as the worker pool runs them, give the plan ``plan_route`` gives in
one process, field for field but the timings; and the API process handles the prepared plan
as bytes only (it never unpickles a leg region)."""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing

import numpy as np
import pytest

from mapping import load_scene
from planner import plan_route
from service.plan_runner import PreparedPlan, build_problem, finish_plan, prepare_plan, solve_stashed_leg
from service.schemas import PlanSpec
from service.workers import MapFile

pytestmark = pytest.mark.slow  # spawned processes load numba's kernels: ~15 s


def _spec(map_id: str, fixed: np.ndarray, sc) -> PlanSpec:
    return PlanSpec(map_id=map_id, scene=map_id, fixed_points=fixed.tolist(), algorithm="gspsode", population=12,
                    iterations=6, waypoints=10, weights={}, seed=3, safety_distance=sc.safety_distance,
                    uav_radius=sc.uav_radius, time_limit_s=600.0, required_clearance=sc.uav_radius + 0.25)


def _without_timings(doc):
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if not k.endswith("wall_s")}
    if isinstance(doc, list):
        return [_without_timings(v) for v in doc]
    return doc


def test_the_steps_in_separate_processes_give_the_one_process_plan(tmp_path):
    sc = load_scene("scene2")
    path = tmp_path / "scene2.npz"
    sc.map.save(path, with_distance=True)
    fixed = np.asarray([sc.start, *sc.inspection_points, sc.end], float)
    spec = _spec("scene2", fixed, sc)
    src = MapFile(str(path))
    with cf.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        prepared = pool.submit(prepare_plan, spec, src).result()
        assert isinstance(prepared, PreparedPlan) and len(prepared.legs) == len(fixed) - 1
        assert all(isinstance(leg.data, bytes) for leg in prepared.legs) and isinstance(prepared.plan, bytes)
        results = list(pool.map(solve_stashed_leg, prepared.legs))
        doc = pool.submit(finish_plan, prepared, results, 0.0, src).result()
    from mapping import Map

    one = plan_route(build_problem(spec, Map.load(path)), algorithm=spec.algorithm, population=spec.population,
                     iterations=spec.iterations, seed=spec.seed, lower_bound=True)
    from mapping.jsonable import json_safe

    assert _without_timings(doc) == _without_timings(json_safe(one.to_json()))
    assert doc["lower_bound"] is not None and len(doc["reference"]) == len(fixed) - 1
