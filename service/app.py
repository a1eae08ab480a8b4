"""``create_app(settings)``: the FastAPI app with its store, maps, jobs and error handlers.

Start-up (lifespan): open the store, register the benchmark scenes as maps, start the worker
backend, then recover what a previous run left (re-queue plans, fail interrupted flights)."""
from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any, cast

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.middleware.cors import CORSMiddleware
from starlette.types import HTTPExceptionHandler

from flight import errors as fe
from mapping import MapError
from planner.errors import PlanError
from service import __version__, problem_details
from service.dependencies import AUTH
from service.diskspace import DataDisk, DiskFull
from service.jobs import JobManager
from service.maps import MapRegistry, TooManyCells
from service.middleware import GuardMiddleware
from service.problem_details import MEDIA_TYPE
from service.routers import flights, health, plans, replays, ui, vehicles
from service.routers import maps as maps_router
from service.settings import Settings
from service.store import Store
from service.workers import WorkerCrashed

log = logging.getLogger("corridor.service")

DESCRIPTION = """Plan UAV inspection flights through pipe corridors and fly them on MAVLink vehicles.

Every request but `/health` and the docs needs `Authorization: Bearer <token>` (the token
`corridor serve` printed, or `CORRIDOR_API_TOKEN`); `CORRIDOR_PUBLIC_READS=true` opens the
reads for a demo. Errors are RFC 9457 problem details (`application/problem+json`): `title`,
`status`, `detail` saying what is wrong and where, `errors` per bad field."""


def _error_classes() -> list[tuple[type[Exception], int]]:
    return [(MapError, 400), (TooManyCells, 413), (PlanError, 400), (fe.NoVehicle, 409), (fe.FlightError, 400),
            (WorkerCrashed, 503), (TimeoutError, 503), (DiskFull, 507)]


def _build_routes(app: FastAPI) -> None:
    """Have FastAPI build every router's routes now: it builds an included router's routes the
    first time a request reaches it (0.1-0.35 s each on a loaded 2-core machine, in the event
    loop), so the first ``POST /plans`` after a start used to take that long. One match of a
    path no route has reaches every router (``BaseRoute.matches``, Starlette's public call)."""
    scope = {"type": "http", "path": "/\x00build-routes", "method": "GET", "root_path": "", "headers": [],
             "query_string": b""}
    for route in app.router.routes:
        route.matches(scope)


def create_app(settings: Settings | None = None, *, start_jobs: bool = True) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        disk = DataDisk(settings.data_dir, settings.disk_reserve_bytes, settings.min_free_bytes)
        store = Store(settings.db_path, settings.sqlite_synchronous, on_full=disk.release)
        maps = MapRegistry(store, settings.data_dir)
        new = maps.register_scenes(settings.scenes)
        if new:
            log.info("registered scene maps %s", new)
        jobs = JobManager(settings, store, maps, disk)
        app.state.settings, app.state.store, app.state.maps, app.state.jobs = settings, store, maps, jobs
        app.state.disk = disk
        if start_jobs:
            jobs.start()
        _build_routes(app)
        if start_jobs:
            jobs.start_workers()  # last: their start-up would compete with the server's
        try:
            yield
        finally:
            jobs.stop()

    app = FastAPI(title="corridor-planner", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  docs_url=None, redoc_url=None)  # offline docs: service/routers/ui.py
    app.state.settings = settings

    for cls, code in _error_classes():
        app.add_exception_handler(cls, problem_details.domain_handler(code))
    # Starlette types a handler's exception as Exception; each of these takes the class it is registered for
    app.add_exception_handler(RequestValidationError, cast(HTTPExceptionHandler, problem_details.validation_handler))
    app.add_exception_handler(StarletteHTTPException, cast(HTTPExceptionHandler, problem_details.http_handler))
    app.add_exception_handler(OSError, cast(HTTPExceptionHandler, problem_details.os_error_handler))
    app.add_exception_handler(Exception, problem_details.unexpected_handler)
    for r in (health, maps_router, plans, flights, replays):
        app.include_router(r.router)
    app.include_router(vehicles.router, dependencies=AUTH)
    # before ui.install, which completes this document for ReDoc
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]  # FastAPI's way to customise the schema
    ui.install(app)
    _add_guards(app, settings)
    return app


def _add_guards(app: FastAPI, settings: Settings) -> None:
    """Auth and body limits before anything reads the body; CORS outside them so a browser's
    preflight (OPTIONS, no token) is answered."""
    app.add_middleware(GuardMiddleware, settings=settings)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_credentials=False,
                           allow_methods=["GET", "POST", "DELETE", "OPTIONS"],
                           allow_headers=["Authorization", "Content-Type"], expose_headers=["Retry-After"],
                           max_age=600)


def _openapi(app: FastAPI) -> dict[str, Any]:
    """The generated schema, with error responses as problem+json only (FastAPI also lists
    ``application/json`` for a response model)."""
    if app.openapi_schema:
        return app.openapi_schema
    spec = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
    for ops in spec.get("paths", {}).values():
        for op in ops.values():
            for code, resp in (op.get("responses") or {}).items():
                content = resp.get("content") or {}
                if code[:1] in "45" and MEDIA_TYPE in content:
                    content.pop("application/json", None)
    app.openapi_schema = spec
    return spec
