"""Every error the API sends is one shape: RFC 9457 problem details
(``application/problem+json``): ``type``, ``title``, ``status``, ``detail`` (a sentence saying
what is wrong and where) and, for validation errors, ``errors`` (one entry per bad field).

The handlers here turn HTTPException, request validation errors and the domain errors
(MapError, PlanError, flight errors) into that shape; the ASGI guard (``service.middleware``)
uses ``problem_body`` for what it refuses before the app runs. Non-finite numbers a client sent
(Python's JSON parser accepts ``NaN``/``Infinity``) are echoed as strings so the body can always
be encoded."""
from __future__ import annotations

import json
import logging
import re
from collections.abc import Awaitable, Callable
from http import HTTPStatus
from typing import Any

from fastapi import Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from mapping.jsonable import json_safe  # the one numpy/NaN-to-JSON converter
from service.diskspace import is_disk_full

MEDIA_TYPE = "application/problem+json"


class FieldError(BaseModel):
    loc: list[str | int] = Field(description="where: body/query/path, then the field path")
    msg: str
    type: str


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str = Field("about:blank", description="a URI naming the kind of problem")
    title: str = Field(description="the HTTP status phrase")
    status: int
    detail: str = Field(description="what is wrong and where")
    instance: str | None = Field(None, description="the request path")
    errors: list[FieldError] | None = Field(None, description="validation errors, one per bad field")


def problem_body(status: int, detail: str, instance: str | None = None,
                 errors: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    try:
        title = HTTPStatus(status).phrase
    except ValueError:
        title = "Error"
    body: dict[str, Any] = {"type": "about:blank", "title": title, "status": status, "detail": detail}
    if instance:
        body["instance"] = instance
    if errors is not None:
        body["errors"] = errors
    return body


_SERVER_PATH = re.compile(r"(?<![\w.])/(?:tmp|home|root|work|var|usr|opt|data|srv|mnt|app|private)(?:/[\w.\-+]+)*"
                          r"/([\w.\-+]+)")


def scrub(detail: str) -> str:
    """A message for a client names files by their base name, never the server's folders."""
    return _SERVER_PATH.sub(r"\1", detail)


def problem(status: int, detail: str, request: Request | None = None, errors: list[dict[str, Any]] | None = None,
            headers: dict[str, str] | None = None) -> JSONResponse:
    body = problem_body(status, scrub(str(detail)), request.url.path if request is not None else None, errors)
    return JSONResponse(json_safe(body), status_code=status, media_type=MEDIA_TYPE, headers=headers)


def field_errors(raw: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """pydantic's error list -> ``FieldError`` dicts (no input echo: it may be huge or non-finite)."""
    out = []
    for e in raw:
        out.append({"loc": [x if isinstance(x, (int, str)) else str(x) for x in e.get("loc", ())],
                    "msg": str(e.get("msg", "invalid")), "type": str(e.get("type", "value_error"))})
    return out


def summary(errors: list[dict[str, Any]]) -> str:
    parts = [f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}" for e in errors[:5]]
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    return "; ".join(parts) + more if parts else "invalid request"


async def validation_handler(request: Request, exc: RequestValidationError) -> JSONResponse:
    errs = field_errors(jsonable_encoder(exc.errors(), custom_encoder={bytes: lambda b: b[:80].decode("utf-8", "replace")}))
    return problem(422, summary(errs), request, errs)


async def http_handler(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    detail = exc.detail
    errors = None
    if isinstance(detail, list):  # a hand-made validation error list
        errors = field_errors(detail)
        detail = summary(errors)
    elif not isinstance(detail, str):
        detail = json.dumps(json_safe(detail))
    headers = dict(getattr(exc, "headers", None) or {})
    if exc.status_code == 405:
        headers["Allow"] = ", ".join(allowed_methods(request))
        detail = f"{request.method} is not allowed on {request.url.path}; allowed: {headers['Allow']}"
    return problem(exc.status_code, detail, request, errors, headers=headers or None)


def allowed_methods(request: Request) -> list[str]:
    """Every method some route serves at this path (Starlette's 405 lists only the first
    matching route's): each method is tried against the app's routes."""

    out = []
    for m in ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE"):
        scope = {**request.scope, "method": m}
        if any(r.matches(scope)[0] == Match.FULL for r in request.app.routes):
            out.append(m)
    return out


async def unexpected_handler(request: Request, exc: Exception) -> JSONResponse:
    logging.getLogger("corridor.service").error("unhandled error on %s %s", request.method, request.url.path,
                                                exc_info=exc)
    return problem(500, f"internal error ({type(exc).__name__}); the server log has the details", request)


async def os_error_handler(request: Request, exc: OSError) -> JSONResponse:
    """A full disk (ENOSPC, EDQUOT) where a request wrote a file: 507 saying what is full (the
    disk then counts as full, ``service.diskspace``); any other OSError is a 500."""

    if not is_disk_full(exc):
        return await unexpected_handler(request, exc)
    disk = request.app.state.disk
    disk.release()
    return problem(507, str(disk.refusal(f"{request.method} {request.url.path}")), request)


def domain_handler(code: int) -> Callable[[Request, Exception], Awaitable[JSONResponse]]:
    async def handle(request: Request, exc: Exception) -> JSONResponse:
        return problem(code, str(exc), request)

    return handle


def _schema() -> dict[str, Any]:
    s = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    return s


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:  # FastAPI's type for ``responses``
    """OpenAPI ``responses`` for the error codes of an operation, all problem+json."""
    return {c: {"description": HTTPStatus(c).phrase, "model": Problem,
                "content": {MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}} for c in codes}
