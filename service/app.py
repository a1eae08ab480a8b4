"""``create_app(settings)``: the FastAPI app with its store, maps, jobs and error handlers.

Start-up (lifespan): open the store, register the benchmark scenes as maps, start the worker
backend, then recover what a previous run left (re-queue plans, fail interrupted flights)."""
from __future__ import annotations

import logging
import math
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from mapping import MapError
from service import __version__
from service.settings import Settings

log = logging.getLogger("corridor.service")

DESCRIPTION = """Plan UAV inspection flights through pipe corridors and fly them on MAVLink vehicles.

Reads are open; every request that changes state or commands a vehicle needs
`Authorization: Bearer <token>` (the token `corridor serve` printed, or `CORRIDOR_API_TOKEN`).
Errors are `{"detail": ...}` saying what is wrong and where."""


def _error_classes():
    out = [(MapError, 400)]
    try:
        from planner.errors import PlanError

        out.append((PlanError, 400))
    except ImportError:  # pragma: no cover
        pass
    try:
        from flight import errors as fe

        out += [(fe.NoVehicle, 409), (fe.FlightError, 400)]
    except ImportError:  # pragma: no cover
        pass
    return out


def _warm_planner() -> None:
    """Load (or compile) the planner's numba kernel before the first request: the job threads
    score joined paths in this process, and a first-time compile there holds the GIL for a
    third of a second, a pause every request would feel."""
    import numpy as np

    from mapping import Map
    from planner import RouteProblem

    m = Map.from_boxes([{"min": [1.8, 0.0, 0.0], "max": [2.2, 1.0, 2.0]}], [[0, 0, 0], [4, 2, 2]], 0.1, name="warm-up")
    rp = RouteProblem(m, [[0.5, 1.0, 1.0], [3.5, 1.0, 1.0]], n_waypoints=3, safety_distance=0.3)
    rp.breakdown(np.array([[0.5, 1.0, 1.0], [1.5, 1.5, 1.0], [2.0, 1.6, 1.0], [2.5, 1.5, 1.0], [3.5, 1.0, 1.0]]))


def create_app(settings: Settings | None = None, *, start_jobs: bool = True) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        from service.jobs import JobManager
        from service.maps import MapRegistry
        from service.store import Store

        settings.data_dir.mkdir(parents=True, exist_ok=True)
        store = Store(settings.db_path, settings.sqlite_synchronous)
        maps = MapRegistry(store, settings.data_dir)
        new = maps.register_scenes(settings.scenes)
        if new:
            log.info("registered scene maps %s", new)
        _warm_planner()
        jobs = JobManager(settings, store, maps)
        app.state.settings, app.state.store, app.state.maps, app.state.jobs = settings, store, maps, jobs
        if start_jobs:
            jobs.start()
        try:
            yield
        finally:
            jobs.stop()

    app = FastAPI(title="corridor-planner", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  docs_url=None, redoc_url=None)  # offline docs: service/routers/ui.py
    app.state.settings = settings

    for cls, code in _error_classes():
        app.add_exception_handler(cls, _handler(code))
    app.add_exception_handler(RequestValidationError, _validation_handler)

    from service.routers import flights, health, maps, plans, replays, vehicles

    for r in (health, maps, plans, vehicles, flights, replays):
        app.include_router(r.router)
    from service.routers import ui, views  # operator page, offline docs; views the page draws

    app.include_router(views.router)
    ui.install(app)
    return app


def _json_safe(o):
    """Validation errors echo the input; NaN/inf (which Python's JSON parser accepts) cannot go
    back out as JSON, so they are returned as strings."""
    if isinstance(o, float) and not math.isfinite(o):
        return str(o)
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    return o


async def _validation_handler(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = jsonable_encoder(exc.errors(), custom_encoder={bytes: lambda b: b.decode("utf-8", "replace")[:200]})
    for e in errors:
        e.pop("url", None)
    return JSONResponse({"detail": _json_safe(errors)}, status_code=422)


def _handler(code: int):
    async def handle(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=code)

    return handle
