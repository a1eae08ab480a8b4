"""How the app is served: uvicorn options from the settings, in one place (``corridor serve``
uses ``uvicorn_config``).

uvicorn times out only idle keep-alive connections; a client that opens a connection and
sends half its request headers is held for ever (the slowloris attack). ``GuardedProtocol`` closes
a connection whose request headers are not complete within ``header_timeout_s`` of the
connection opening (or of the previous response); stalled bodies are the ASGI guard's
(``service.middleware``). ``limit_concurrency`` answers 503 beyond that many connections, as
problem+json like every other error (uvicorn's own answer is plain text: the protocol does the
counting here and hands such a request to ``overloaded`` instead)."""
from __future__ import annotations

import asyncio
import json
from typing import TYPE_CHECKING, Any

import uvicorn
from starlette.types import ASGIApp, Receive, Scope, Send
from uvicorn.protocols.http.h11_impl import H11Protocol

from service.problem_details import MEDIA_TYPE, problem_body

if TYPE_CHECKING:
    from service.settings import Settings

try:  # uvicorn's fast parser (the "auto" choice when installed)
    from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol as _Base
except ImportError:  # pragma: no cover
    _Base = H11Protocol  # type: ignore[misc, assignment]  # h11's protocol has the same hooks; mypy checks httptools'


def guarded_protocol(header_timeout_s: float) -> type:
    """httptools' protocol (or h11's) with a timer on the request headers; both keep the
    current request in ``self.cycle`` and call ``on_response_complete`` after each response."""

    class GuardedProtocol(_Base):
        def __init__(self, *args: Any, **kw: Any) -> None:
            super().__init__(*args, **kw)
            self._limit, self.limit_concurrency = self.limit_concurrency, None  # counted here, not by uvicorn

        def on_headers_complete(self) -> None:
            """httptools' hook that picks the app for the request: ``overloaded`` past the limit."""
            if self._limit is None or (len(self.connections) < self._limit and len(self.tasks) < self._limit):
                return super().on_headers_complete()
            app, self.app = self.app, overloaded
            try:
                super().on_headers_complete()
            finally:
                self.app = app

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]  # uvicorn narrows asyncio's BaseTransport
            super().connection_made(transport)
            self._arm_header_timer()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            self._arm_header_timer()

        def _arm_header_timer(self) -> None:
            old = getattr(self, "_header_timer", None)
            if old is not None:
                old.cancel()
            cycle = self.cycle
            self._header_timer = self.loop.call_later(header_timeout_s, self._headers_overdue, cycle)

        def _headers_overdue(self, cycle: object) -> None:  # compared by identity only
            """No new request since the timer was armed (``cycle`` unchanged): the client is
            sending its headers too slowly or not at all."""
            if self.cycle is cycle and not self.transport.is_closing():
                self.transport.close()

        def connection_lost(self, exc: Exception | None) -> None:
            t = getattr(self, "_header_timer", None)
            if t is not None:
                t.cancel()
            super().connection_lost(exc)

    return GuardedProtocol


async def overloaded(scope: Scope, receive: Receive, send: Send) -> None:  # noqa: ARG001 (an ASGI app's signature)
    """The answer past ``limit_concurrency``: 503 problem+json, try again shortly."""

    body = json.dumps(problem_body(503, "the server is at its connection limit (limit_concurrency); retry shortly",
                                   scope.get("path"))).encode()
    await send({"type": "http.response.start", "status": 503,
                "headers": [(b"content-type", MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode()),
                            (b"retry-after", b"1"), (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})


def uvicorn_config(app: ASGIApp, settings: Settings, **kw: Any) -> uvicorn.Config:
    return uvicorn.Config(app, http=guarded_protocol(settings.header_timeout_s),
                          timeout_keep_alive=settings.keep_alive_s, limit_concurrency=settings.limit_concurrency,
                          h11_max_incomplete_event_size=64 * 1024, timeout_graceful_shutdown=3, **kw)
