"""``/plans``: planning jobs (202 at once, run by the worker pool), their status and events,
cancellation, and the mission files of a finished plan."""
from __future__ import annotations

import json
import math
from collections import OrderedDict
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from sse_starlette.sse import EventSourceResponse

from service import plan_geometry, retention
from service.dependencies import AUTH, JobsDep, MapsDep, SettingsDep, StoreDep
from service.event_stream import follow_row
from service.missions import MissionQuery, mission_response
from service.plan_geometry import ReferenceOut, SurroundingsOut
from service.plan_requests import accept_plan
from service.problem_details import responses
from service.schemas import ERRORS, PlanAccepted, PlanList, PlanOut, PlanRequest, PlanSpec
from service.store import TERMINAL, Status, Store

router = APIRouter(prefix="/plans", tags=["plans"], dependencies=AUTH)


def _finite_or_none(v: object) -> float | None:
    return v if v is None or (isinstance(v, (int, float)) and math.isfinite(v)) else None


def plan_out(row: dict[str, Any], with_request: bool = True) -> PlanOut:
    return PlanOut(id=row["id"], map_id=row["map_id"], status=row["status"],
                   progress=min(max(float(row.get("progress") or 0.0), 0.0), 1.0),
                   best_cost=_finite_or_none(row.get("best_cost")), error=row.get("error"),
                   attempts=row.get("attempts") or 0, created=row["created"], started=row.get("started"),
                   finished=row.get("finished"), request=PlanSpec.model_validate(row["request"]) if with_request else None,
                   result=row.get("result"),
                   workers=row.get("workers"))


@router.post("", status_code=202, response_model=PlanAccepted, responses={**ERRORS, **responses(429)},
             summary="queue a planning job")
def create_plan(req: PlanRequest, settings: SettingsDep, store: StoreDep, maps: MapsDep, jobs: JobsDep) -> PlanAccepted:
    return PlanAccepted(id=accept_plan(req, settings, store, maps, jobs), status=Status.queued)


@router.get("", response_model=PlanList, responses=ERRORS, summary="plans, newest first (paged, filtered)")
def list_plans(store: StoreDep, limit: int = Query(50, ge=1, le=500), offset: int = Query(0, ge=0, le=10**9),
               status: Status | None = Query(None, description="only plans in this state"),
               map_id: str | None = Query(None, max_length=80, description="only plans on this map")) -> PlanList:
    rows = store.list_plans(status=status, limit=limit, offset=offset, map_id=map_id, oldest_first=False)
    return PlanList(plans=[plan_out({**r, "result": None}, with_request=False) for r in rows], limit=limit,
                    offset=offset)


def _get(store: Store, plan_id: str) -> dict[str, Any]:
    row = store.get_plan(plan_id)
    if row is None:
        raise HTTPException(404, f"plan {plan_id!r} not found")
    return row


@router.get("/{plan_id}", response_model=PlanOut, responses=ERRORS, summary="status, progress, result")
async def get_plan(plan_id: str, request: Request, store: StoreDep) -> Response:
    """The most polled call (UIs, SITL tests and CI poll it while every worker plans), so it
    stays in the event loop: one indexed SQLite read (WAL: readers never wait for the job
    threads' writes), serialised once by pydantic; a finished plan never changes, so its bytes
    are kept (a small LRU) and served as they are."""
    cache = docs_cache(request)
    if cache.generation != store.deletions:  # something was deleted (DELETE or retention)
        cache.clear(store.deletions)
    body = cache.get(plan_id)
    if body is None:
        row = _get(store, plan_id)
        body = plan_out(row).model_dump_json().encode()
        if row["status"] in TERMINAL:
            cache.put(plan_id, body)
    return Response(body, media_type="application/json")


def docs_cache(request: Request) -> _DocCache:
    cache: _DocCache = request.app.state.__dict__.setdefault("plan_docs", _DocCache())
    return cache


class _DocCache:
    """Finished plans' response bodies, least recently used out first."""

    def __init__(self, max_bytes: int = 64 * 1024 * 1024) -> None:

        self._d: OrderedDict[str, bytes] = OrderedDict()
        self._bytes, self.max_bytes = 0, max_bytes
        self.generation = 0

    def clear(self, generation: int) -> None:
        self._d.clear()
        self._bytes, self.generation = 0, generation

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

    def drop(self, key: str) -> None:
        v = self._d.pop(key, None)
        if v is not None:
            self._bytes -= len(v)


@router.delete("/{plan_id}", response_model=PlanOut, responses={**ERRORS, 204: {"description": "deleted (purge=true)"}},
               summary="cancel a queued or running plan; with purge=true delete a finished one")
def cancel_plan(plan_id: str, request: Request, store: StoreDep, jobs: JobsDep,
                purge: bool = Query(False, description="delete a finished plan (and its result) instead")) -> Response:
    row = _get(store, plan_id)
    if purge:

        retention.delete_plan(store, plan_id, docs_cache(request))
        return Response(status_code=204)
    if row["status"] in TERMINAL:
        raise HTTPException(409, f"plan {plan_id!r} is already {row['status']}; nothing to cancel "
                                 "(purge=true deletes it)")
    jobs.cancel_plan(plan_id)
    return Response(plan_out(_get(store, plan_id)).model_dump_json(), media_type="application/json")


@router.get("/{plan_id}/events", responses={**ERRORS, **responses(429), 200: {"content": {"text/event-stream": {}}}},
            summary="progress as Server-Sent Events (event: status, data: JSON) until the plan ends")
async def plan_events(plan_id: str, request: Request, store: StoreDep, settings: SettingsDep) -> EventSourceResponse:
    """Ends with the plan, or after ``stream_idle_s`` with nothing new (a plan waiting in the
    queue: the client reconnects if it still cares); each client address may hold
    ``max_streams_per_client`` streams (the guard middleware counts them)."""

    if store.get_plan_status(plan_id) is None:
        raise HTTPException(404, f"plan {plan_id!r} not found")
    events = follow_row(plan_id, lambda: store.get_plan_status(plan_id), PlanChanges(plan_id),
                        lambda row: row["status"] in TERMINAL, request, settings.stream_idle_s)
    return EventSourceResponse(events, ping=15)


class PlanChanges:
    """A plan follower's ``event: status`` whenever status, progress or best cost changed."""

    def __init__(self, plan_id: str) -> None:
        self.plan_id = plan_id
        self.last: tuple[Any, ...] | None = None

    def __call__(self, row: dict[str, Any], _now: float) -> list[dict[str, str]]:
        cur = (row["status"], round(row["progress"] or 0, 4), row["best_cost"])
        if cur == self.last:
            return []
        self.last = cur
        return [{"event": "status", "data": json.dumps(
            {"id": self.plan_id, "status": cur[0], "progress": cur[1], "best_cost": _finite_or_none(cur[2]),
             "error": row["error"]})}]


def done_plan(store: Store, plan_id: str) -> dict[str, Any]:
    row = _get(store, plan_id)
    if row["status"] != Status.done:
        raise HTTPException(409, f"plan {plan_id!r} is {row['status']}, not done: no path yet"
                                 + (f" ({row['error']})" if row.get("error") else ""))
    return row


@router.get("/{plan_id}/mission", responses={**ERRORS, 200: {"content": {"application/json": {}, "text/plain": {}}}},
            summary="the plan as MAVLink mission items, a QGroundControl .plan or WPL 110")
def get_mission(plan_id: str, q: Annotated[MissionQuery, Query()], store: StoreDep, maps: MapsDep) -> Response:
    row = done_plan(store, plan_id)
    return mission_response(row, q, maps)


@router.get("/{plan_id}/reference", response_model=ReferenceOut, responses=ERRORS,
            summary="the grid reference path of each leg (what the lower bound measures)")
async def plan_reference(plan_id: str, store: StoreDep, maps: MapsDep) -> ReferenceOut:
    row = done_plan(store, plan_id)
    return await run_in_threadpool(plan_geometry.reference, row, maps)


@router.get("/{plan_id}/surroundings", response_model=SurroundingsOut, responses=ERRORS,
            summary="occupied voxels near the planned path, at full density, with their distance to it")
async def plan_surroundings(plan_id: str, store: StoreDep, maps: MapsDep, within_m: float = Query(1.0, gt=0, le=5),
                            max_points: int = Query(60_000, ge=1, le=500_000)) -> SurroundingsOut:
    row = done_plan(store, plan_id)
    return await run_in_threadpool(plan_geometry.surroundings, row, maps, within_m, max_points)
