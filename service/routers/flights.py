"""``/flights``: fly a finished plan on a configured vehicle (202, runs in a flight thread),
list them, follow one (``GET /flights/{id}/events``: Server-Sent Events until it ends), stop one (``POST /flights/{id}/abort``: the vehicle returns and lands; a queued
flight is cancelled), delete a finished one with its files, and its files: track (CSV),
telemetry log, report picture.

A plan that keeps less than UAV radius + the vehicle's tracking margin from obstacles is not
flown unless the request accepts each such place (``accept_places``): 409 problem+json with the
places otherwise (``flight.clearance_gate``; the flight thread checks again before it flies)."""
from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from sse_starlette.sse import EventSourceResponse

from flight.clearance_gate import ClearanceCheck
from flight.mission import PlannedPath
from flight.odometry_model import OdometryErrorModel
from flight.profile import Profile
from flight.run import clearance_check
from mapping.jsonable import json_safe
from service import retention
from service.dependencies import AUTH, JobsDep, MapsDep, SettingsDep, StoreDep
from service.event_stream import follow_row
from service.flight_series import SeriesOut, series
from service.maps import MapRegistry
from service.problem_details import MEDIA_TYPE, problem_body, responses
from service.schemas import ERRORS, FlightAccepted, FlightList, FlightOut, FlightRequest, LowClearancePlace
from service.store import ACTIVE, Status, Store, new_id

router = APIRouter(prefix="/flights", tags=["flights"], dependencies=AUTH)


def flight_out(row: dict[str, Any]) -> FlightOut:
    return FlightOut(**{k: row.get(k) for k in FlightOut.model_fields})


_PLACES_DOC: dict[int | str, dict[str, Any]] = {  # FastAPI's type for ``responses``
    409: {"description": "Conflict: the vehicle is busy, the plan is not done, or the plan keeps less than "
                         "UAV radius + tracking margin at places not in accept_places (the body's 'places')",
          "content": {MEDIA_TYPE: {"schema": {
              "allOf": [{"$ref": "#/components/schemas/Problem"},
                        {"type": "object", "properties": {"places": {
                            "type": "array", "items": LowClearancePlace.model_json_schema()}}}]}}}}}


def _low_clearance_refusal(request: Request, check: ClearanceCheck) -> JSONResponse:
    """409 problem+json listing the places not accepted and saying how to fly anyway."""
    segs = [p.segment for p in check.refused]
    detail = (f"the plan keeps less than the required {check.required_m:.2f} m ({check.what_is_required()}) "
              f"from obstacles at {len(segs)} place(s): segments {segs}. Look at them (places), then re-plan "
              f"with more room or send the same request with accept_places: {segs} to fly them anyway")
    body = {**problem_body(409, detail, request.url.path), "places": [p.as_dict() for p in check.refused],
            "required_m": check.required_m, "min_clearance_m": check.min_clearance_m,
            "localisation_margin_m": check.localisation_margin_m}
    return JSONResponse(json_safe(body), status_code=409, media_type=MEDIA_TYPE)


def _clearance_check(plan: dict[str, Any], maps: MapRegistry, profile: Profile, accept: list[int],
                     localisation: dict[str, Any]) -> ClearanceCheck | None:
    """The plan's low-clearance places against ``accept`` (None when the plan's map is gone); a
    GPS-denied flight's odometry model adds its drift to the requirement."""
    try:
        m = maps.load(plan["map_id"])
    except KeyError:
        return None
    result = plan["result"]
    odometry = OdometryErrorModel(**localisation["odometry"]) if localisation["gps"] == "off" else None
    return clearance_check(PlannedPath.from_json(result), result, m, profile, accept, odometry)




def _localisation_request(req: FlightRequest, vehicle_kind: str) -> dict[str, Any]:
    """The flight's position source: GPS, or (``gps`` off, px4-sitl only) the simulated
    localisation with its error model, checked here (400 naming the field, 422 for the kind)."""
    if req.gps == "on":
        if req.odometry is not None:
            raise HTTPException(422, "odometry: an error model applies to GPS-denied flights only; add \"gps\": \"off\"")
        return {"gps": "on"}
    model = OdometryErrorModel.create(**(req.odometry or {}))  # ProfileError -> 400 naming the field
    if vehicle_kind != "px4-sitl":
        raise HTTPException(422, f"gps: 'off' needs a px4-sitl vehicle (the server starts it with its position "
                                 f"feed); vehicle {req.vehicle!r} is {vehicle_kind}")
    return {"gps": "off", "odometry": model.model_dump()}


@router.post("", status_code=202, response_model=FlightAccepted, responses={**ERRORS, **_PLACES_DOC},
             summary="fly a done plan on a configured vehicle")
def create_flight(req: FlightRequest, request: Request, settings: SettingsDep, store: StoreDep, jobs: JobsDep,
                  maps: MapsDep) -> FlightAccepted | JSONResponse:
    vehicle = settings.vehicle(req.vehicle)
    if vehicle is None:
        raise HTTPException(404, f"vehicle: {req.vehicle!r} is not configured on this server "
                                 f"(GET /vehicles lists {[v.name for v in settings.vehicles]})")
    plan = store.get_plan(req.plan_id)
    if plan is None:
        raise HTTPException(404, f"plan_id: plan {req.plan_id!r} not found")
    if plan["status"] != Status.done:
        raise HTTPException(409, f"plan_id: plan {req.plan_id!r} is {plan['status']}, not done: nothing to fly yet")
    profile = Profile.from_json(req.profile)  # ProfileError -> 400 naming the field
    localisation = _localisation_request(req, vehicle.kind)
    check = _clearance_check(plan, maps, profile, req.accept_places, localisation)
    if check is not None and check.refused:
        return _low_clearance_refusal(request, check)
    if not jobs.reserve_vehicle(vehicle.name):
        raise HTTPException(409, f"vehicle: {vehicle.name!r} is busy with another flight; wait for it to finish")
    try:
        fid = new_id("flight")
        store.add_flight(fid, req.plan_id, vehicle.name, {"plan_id": req.plan_id, "vehicle": vehicle.name,
                                                          "profile": profile.to_json(),
                                                          "accept_places": sorted(set(req.accept_places)),
                                                          **localisation})
    except BaseException:
        jobs.release_vehicle(vehicle.name)
        raise
    jobs.submit_flight(fid)
    return FlightAccepted(id=fid, status=Status.queued)


@router.get("", response_model=FlightList, responses=ERRORS, summary="flights, newest first (paged, filtered)")
def list_flights(store: StoreDep, limit: int = Query(50, ge=1, le=500), offset: int = Query(0, ge=0, le=10**9),
                 status: Status | None = Query(None, description="only flights in this state"),
                 plan_id: str | None = Query(None, max_length=80, description="only flights of this plan"),
                 vehicle: str | None = Query(None, max_length=40, description="only flights on this vehicle")
                 ) -> FlightList:
    rows = store.list_flights(status=status, limit=limit, offset=offset, plan_id=plan_id, vehicle=vehicle,
                              oldest_first=False)
    return FlightList(flights=[flight_out({**r, "report": None}) for r in rows], limit=limit, offset=offset)


def _get(store: Store, flight_id: str) -> dict[str, Any]:
    row = store.get_flight(flight_id)
    if row is None:
        raise HTTPException(404, f"flight {flight_id!r} not found")
    return row


@router.get("/{flight_id}", response_model=FlightOut, responses=ERRORS, summary="status, progress, tracking report")
def get_flight(flight_id: str, store: StoreDep) -> FlightOut:
    return flight_out(_get(store, flight_id))


@router.get("/{flight_id}/events", responses={**ERRORS, **responses(429), 200: {"content": {"text/event-stream": {}}}},
            summary="status and progress as Server-Sent Events (event: status | track, data: JSON) until the flight ends")
async def flight_events(flight_id: str, request: Request, store: StoreDep,
                        settings: SettingsDep) -> EventSourceResponse:
    """As ``GET /plans/{id}/events``: the current state first (a client that reconnects misses
    nothing), then each change of status, progress or error (``event: status``); while it flies,
    ``event: track`` when its telemetry log has grown (at most every ``TRACK_EVERY_S``: the
    live track is ``GET /flights/{id}/series``; a hover between waypoints changes no status).
    Ends with the flight (the last event has its final status: a client then reads
    ``GET /flights/{id}`` for the report), or after ``stream_idle_s`` with nothing new
    (``event: idle``: reconnect if it still matters). Each client address may hold
    ``max_streams_per_client`` streams (the guard middleware)."""
    _get(store, flight_id)  # 404 before the stream starts
    changes = FlightChanges(flight_id, asyncio.get_running_loop().time())
    events = follow_row(flight_id, lambda: store.get_flight(flight_id), changes,
                        lambda row: row["status"] not in ACTIVE, request, settings.stream_idle_s)
    return EventSourceResponse(events, ping=15)


class FlightChanges:
    """A flight follower's ``event: status`` whenever its status, progress or error changed, and
    while it flies ``event: track`` when its telemetry log grew, at most every ``TRACK_EVERY_S``."""

    def __init__(self, flight_id: str, now: float) -> None:
        self.flight_id = flight_id
        self.last: dict[str, Any] | None = None
        self.tlog_bytes = 0
        self.last_track = now

    def __call__(self, row: dict[str, Any], now: float) -> list[dict[str, str]]:
        out = []
        cur = _flight_event(row)
        if cur != self.last:
            self.last = cur
            out.append({"event": "status", "data": json.dumps(cur)})
        size = _tlog_bytes(row)
        if size > self.tlog_bytes and row["status"] == Status.running and now - self.last_track >= TRACK_EVERY_S:
            self.tlog_bytes, self.last_track = size, now
            out.append({"event": "track", "data": json.dumps({"id": self.flight_id, "tlog_bytes": size})})
        return out


TRACK_EVERY_S = 3.0  # the live track's refresh: a series read parses the bytes the tlog gained since the last and rebuilds the track (flight_series)


def _tlog_bytes(row: dict[str, Any]) -> int:
    """The size of the flight's telemetry log so far (0 before it has one)."""
    try:
        return (Path(row["out_dir"]) / "flight.tlog").stat().st_size if row.get("out_dir") else 0
    except OSError:
        return 0


def _flight_event(row: dict[str, Any]) -> dict[str, Any]:
    """What a follower of the flight needs from its row (not the report: read once at the end)."""
    event: dict[str, Any] = json_safe({"id": row["id"], "plan_id": row["plan_id"], "vehicle": row["vehicle"],
                                       "status": row["status"], "progress": row.get("progress"),
                                       "error": row.get("error")})
    return event


@router.post("/{flight_id}/abort", response_model=FlightOut, responses=ERRORS,
             summary="stop a flight: a queued one is cancelled, one in the air returns and lands")
def abort_flight(flight_id: str, store: StoreDep, jobs: JobsDep) -> FlightOut:
    row = _get(store, flight_id)
    if row["status"] not in ACTIVE:
        raise HTTPException(409, f"flight {flight_id!r} is already {row['status']}; nothing to stop")
    jobs.stop_flight(flight_id)
    return flight_out(_get(store, flight_id))


@router.delete("/{flight_id}", status_code=204, responses=ERRORS,
               summary="stop a queued or running flight, or delete a finished one and its files")
def delete_flight(flight_id: str, store: StoreDep, settings: SettingsDep, jobs: JobsDep) -> Response:
    row = _get(store, flight_id)
    if row["status"] in ACTIVE:
        jobs.stop_flight(flight_id)
        return Response(status_code=204)
    retention.delete_flight(store, Path(settings.data_dir), flight_id)
    return Response(status_code=204)


def _file(store: Store, flight_id: str, names: tuple[str, ...], what: str) -> Path:
    row = _get(store, flight_id)
    d = Path(row["out_dir"]) if row.get("out_dir") else None
    for n in names:
        if d is not None and (d / n).is_file():
            return d / n
    finished = row["status"] not in ACTIVE
    raise HTTPException(404 if finished else 409,
                        f"flight {flight_id!r} ({row['status']}) has no {what}" + ("" if finished else " yet"))


@router.get("/{flight_id}/track", responses={**ERRORS, 200: {"content": {"text/csv": {}}}},
            summary="the flown track (CSV, ENU metres relative to home)")
def get_track(flight_id: str, store: StoreDep) -> FileResponse:
    return FileResponse(_file(store, flight_id, ("track.csv",), "track"), media_type="text/csv",
                        filename=f"{flight_id}-track.csv")


@router.get("/{flight_id}/tlog", responses={**ERRORS, 200: {"content": {"application/octet-stream": {}}}},
            summary="the MAVLink telemetry log (.tlog)")
def get_tlog(flight_id: str, store: StoreDep) -> Response:  # FileResponse or StreamingResponse
    """A running flight's log grows while it is sent: its bytes up to the size it had when
    asked (a consistent snapshot whose length is its Content-Length); a finished one's whole."""
    path = _file(store, flight_id, ("flight.tlog",), "telemetry log")
    name = f"{flight_id}.tlog"
    row = store.get_flight(flight_id)
    if row is None:  # deleted since _file found it
        raise HTTPException(404, f"flight {flight_id!r} not found (deleted)")
    if row["status"] not in ACTIVE:
        return FileResponse(path, media_type="application/octet-stream", filename=name)
    size = path.stat().st_size
    return StreamingResponse(_first_bytes(path, size), media_type="application/octet-stream",
                             headers={"Content-Length": str(size), "Content-Disposition": f'attachment; filename="{name}"'})


def _first_bytes(path: Path, size: int) -> Iterator[bytes]:
    with open(path, "rb") as fh:
        left = size
        while left > 0:
            chunk = fh.read(min(left, 1 << 20))
            if not chunk:
                return
            left -= len(chunk)
            yield chunk


@router.get("/{flight_id}/report.png", responses={**ERRORS, 200: {"content": {"image/png": {}}}},
            summary="the tracking report picture")
def get_report_png(flight_id: str, store: StoreDep) -> FileResponse:
    return FileResponse(_file(store, flight_id, ("report.png",), "report picture"), media_type="image/png")


@router.get("/{flight_id}/series", response_model=SeriesOut, responses=ERRORS,
            summary="flown track (map frame) and cross-track error over time, live while flying")
async def flight_series(flight_id: str, store: StoreDep, maps: MapsDep,
                        max_points: int = Query(3000, ge=10, le=100_000)) -> SeriesOut:
    row = store.get_flight(flight_id)
    if row is None:
        raise HTTPException(404, f"flight {flight_id!r} not found")
    return await run_in_threadpool(series, row, store, maps, max_points)
