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
4. **A full disk.** While the data folder's disk is full (``service.diskspace``) a request that
   creates something (``POST`` of maps, plans, flights, replays) is 507 before it is read, and an
   upload whose declared size would not leave the minimum free is 507 too; deletions pass.
5. **Event streams.** At most ``max_streams_per_client`` open ``GET /plans/{id}/events`` and
   ``GET /flights/{id}/events`` together per
   client address (429 beyond): a client holding streams open cannot take every connection the
   server has (``limit_concurrency``) from the rest of the API.
6. **Unexpected errors** are answered 500 (problem+json) here, so the connection stays open
   (Starlette's outermost error handler re-raises to the server, which closes it).
"""
from __future__ import annotations

import asyncio
import json
import logging
import re
import secrets
from collections import Counter
from collections.abc import Iterable
from typing import TYPE_CHECKING

from fastapi import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.diskspace import DiskFull
from service.problem_details import MEDIA_TYPE, problem_body

if TYPE_CHECKING:
    from service.settings import Settings

PUBLIC_PREFIXES = ("/health", "/docs", "/redoc", "/openapi.json", "/static", "/ui/", "/favicon.ico")  # /ui/: page assets
UPLOAD_ROUTES = {("POST", "/maps"), ("POST", "/replays")}
CREATING_ROUTES = {"/maps", "/plans", "/flights", "/replays"}  # POST here writes a new row (and files)
EVENT_STREAM = re.compile(r"^/(plans|flights)/[^/]+/events/?$")

log = logging.getLogger("corridor.service")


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


def token_ok(raw_headers: Iterable[tuple[bytes, bytes]], token: str | None) -> tuple[bool, str]:
    sent = [v for k, v in raw_headers if k == b"authorization"]
    if len(sent) > 1:  # which one counts would be up to the parser (the last won): refuse both
        return False, f"{len(sent)} Authorization headers: send exactly one, 'Authorization: Bearer <token>'"
    raw = sent[0] if sent else None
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
    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings
        self._streams: Counter[str] = Counter()  # open event streams per client address

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        method, path = scope["method"], scope["path"]
        headers = dict(scope.get("headers") or [])
        s = self.settings
        if not is_public(method, path, s.public_reads):
            ok, why = token_ok(scope.get("headers") or [], s.api_token)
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
        full = _disk_refusal(scope, method, path, length)
        if full is not None:
            return await _refuse(send, 507, full, path)
        no_body = length in (None, b"0") and b"transfer-encoding" not in headers
        if method == "GET" and EVENT_STREAM.match(path):
            return await self._stream(scope, receive, send, path, no_body)
        await self._guarded(scope, receive, send, limit, no_body)

    async def _stream(self, scope: Scope, receive: Receive, send: Send, path: str, no_body: bool) -> None:
        """An event stream, counted against its client's cap while it is open."""
        client = (scope.get("client") or ("?", 0))[0]
        cap = self.settings.max_streams_per_client
        if self._streams[client] >= cap:
            return await _refuse(send, 429, f"{cap} event streams are open from this client already (the "
                                            "server's limit); close one or poll GET /plans/{id} or /flights/{id}", path,
                                 {"retry-after": "5"})
        self._streams[client] += 1
        try:
            await self._guarded(scope, receive, send, self.settings.max_json_bytes, no_body)
        finally:
            self._streams[client] -= 1
            if self._streams[client] <= 0:
                del self._streams[client]

    async def _guarded(self, scope: Scope, receive: Receive, send: Send, limit: int, no_body: bool) -> None:
        """``no_body``: a request without a body is never timed out waiting for one (an event
        stream's disconnect listener waits on ``receive`` for as long as the stream is open)."""
        s, path = self.settings, scope["path"]
        started = False
        state = {"seen": 0, "done": no_body}

        async def guarded_receive() -> Message:
            if state["done"]:
                return await receive()
            try:
                msg = await asyncio.wait_for(receive(), s.body_timeout_s)
            except TimeoutError:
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

        async def tracking_send(msg: Message) -> None:
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, guarded_receive, tracking_send)
        except RequestRefused as exc:
            if not started:
                await _refuse(send, exc.status, exc.detail, path)
        except Exception as exc:
            if started:
                raise
            log.error("unhandled error on %s %s", scope["method"], path, exc_info=exc)
            await _refuse(send, 500, f"internal error ({type(exc).__name__}); the server log has the details",
                          path, close=False)


def _disk_refusal(scope: Scope, method: str, path: str, length: bytes | None) -> str | None:
    """Why a creating request cannot be taken on this disk (None: it can)."""
    if method != "POST" or path.rstrip("/") not in CREATING_ROUTES:
        return None
    disk = getattr(scope["app"].state, "disk", None) if "app" in scope else None
    if disk is None:
        return None
    try:
        disk.check_room(int(length or 0), f"POST {path.rstrip('/')}")
    except DiskFull as exc:
        return str(exc)
    return None


async def _refuse(send: Send, status: int, detail: str, path: str, extra: dict[str, str] | None = None,
                  close: bool = True) -> None:
    body = json.dumps(problem_body(status, detail, path)).encode()
    hdrs = [(b"content-type", MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode())]
    if close:
        hdrs.append((b"connection", b"close"))
    hdrs += [(k.encode(), v.encode()) for k, v in (extra or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": hdrs})
    await send({"type": "http.response.body", "body": body})
