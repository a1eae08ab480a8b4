"""Issue 9 items 2, 10, 15 (replays): the service's own flight replayed through
``POST /replays`` (it answered 500 before: the ReplayResult went to SQLite as it was), on a
box map (before: "give --map SCENE|FILE", a CLI hint, since the replay did not get the map); a
bad tlog is a 400 that leaves nothing in the data folder; flights are listed, stopped and
deleted. One short flight on the built-in vehicle, sped up."""
from __future__ import annotations

import time

import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

BOX_MAP = {"name": "short", "resolution": 0.2, "bounds": [[0, 0, 0], [12, 4, 3]],
           "boxes": [{"min": [0, 0, 0], "max": [12, 4, 0.2]},  # the floor (take-off and landing)
                     {"min": [5.5, 0, 0], "max": [6.5, 1.6, 3]}]}
MISSION = {"start": [1, 2, 1.2], "inspection_points": [], "end": [11, 2, 1.2],
           "population": 16, "iterations": 15, "waypoints": 6}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("replays"), workers=1, env={"CORRIDOR_SIM_SPEEDUP": "20"}) as s:
        yield s


@pytest.fixture(scope="module")
def flown(server):
    with server.client() as c:
        m = c.post("/maps", json=BOX_MAP)
        assert m.status_code == 201, m.text
        plan = server.wait_plan(c.post("/plans", json={"map_id": m.json()["id"], **MISSION}).json()["id"])
        assert plan["status"] == "done", plan
        fid = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"}).json()["id"]
        f = server.wait_flight(fid)
        assert f["status"] == "done", f
        tlog = c.get(f"/flights/{fid}/tlog")
        assert tlog.status_code == 200
        return plan, f, tlog.content


@pytest.mark.slow
def test_the_services_own_flight_on_a_box_map_replays(server, flown):
    plan, flight, tlog = flown
    with server.client() as c:
        r = c.post("/replays", files={"tlog": ("flight.tlog", tlog)}, data={"plan_id": plan["id"]}, timeout=300)  # on a niced worker
        assert r.status_code == 201, r.text
        rep = r.json()["report"]
        assert rep["cross_track"]["max_m"] == pytest.approx(flight["report"]["cross_track"]["max_m"], abs=0.05)
        assert rep["clearance"]["min_m"] is not None  # the map was there: clearances computed
        rid = r.json()["id"]
        assert c.get(f"/replays/{rid}").json()["report"]["cross_track"] == rep["cross_track"]
        assert rid in [x["id"] for x in c.get("/replays", params={"plan_id": plan["id"]}).json()["replays"]]
        assert str(server.data_dir) not in r.text


def test_a_bad_tlog_is_400_and_leaves_nothing(server, flown):
    plan, _, _ = flown
    replays = server.data_dir / "replays"  # made by the first replay (maybe not run yet: -m "not slow")
    before = set(replays.iterdir()) if replays.is_dir() else set()
    with server.client() as c:
        r = c.post("/replays", files={"tlog": ("x.tlog", b"\xfe\x09garbage" * 100)}, data={"plan_id": plan["id"]})
        assert 400 <= r.status_code < 500, r.text
        assert r.headers["content-type"] == "application/problem+json"
        r = c.post("/replays", files={"tlog": ("x.tlog", b"")}, data={"plan_id": plan["id"]})
        assert r.status_code == 400 and "empty" in r.json()["detail"]
    assert (set(replays.iterdir()) if replays.is_dir() else set()) == before


def test_flights_are_listed_and_paged(server, flown):
    plan, flight, _ = flown
    with server.client() as c:
        d = c.get("/flights", params={"plan_id": plan["id"]}).json()
        assert [f["id"] for f in d["flights"]] == [flight["id"]] and d["flights"][0]["report"] is None
        assert c.get("/flights", params={"status": "running"}).json()["flights"] == []
        assert c.get("/flights", params={"offset": 1, "plan_id": plan["id"]}).json()["flights"] == []
        assert c.get("/flights", params={"vehicle": "sim", "limit": 1}).json()["limit"] == 1


def test_a_finished_flight_cannot_be_stopped_and_is_deleted_with_its_files(server, flown):
    _, flight, _ = flown
    fid = flight["id"]
    with server.client() as c:
        assert c.post(f"/flights/{fid}/abort").status_code == 409
        folder = server.data_dir / "flights" / fid
        assert folder.is_dir()
        # (delete last: other tests of this module use the flight)
        r = c.delete(f"/flights/{fid}")
        assert r.status_code == 204
        assert not folder.exists() and c.get(f"/flights/{fid}").status_code == 404


@pytest.mark.slow
def test_a_running_flight_is_stopped_and_lands(server, flown):
    plan, _, _ = flown
    with server.client() as c:
        fid = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"}).json()["id"]
        t0 = time.time()
        while c.get(f"/flights/{fid}").json()["status"] != "running":
            assert time.time() - t0 < 60
            time.sleep(0.1)
        r = c.post(f"/flights/{fid}/abort")
        assert r.status_code == 200
        f = server.wait_flight(fid)
        assert f["status"] == "cancelled" and "landed" in f["error"], f
        assert f["report"]["aborted"] is True
        assert [v for v in c.get("/vehicles").json()["vehicles"] if v["name"] == "sim"][0]["busy"] is False
