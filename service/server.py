"""How the app is served: uvicorn options from the settings, in one place (``corridor serve``
uses ``uvicorn_config``).

uvicorn times out only idle keep-alive connections; a client that opens a connection and
sends half its request headers is held for ever (the slowloris attack). ``GuardedH11Protocol``
closes a connection whose request headers are not complete within ``header_timeout_s`` of the
connection opening (or of the previous response); stalled bodies are the ASGI guard's
(``service.middleware``). ``limit_concurrency`` answers 503 beyond that many connections."""
from __future__ import annotations

import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol


def guarded_protocol(header_timeout_s: float) -> type:
    class GuardedH11Protocol(H11Protocol):
        def connection_made(self, transport) -> None:  # type: ignore[override]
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

        def _headers_overdue(self, cycle) -> None:
            """No new request since the timer was armed (``cycle`` unchanged): the client is
            sending its headers too slowly or not at all."""
            if self.cycle is cycle and not self.transport.is_closing():
                self.transport.close()

        def connection_lost(self, exc) -> None:
            t = getattr(self, "_header_timer", None)
            if t is not None:
                t.cancel()
            super().connection_lost(exc)

    return GuardedH11Protocol


def uvicorn_config(app, settings, **kw) -> uvicorn.Config:
    return uvicorn.Config(app, http=guarded_protocol(settings.header_timeout_s),
                          timeout_keep_alive=settings.keep_alive_s, limit_concurrency=settings.limit_concurrency,
                          h11_max_incomplete_event_size=64 * 1024, timeout_graceful_shutdown=3, **kw)
