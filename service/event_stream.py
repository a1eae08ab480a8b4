"""The Server-Sent Events that follow one job's row in the store (``GET /plans/{id}/events``,
``GET /flights/{id}/events``): the row is read every ``POLL_S``, what changed in it is sent,
and the stream ends with the job, when the row is deleted, when the client goes, or after
``idle_s`` with nothing new (``event: idle``: the client reconnects if it still cares). What
counts as a change is the route's own (``Changes``); the loop around it is this one."""
from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator, Callable
from typing import Any, Protocol

from starlette.requests import Request

#: how often a follower reads the job's row (seconds)
POLL_S = 0.25

Row = dict[str, Any]
Event = dict[str, str]


class Changes(Protocol):
    """The events a new reading of the row gives (none when nothing the follower needs changed);
    ``now`` is the event loop's clock."""

    def __call__(self, row: Row, now: float, /) -> list[Event]: ...


async def follow_row(job_id: str, read: Callable[[], Row | None], changes: Changes, final: Callable[[Row], bool],
                     request: Request, idle_s: float) -> AsyncIterator[Event]:
    """The events of job ``job_id`` until it ends (``final(row)``) or the stream stops (module doc)."""
    loop = asyncio.get_running_loop()
    last_event = loop.time()
    while True:
        row = read()
        if row is None:  # deleted meanwhile
            return
        events = changes(row, loop.time())
        for event in events:
            yield event
        if events:
            last_event = loop.time()
        if final(row) or await request.is_disconnected():
            return
        if loop.time() - last_event > idle_s:
            yield {"event": "idle", "data": json.dumps({"id": job_id, "idle_s": idle_s})}
            return
        await asyncio.sleep(POLL_S)
