"""Run one planning job: the stored ``PlanSpec`` + its map -> the ``path.json`` document.

Every step that computes runs on the backend (worker processes, or Ray tasks), none in the API
process, whose event loop must keep answering (``/health``, ``GET /plans/{id}``) while plans
start; the job's thread there (``service.plan_driver``, which never imports this module) only
submits the steps and writes progress:

1. ``prepare_plan`` (one task): builds the route problem once (the legs' regions), searches the
   grid reference paths once (the legs' seeds and the lower bound read the same ones) and makes
   the legs' tasks (``planner.route.prepare_route``);
2. the legs (``solve_stashed_leg``), at the same time on different workers, reporting progress
   per iteration (local) or per leg (Ray);
3. ``finish_plan`` (one task): joins the legs' results (``planner.route.finish_route``) into the
   result, which carries the lower bound, the clearance and the reference paths
   (``PlanResult.to_json``): ``/plans/{id}/reference`` serves what was stored.

Between the steps the prepared plan travels as pickled bytes (``PreparedPlan``) that the API
process passes on without unpickling: a corridor1km plan's leg regions are ~80 MB, and
unpickling them there would hold its GIL (copying bytes does not, for long). The map is not in
those bytes: each step loads it through the backend's ``MapSource`` (the map file, loaded once
per worker; on Ray the map put in the object store once)."""
from __future__ import annotations

import io
import pickle
from collections.abc import Callable
from typing import IO, Any

import numpy as np

from mapping.interface import CorridorMap
from mapping.jsonable import json_safe
from planner import CostWeights, RouteProblem
from planner.algorithms.base import AlgorithmResult
from planner.route import RoutePlan, finish_route, prepare_route, solve_leg
from service.plan_driver import PreparedPlan, StashedLeg
from service.schemas import PlanSpec
from service.workers import MapSource


def build_problem(spec: PlanSpec, m: CorridorMap) -> RouteProblem:
    """The route problem of a stored plan (its leg regions: built once, by ``prepare_plan``)."""
    return RouteProblem(m, np.asarray(spec.fixed_points, float), n_waypoints=spec.waypoints,
                        weights=CostWeights(**spec.weights), safety_distance=spec.safety_distance,
                        uav_radius=spec.uav_radius, name=spec.map_id, scene=spec.scene,
                        required_clearance=spec.required_clearance)


# ---------------------------------------------------------------------------------------------
# The prepared plan, as bytes between the steps (``service.plan_driver.PreparedPlan``)


class _PlanPickler(pickle.Pickler):
    def __init__(self, file: IO[bytes], m: CorridorMap, legs: list[Any]) -> None:
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self._map_id = id(m)
        self._legs = {id(leg): i for i, leg in enumerate(legs)}

    def persistent_id(self, obj: Any) -> tuple[str] | tuple[str, int] | None:
        if id(obj) == self._map_id:
            return ("map",)
        i = self._legs.get(id(obj))
        return None if i is None else ("leg", i)


class _PlanUnpickler(pickle.Unpickler):
    def __init__(self, file: IO[bytes], m: CorridorMap, legs: list[Any]) -> None:
        super().__init__(file)
        self._map, self._legs = m, legs

    def persistent_load(self, pid: Any) -> Any:  # pid: what persistent_id returned
        return self._map if pid[0] == "map" else self._legs[pid[1]]


def pack(problem: RouteProblem, prep: RoutePlan, m: CorridorMap) -> PreparedPlan:
    legs = [StashedLeg(t.iterations, pickle.dumps(t, protocol=pickle.HIGHEST_PROTOCOL)) for t in prep.tasks]
    buf = io.BytesIO()
    _PlanPickler(buf, m, problem.legs).dump((problem, prep))
    return PreparedPlan(legs=legs, plan=buf.getvalue())


def unpack(prepared: PreparedPlan, m: CorridorMap) -> tuple[RouteProblem, RoutePlan]:
    tasks = [pickle.loads(leg.data) for leg in prepared.legs]
    problem, prep = _PlanUnpickler(io.BytesIO(prepared.plan), m, [t.leg for t in tasks]).load()
    prep.tasks = tasks
    return problem, prep


# ---------------------------------------------------------------------------------------------
# The steps (run on the workers)


def prepare_plan(spec: PlanSpec, source: MapSource) -> PreparedPlan:
    m = source.load()
    problem = build_problem(spec, m)
    prep = prepare_route(problem, spec.algorithm, spec.population, spec.iterations, spec.seed, lower_bound=True)
    return pack(problem, prep, m)


def solve_stashed_leg(leg: StashedLeg, callback: Callable[[int, float], bool] | None = None) -> AlgorithmResult:
    return solve_leg(pickle.loads(leg.data), callback)


def finish_plan(prepared: PreparedPlan, results: list[AlgorithmResult | None], legs_s: float,
                source: MapSource) -> dict[str, Any]:
    problem, prep = unpack(prepared, source.load())
    result = finish_route(problem, prep, results, stopped=False, legs_s=legs_s)
    doc: dict[str, Any] = json_safe(result.to_json())  # with its lower bound, clearance and reference paths
    return doc
