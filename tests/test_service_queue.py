"""Issue 9 items 5 and 6: the queue limit holds under concurrent requests (the count and the
insert are one transaction) and a full queue answers 429 with ``Retry-After``; a plan whose
cancel was asked for before the server was SIGKILLed ends ``cancelled`` after the restart and
its event stream ends. Also ``GET /plans`` paging and filters."""
from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from service.store import Store
from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

LONG = {"map_id": "scene2", "population": 60, "iterations": 5000, "waypoints": 20}
ENV = {"CORRIDOR_MAX_BUDGET": str(50_000_000), "CORRIDOR_MAX_QUEUED_JOBS": "10"}


@pytest.mark.slow
def test_queue_limit_is_atomic_and_a_full_queue_is_429(tmp_path):
    with ServerProcess(tmp_path / "data", workers=1, env=ENV) as s, s.client() as c:
        first = c.post("/plans", json=LONG).json()["id"]
        s.wait_plan(first, until=("running",), timeout=60)  # the one driver is busy: the rest wait

        def post(i: int) -> httpx.Response:
            with s.client() as cc:
                return cc.post("/plans", json={**LONG, "seed": i})

        with ThreadPoolExecutor(50) as ex:
            replies = list(ex.map(post, range(50)))
        codes = [r.status_code for r in replies]
        assert codes.count(202) == 10, codes
        assert codes.count(429) == 40, codes
        full = next(r for r in replies if r.status_code == 429)
        assert int(full.headers["retry-after"]) > 0 and "queue is full" in full.json()["detail"]
        assert c.get("/health").json()["queue_depth"] == 10
        # paging and filters
        page1 = c.get("/plans", params={"status": "queued", "limit": 4}).json()
        page2 = c.get("/plans", params={"status": "queued", "limit": 4, "offset": 4}).json()
        ids1, ids2 = [p["id"] for p in page1["plans"]], [p["id"] for p in page2["plans"]]
        assert len(ids1) == 4 and len(ids2) == 4 and not set(ids1) & set(ids2)
        assert all(p["status"] == "queued" for p in page1["plans"] + page2["plans"])
        assert [p["id"] for p in c.get("/plans", params={"status": "running"}).json()["plans"]] == [first]
        assert c.get("/plans", params={"map_id": "scene1"}).json()["plans"] == []
        assert c.get("/plans", params={"status": "bogus"}).status_code == 422
        for r in replies:
            if r.status_code == 202:
                c.delete(f"/plans/{r.json()['id']}")
        c.delete(f"/plans/{first}")


@pytest.mark.slow
def test_cancel_asked_before_a_sigkill_ends_cancelled_after_restart(tmp_path):
    data = tmp_path / "data"
    a = ServerProcess(data, workers=1, env=ENV).start()
    try:
        with a.client() as c:
            pid = c.post("/plans", json=LONG).json()["id"]
            a.wait_plan(pid, until=("running",), timeout=60)
    finally:
        a.kill()
    # what the store holds when the SIGKILL lands between DELETE and the worker stopping
    st = Store(data / "corridor.db")
    st.request_cancel(pid)
    assert st.get_plan(pid)["status"] == "running" and st.get_plan(pid)["cancel_requested"]
    del st
    b = ServerProcess(data, workers=1, env=ENV, port=a.port).start()
    try:
        with b.client() as c:
            d = c.get(f"/plans/{pid}").json()
            assert d["status"] == "cancelled", d
            events = []
            with httpx.stream("GET", f"{b.base}/plans/{pid}/events", timeout=30, headers=b.auth) as r:
                for line in r.iter_lines():
                    if line.startswith("data:"):
                        events.append(json.loads(line[5:]))
            assert events and events[-1]["status"] == "cancelled"
            assert c.get("/health").json()["queue_depth"] == 0
    finally:
        b.stop()
