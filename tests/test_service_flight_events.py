"""``GET /flights/{id}/events`` against a real ``corridor serve`` and its built-in vehicle: the
operator page follows a flight through it (no polling). The stream starts with the flight's
current state, sends each change of status and progress and, while the telemetry log grows,
``track`` events (the live track's cue), and ends with the final state; a
reconnect after the end gets that final state and ends at once; an unknown flight is 404, a
request without the token 401 (the guard middleware: as every stream, capped per client, 429)."""
from __future__ import annotations

import json
import time

import httpx
import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # starts a server and flies its built-in vehicle

# the vehicle holds 600 s (vehicle time) at take-off: the flight is running while the test looks
LONG_HOLD = {"takeoff_hold_s": 600.0, "hold_s": 600.0}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("serve-flight-events"), workers=1,
                       env={"CORRIDOR_SIM_SPEEDUP": "20", "CORRIDOR_MAX_STREAMS_PER_CLIENT": "2",
                            "CORRIDOR_FLIGHT_TIME_LIMIT_S": "20000"}) as s:
        yield s


@pytest.fixture(scope="module")
def plan(server) -> dict:
    with server.client(headers=server.auth, timeout=120) as c:
        r = c.post("/plans", json={"map_id": "scene1", "population": 12, "iterations": 8, "waypoints": 5})
        assert r.status_code == 202, r.text
        p = server.wait_plan(r.json()["id"], timeout=300)
    assert p["status"] == "done", p
    return p


def _fly(server, plan: dict, profile: dict | None = None) -> str:
    with server.client(headers=server.auth, timeout=120) as c:
        for f in c.get("/flights?status=running").json()["flights"]:  # the vehicle free for this test
            c.delete(f"/flights/{f['id']}")
        body = {"plan_id": plan["id"], "vehicle": "sim", **({"profile": profile} if profile else {})}
        for _ in range(3000):  # a stopped flight releases the vehicle once it has landed (<= 300 s)
            r = c.post("/flights", json=body)
            if not (r.status_code == 409 and "busy" in r.text):
                break
            time.sleep(0.1)
        assert r.status_code == 202, r.text
        return r.json()["id"]


def _events(lines) -> list[tuple[str, dict]]:
    """(event, data) pairs of an SSE body's lines, pings (comments) left out."""
    out, name = [], None
    for line in lines:
        if line.startswith("event:"):
            name = line.split(":", 1)[1].strip()
        elif line.startswith("data:"):
            out.append((name, json.loads(line[5:])))
    return out


def test_a_flight_streams_its_changes_and_the_stream_ends_at_the_final_state(server, plan):
    fid = _fly(server, plan)
    t0 = time.time()
    with httpx.stream("GET", f"{server.base}/flights/{fid}/events", headers=server.auth, timeout=600) as r:
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        events = _events(r.iter_lines())   # returns only when the server ends the stream
    assert time.time() - t0 < 600
    assert events and {name for name, _ in events} == {"status", "track"}, events
    # the telemetry log grows while it flies: track events (the live track's cue), growing sizes
    sizes = [d["tlog_bytes"] for name, d in events if name == "track"]
    assert len(sizes) >= 2 and sizes == sorted(set(sizes)) and sizes[0] > 0, sizes
    events = [(n, d) for n, d in events if n == "status"]
    statuses = [d["status"] for _, d in events]
    assert statuses[-1] == "done", statuses
    assert "running" in statuses and statuses.index("running") < len(statuses) - 1
    # progress changes while it flies (the page's status line and live track follow them)
    progress = [json.dumps(d["progress"], sort_keys=True) for _, d in events if d["status"] == "running"]
    assert len(set(progress)) >= 3, progress
    assert all(d["id"] == fid and d["plan_id"] == plan["id"] and d["vehicle"] == "sim" for _, d in events)
    assert all("report" not in d for _, d in events)  # the report is GET /flights/{id}'s
    final = server.client(headers=server.auth).get(f"/flights/{fid}").json()
    assert final["status"] == "done" and final["progress"] == events[-1][1]["progress"]
    # a client reconnecting after the end gets the final state once and the stream ends
    r = httpx.get(f"{server.base}/flights/{fid}/events", headers=server.auth, timeout=60)
    assert [(n, d["status"]) for n, d in _events(r.text.splitlines())] == [("status", "done")]


def test_a_stopped_flight_ends_its_stream_with_cancelled(server, plan):
    fid = _fly(server, plan, LONG_HOLD)
    with httpx.stream("GET", f"{server.base}/flights/{fid}/events", headers=server.auth, timeout=600) as r:
        assert r.status_code == 200
        seen = []
        for line in r.iter_lines():
            if line.startswith("data:") and "status" in json.loads(line[5:]):
                seen.append(json.loads(line[5:])["status"])
                if seen[-1] == "running" and seen.count("running") == 1:
                    # in the air (holding): stop it while this stream is open
                    assert httpx.delete(f"{server.base}/flights/{fid}", headers=server.auth,
                                        timeout=60).status_code == 204
    assert seen[-1] == "cancelled" and "running" in seen, seen


def test_unknown_flight_is_404_and_no_token_is_401(server):
    r = httpx.get(f"{server.base}/flights/flight-nope/events", headers=server.auth, timeout=60)
    assert r.status_code == 404 and r.headers["content-type"] == "application/problem+json"
    assert "flight-nope" in r.json()["detail"]
    r = httpx.get(f"{server.base}/flights/flight-nope/events", timeout=60)
    assert r.status_code == 401 and "token" in r.json()["detail"]
    r = httpx.get(f"{server.base}/flights/flight-nope/events", headers={"Authorization": "Bearer wrong"}, timeout=60)
    assert r.status_code == 401


def test_flight_streams_count_against_the_clients_stream_cap(server, plan):
    """Two streams per client here (CORRIDOR_MAX_STREAMS_PER_CLIENT): with two flight streams
    open a third stream, of a flight or of a plan, is 429 while the rest of the API answers."""
    fid = _fly(server, plan, LONG_HOLD)
    clients = [server.client(headers=server.auth, timeout=60) for _ in range(2)]
    opened, held = [], []
    try:
        for k in clients:
            cm = k.stream("GET", f"/flights/{fid}/events")
            resp = cm.__enter__()
            opened.append(cm)
            assert resp.status_code == 200
            lines = resp.iter_lines()
            held.append(lines)  # kept: a dropped line iterator closes its connection (httpcore)
            assert next(lines) == "event: status"
        for path in (f"/flights/{fid}/events", f"/plans/{plan['id']}/events"):
            r = httpx.get(f"{server.base}{path}", headers=server.auth, timeout=60)
            assert r.status_code == 429 and "2 event streams" in r.json()["detail"], (path, r.text)
            assert r.headers["retry-after"]
        assert httpx.get(f"{server.base}/flights/{fid}", headers=server.auth, timeout=60).status_code == 200
    finally:
        for cm in opened:
            cm.__exit__(None, None, None)
        for k in clients:
            k.close()
        httpx.delete(f"{server.base}/flights/{fid}", headers=server.auth, timeout=60)
