"""Plan requests, checked and normalised before they are queued (what ``POST /plans`` does
besides answering): the map, the mission points, the server's limits; then the plan is
queued in one transaction with the queue-length check."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from fastapi import HTTPException

from flight.profile import PX4_TRACKING_MARGIN_M
from mapping.defaults import DEFAULT_SAFETY_DISTANCE_M, DEFAULT_UAV_RADIUS_M
from planner.algorithms import check_available
from planner.route_checks import check_route
from planner.weights import CostWeights
from service.schemas import PlanRequest, PlanSpec
from service.store import QueueFull, Store, new_id

if TYPE_CHECKING:
    from service.jobs import JobManager
    from service.maps import MapRegistry
    from service.settings import Settings

RETRY_AFTER_S = 10


def resolve_request(req: PlanRequest, settings: Settings, store: Store, maps: MapRegistry) -> PlanSpec:
    """Check a plan request against its map and the server's limits; return the normalised
    request (fixed points filled in from the scene) that the job runs, as a ``PlanSpec``. Raises HTTPException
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
    safety = req.safety_distance if req.safety_distance is not None else scene.get("safety_distance", DEFAULT_SAFETY_DISTANCE_M)
    radius = req.uav_radius if req.uav_radius is not None else scene.get("uav_radius", DEFAULT_UAV_RADIUS_M)

    check_available(req.algorithm)  # PlanError (400) if this build lacks it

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
    # the route's checks without its leg regions (the job builds those once): points inside the map,
    # connected, clear of obstacles where the map has a whole-map field
    check_route(m, fixed, req.waypoints, safety, radius)
    required = _required_clearance(req.required_clearance, float(radius))
    limit = min(req.time_limit_s or settings.plan_time_limit_s, settings.plan_time_limit_s)
    return PlanSpec(map_id=req.map_id, scene=req.map_id if row["kind"] == "scene" else None,
                    fixed_points=fixed.tolist(), algorithm=req.algorithm, population=req.population,
                    iterations=req.iterations, waypoints=req.waypoints, weights=weights.as_dict(), seed=req.seed,
                    safety_distance=float(safety), uav_radius=float(radius), time_limit_s=float(limit),
                    required_clearance=required)


def _required_clearance(asked: float | str | None, radius: float) -> float | None:
    """The clearance the plan keeps where there is room: by default what flying it needs (UAV
    radius + the tracking margin ``POST /flights`` checks against: ``flight.clearance_gate``),
    so a plan made through the service is not refused for places where it had the room."""
    if asked == "none":
        return None
    if asked is None:
        return radius + PX4_TRACKING_MARGIN_M
    if float(asked) < radius:
        raise HTTPException(422, f"required_clearance: {asked} m is below uav_radius ({radius} m)")
    return float(asked)


def accept_plan(req: PlanRequest, settings: Settings, store: Store, maps: MapRegistry, jobs: JobManager) -> str:
    """Validate, store (committed before the 202) and queue a plan; 429 with ``Retry-After``
    when ``max_queued_jobs`` plans are waiting already."""
    spec = resolve_request(req, settings, store, maps)
    pid = new_id("plan")
    try:
        store.add_plan(pid, req.map_id, spec.model_dump(mode="json"), max_queued=settings.max_queued_jobs)
    except QueueFull:
        raise HTTPException(429, f"the queue is full ({settings.max_queued_jobs} plans waiting); retry later",
                            headers={"Retry-After": str(RETRY_AFTER_S)}) from None
    jobs.submit_plan(pid)
    return pid
