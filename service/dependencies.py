"""Request dependencies: the app's shared objects and the API token check."""
from __future__ import annotations

import secrets

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="the server's API token (CORRIDOR_API_TOKEN)")


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request):
    return request.app.state.store


def get_maps(request: Request):
    return request.app.state.maps


def get_jobs(request: Request):
    return request.app.state.jobs


def require_token(request: Request, cred: HTTPAuthorizationCredentials | None = Depends(_bearer)) -> None:
    """Every request that changes state or commands a vehicle carries ``Authorization: Bearer <token>``."""
    token = request.app.state.settings.api_token
    if cred is None or cred.scheme.lower() != "bearer":
        raise HTTPException(401, "missing API token: send the header 'Authorization: Bearer <token>' "
                                 "(the token corridor serve printed, or CORRIDOR_API_TOKEN)",
                            headers={"WWW-Authenticate": "Bearer"})
    if not token or not secrets.compare_digest(cred.credentials.encode(), token.encode()):
        raise HTTPException(401, "wrong API token in the Authorization header", headers={"WWW-Authenticate": "Bearer"})
