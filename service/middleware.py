"""The guard in front of every route, as pure ASGI (it sees the request before any body byte is
read, which a FastAPI dependency cannot: FastAPI reads and parses the body first):

1. **Auth first.** Every route but the public ones (``/health``, the docs, the operator page's
   static files) needs ``Authorization: Bearer <token>``; a request without it is answered 401
   before its body is read, so an anonymous client cannot make the server buffer anything.
   ``public_reads`` opens GET/HEAD for a demo on a trusted network.
2. **Size limit while streaming.** A declared ``Content-Length`` over the route's limit is
   refused at once (413); a chunked body is counted as it arrives and refused the moment it
   passes the limit. Uploads (``POST /maps`` multipart, ``POST /replays``) may be
   ``max_upload_bytes``; every other body ``max_json_bytes``.
3. **Slow bodies.** A body that stalls longer than ``body_timeout_s`` between chunks is answered
   408 (headers are timed out in ``service.server``'s protocol).
"""
from __future__ import annotations

import asyncio
import json
import secrets

from fastapi import HTTPException

from service.problems import MEDIA_TYPE, problem_body

PUBLIC_PREFIXES = ("/health", "/docs", "/redoc", "/openapi.json", "/static", "/ui/", "/favicon.ico")  # /ui/: page assets
UPLOAD_ROUTES = {("POST", "/maps"), ("POST", "/replays")}


class RequestRefused(HTTPException):
    """Raised from ``receive``: an HTTPException so FastAPI's body reader lets it through to the
    problem handler (it turns other exceptions into a vague 400)."""

    def __init__(self, status: int, detail: str) -> None:
        super().__init__(status, detail, headers={"Connection": "close"})
        self.status = status


def is_public(method: str, path: str, public_reads: bool) -> bool:
    if method == "OPTIONS":  # CORS preflights (answered by the CORS middleware outside this one)
        return True
    if path == "/" or path.startswith(PUBLIC_PREFIXES):
        return method in ("GET", "HEAD")
    return public_reads and method in ("GET", "HEAD")


def token_ok(headers: dict[bytes, bytes], token: str | None) -> tuple[bool, str]:
    raw = headers.get(b"authorization")
    if raw is None:
        return False, ("missing API token: send the header 'Authorization: Bearer <token>' "
                       "(the token corridor serve printed, or CORRIDOR_API_TOKEN)")
    scheme, _, cred = raw.decode("latin-1").partition(" ")
    if scheme.lower() != "bearer" or not cred:
        return False, "the Authorization header must be 'Bearer <token>'"
    if not token or not secrets.compare_digest(cred.strip().encode("latin-1", "replace"), token.encode()):
        return False, "wrong API token in the Authorization header"
    return True, ""


class GuardMiddleware:
    def __init__(self, app, settings) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        method, path = scope["method"], scope["path"]
        headers = dict(scope.get("headers") or [])
        s = self.settings
        if not is_public(method, path, s.public_reads):
            ok, why = token_ok(headers, s.api_token)
            if not ok:
                return await _refuse(send, 401, why, path, {"www-authenticate": "Bearer"})
        limit = s.max_upload_bytes if (method, path.rstrip("/")) in UPLOAD_ROUTES else s.max_json_bytes
        length = headers.get(b"content-length")
        if length is not None:
            try:
                n = int(length)
            except ValueError:
                return await _refuse(send, 400, "Content-Length is not a number", path)
            if n > limit:
                return await _refuse(send, 413, f"request body of {n:,} bytes is over this route's limit of "
                                                f"{limit:,} bytes", path)
        started = False
        state = {"seen": 0, "done": False}

        async def guarded_receive():
            if state["done"]:
                return await receive()
            try:
                msg = await asyncio.wait_for(receive(), s.body_timeout_s)
            except asyncio.TimeoutError:
                raise RequestRefused(408, f"the request body stalled for over {s.body_timeout_s:g} s") from None
            if msg["type"] == "http.request":
                state["seen"] += len(msg.get("body", b""))
                if state["seen"] > limit:
                    raise RequestRefused(413, f"request body is over this route's limit of {limit:,} bytes")
                if not msg.get("more_body", False):
                    state["done"] = True
            else:
                state["done"] = True
            return msg

        async def tracking_send(msg):
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, guarded_receive, tracking_send)
        except RequestRefused as exc:
            if not started:
                await _refuse(send, exc.status, exc.detail, path)


async def _refuse(send, status: int, detail: str, path: str, extra: dict | None = None) -> None:
    body = json.dumps(problem_body(status, detail, path)).encode()
    hdrs = [(b"content-type", MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode()),
            (b"connection", b"close")]
    hdrs += [(k.encode(), v.encode()) for k, v in (extra or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": hdrs})
    await send({"type": "http.response.body", "body": body})
