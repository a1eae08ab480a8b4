"""Request dependencies: the app's shared objects and the API token check. They are ``async``
because they do not block: FastAPI runs a plain ``def`` dependency in its thread pool, a
thread hop per dependency per request."""
from __future__ import annotations

import secrets

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="the server's API token (CORRIDOR_API_TOKEN)")


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_store(request: Request):
    return request.app.state.store


async def get_maps(request: Request):
    return request.app.state.maps


async def get_jobs(request: Request):
    return request.app.state.jobs


async def require_token(request: Request, cred: HTTPAuthorizationCredentials | None = Depends(_bearer)) -> None:
    """Every request that changes state or commands a vehicle carries ``Authorization: Bearer <token>``."""
    token = request.app.state.settings.api_token
    if cred is None or cred.scheme.lower() != "bearer":
        raise HTTPException(401, "missing API token: send the header 'Authorization: Bearer <token>' "
                                 "(the token corridor serve printed, or CORRIDOR_API_TOKEN)",
                            headers={"WWW-Authenticate": "Bearer"})
    if not token or not secrets.compare_digest(cred.credentials.encode(), token.encode()):
        raise HTTPException(401, "wrong API token in the Authorization header", headers={"WWW-Authenticate": "Bearer"})
