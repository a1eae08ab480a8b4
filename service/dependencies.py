"""Request dependencies, typed (``Annotated[..., Depends()]``): the app's shared objects.

Auth is not a dependency: ``service.middleware.GuardMiddleware`` checks the token before any
body byte is read (a dependency runs only after FastAPI has read and parsed the body).
``require_token`` is kept as the OpenAPI security declaration of the protected operations.
They are ``async`` because they do not block: FastAPI runs a plain ``def`` dependency in its
thread pool, a thread hop per dependency per request."""
from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.jobs import JobManager
from service.maps import MapRegistry
from service.settings import Settings
from service.store import Store

_bearer = HTTPBearer(auto_error=False, description="the server's API token (CORRIDOR_API_TOKEN)")


# ``app.state`` is untyped (Starlette's ``State``): each shared object is named with its type here, once


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_store(request: Request) -> Store:
    store: Store = request.app.state.store
    return store


async def get_maps(request: Request) -> MapRegistry:
    maps: MapRegistry = request.app.state.maps
    return maps


async def get_jobs(request: Request) -> JobManager:
    jobs: JobManager = request.app.state.jobs
    return jobs


async def require_token(cred: HTTPAuthorizationCredentials | None = Depends(_bearer)) -> None:
    """Declares the bearer scheme in OpenAPI; the check itself ran in the guard middleware."""


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
MapsDep = Annotated[MapRegistry, Depends(get_maps)]
JobsDep = Annotated[JobManager, Depends(get_jobs)]
AUTH = [Depends(require_token)]
