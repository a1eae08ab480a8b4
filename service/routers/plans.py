"""``/plans``: planning jobs (202 at once, run by the worker pool), their status and events,
cancellation, and the mission files of a finished plan."""
from __future__ import annotations

import asyncio
import json
import math
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Query, Request, Response

from service.dependencies import get_jobs, get_maps, get_settings, get_store, require_token
from service.schemas import ERRORS, PlanAccepted, PlanList, PlanOut, PlanRequest
from service.store import new_id

router = APIRouter(prefix="/plans", tags=["plans"])

TERMINAL = ("done", "failed", "cancelled")


def _finite_or_none(v):
    return v if v is None or (isinstance(v, (int, float)) and math.isfinite(v)) else None


def plan_out(row: dict, with_request: bool = True) -> PlanOut:
    res = row.get("result")
    if res is not None:
        res = dict(res)
        res.setdefault("min_clearance", (res.get("breakdown") or {}).get("min_clearance"))
    return PlanOut(id=row["id"], map_id=row["map_id"], status=row["status"],
                   progress=min(max(float(row.get("progress") or 0.0), 0.0), 1.0),
                   best_cost=_finite_or_none(row.get("best_cost")), error=row.get("error"),
                   attempts=row.get("attempts") or 0, created=row["created"], started=row.get("started"),
                   finished=row.get("finished"), request=row.get("request") if with_request else None, result=res)


def resolve_request(req: PlanRequest, settings, store, maps) -> dict:
    """Check a plan request against its map and the server's limits; return the normalised
    request (fixed points filled in from the scene) that the worker runs. Raises HTTPException
    or the planner's PlanError (400) naming the bad field."""
    row = store.get_map(req.map_id)
    if row is None:
        raise HTTPException(404, f"map_id: map {req.map_id!r} not found (GET /maps lists them)")
    scene = row.get("scene") or {}
    start = req.start if req.start is not None else scene.get("start")
    end = req.end if req.end is not None else scene.get("end")
    points = req.inspection_points if req.inspection_points is not None else scene.get("inspection_points", [])
    for label, v in (("start", start), ("end", end)):
        if v is None:
            raise HTTPException(400, f"{label}: required for map {req.map_id!r} (only scene maps have a default "
                                     "mission); give [x, y, z] in metres")
    if len(points) > settings.max_inspection_points:
        raise HTTPException(400, f"inspection_points: {len(points)} points, the server allows at most "
                                 f"{settings.max_inspection_points}")
    budget = req.population * req.iterations * req.waypoints
    if budget > settings.max_budget:
        raise HTTPException(400, f"population x iterations x waypoints = {req.population} x {req.iterations} x "
                                 f"{req.waypoints} = {budget:,}, over the server's limit of {settings.max_budget:,}")
    safety = req.safety_distance if req.safety_distance is not None else scene.get("safety_distance", 0.5)
    radius = req.uav_radius if req.uav_radius is not None else scene.get("uav_radius", 0.25)
    from planner import CostWeights, PlanError, RouteProblem, get_algorithm

    get_algorithm(req.algorithm)  # PlanError (400) if this build lacks it

    wfields = set(CostWeights.__dataclass_fields__)
    unknown = sorted(set(req.weights or {}) - wfields)
    if unknown:
        raise HTTPException(400, f"weights: unknown field(s) {unknown}; known: {sorted(wfields)}")
    weights = CostWeights(**(req.weights or {}))
    fixed = np.asarray([start, *points, end], float)
    try:
        m = maps.load(req.map_id)
    except KeyError:
        raise HTTPException(404, f"map_id: map {req.map_id!r} not found") from None
    RouteProblem(m, fixed, n_waypoints=req.waypoints, weights=weights, safety_distance=safety,
                 uav_radius=radius)  # validates: points inside the map and clear of obstacles
    limit = min(req.time_limit_s or settings.plan_time_limit_s, settings.plan_time_limit_s)
    return {"map_id": req.map_id, "scene": req.map_id if row["kind"] == "scene" else None,
            "fixed_points": fixed.tolist(), "algorithm": req.algorithm, "population": req.population,
            "iterations": req.iterations, "waypoints": req.waypoints, "weights": weights.as_dict(),
            "seed": req.seed, "safety_distance": float(safety), "uav_radius": float(radius), "time_limit_s": limit}


@router.post("", status_code=202, response_model=PlanAccepted, responses=ERRORS,
             dependencies=[Depends(require_token)], summary="queue a planning job")
def create_plan(req: PlanRequest, settings=Depends(get_settings), store=Depends(get_store), maps=Depends(get_maps),
                jobs=Depends(get_jobs)) -> PlanAccepted:
    spec = resolve_request(req, settings, store, maps)
    if store.count_plans("queued") >= settings.max_queued_jobs:
        raise HTTPException(409, f"the queue is full ({settings.max_queued_jobs} plans waiting); retry later")
    pid = new_id("plan")
    store.add_plan(pid, req.map_id, spec)  # committed before the 202
    jobs.submit_plan(pid)
    return PlanAccepted(id=pid, status="queued")


@router.get("", response_model=PlanList, summary="recent plans (newest first)")
def list_plans(limit: int = Query(50, ge=1, le=500), store=Depends(get_store)) -> PlanList:
    return PlanList(plans=[plan_out({**r, "result": None}, with_request=False) for r in store.list_plans(limit=limit)])


def _get(store, plan_id: str) -> dict:
    row = store.get_plan(plan_id)
    if row is None:
        raise HTTPException(404, f"plan {plan_id!r} not found")
    return row


@router.get("/{plan_id}", response_model=PlanOut, responses=ERRORS, summary="status, progress, result")
async def get_plan(plan_id: str, request: Request, store=Depends(get_store)) -> Response:
    """The most polled call (UIs, SITL tests and CI poll it while every worker plans), so it
    stays in the event loop: one indexed SQLite read (WAL: readers never wait for the job
    threads' writes), serialised once by pydantic; a finished plan never changes, so its bytes
    are kept (a small LRU) and served as they are."""
    cache = request.app.state.__dict__.setdefault("plan_docs", _DocCache())
    body = cache.get(plan_id)
    if body is None:
        row = _get(store, plan_id)
        body = plan_out(row).model_dump_json().encode()
        if row["status"] in TERMINAL:
            cache.put(plan_id, body)
    return Response(body, media_type="application/json")


class _DocCache:
    """Finished plans' response bodies, least recently used out first."""

    def __init__(self, max_bytes: int = 64 * 1024 * 1024) -> None:
        from collections import OrderedDict

        self._d: OrderedDict[str, bytes] = OrderedDict()
        self._bytes, self.max_bytes = 0, max_bytes

    def get(self, key: str) -> bytes | None:
        v = self._d.get(key)
        if v is not None:
            self._d.move_to_end(key)
        return v

    def put(self, key: str, body: bytes) -> None:
        if key in self._d:
            return
        self._d[key] = body
        self._bytes += len(body)
        while self._bytes > self.max_bytes and len(self._d) > 1:
            self._bytes -= len(self._d.popitem(last=False)[1])


@router.delete("/{plan_id}", response_model=PlanOut, responses=ERRORS, dependencies=[Depends(require_token)],
               summary="cancel a queued or running plan")
def cancel_plan(plan_id: str, store=Depends(get_store), jobs=Depends(get_jobs)) -> PlanOut:
    row = _get(store, plan_id)
    if row["status"] in TERMINAL:
        raise HTTPException(409, f"plan {plan_id!r} is already {row['status']}; nothing to cancel")
    jobs.cancel_plan(plan_id)
    return plan_out(_get(store, plan_id))


@router.get("/{plan_id}/events", responses={**ERRORS, 200: {"content": {"text/event-stream": {}}}},
            summary="progress as Server-Sent Events (event: status, data: JSON) until the plan ends")
async def plan_events(plan_id: str, request: Request, store=Depends(get_store)):
    from sse_starlette.sse import EventSourceResponse

    if store.get_plan_status(plan_id) is None:
        raise HTTPException(404, f"plan {plan_id!r} not found")

    async def stream():
        last = None
        while True:
            row = store.get_plan_status(plan_id)
            cur = (row["status"], round(row["progress"] or 0, 4), row["best_cost"])
            if cur != last:
                last = cur
                yield {"event": "status", "data": json.dumps(
                    {"id": plan_id, "status": cur[0], "progress": cur[1], "best_cost": _finite_or_none(cur[2]),
                     "error": row["error"]})}
            if row["status"] in TERMINAL or await request.is_disconnected():
                return
            await asyncio.sleep(0.25)

    return EventSourceResponse(stream(), ping=15)


def done_plan(store, plan_id: str) -> dict:
    row = _get(store, plan_id)
    if row["status"] != "done":
        raise HTTPException(409, f"plan {plan_id!r} is {row['status']}, not done: no path yet"
                                 + (f" ({row['error']})" if row.get("error") else ""))
    return row


from service.missions import MissionQuery, mission_response  # noqa: E402


@router.get("/{plan_id}/mission", responses={**ERRORS, 200: {"content": {"application/json": {}, "text/plain": {}}}},
            summary="the plan as MAVLink mission items, a QGroundControl .plan or WPL 110")
def get_mission(plan_id: str, q: Annotated[MissionQuery, Query()], store=Depends(get_store), maps=Depends(get_maps)):
    row = done_plan(store, plan_id)
    return mission_response(row, q, maps)
