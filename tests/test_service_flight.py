"""The whole flow through the REST service, as an operator UI or a SITL mission test drives it:
scene -> POST /plans -> done -> the .plan mission -> POST /flights on vehicle ``sim`` (the built-in
MAVLink vehicle, flown through MAVSDK by the server) -> the tracking report meets the flight
targets; the track, tlog and report picture can be downloaded."""
from __future__ import annotations

import csv
import io

import pytest

from flight.run import TARGET_MAX_XTE_M
from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("serve-fly"), workers=2,
                       env={"CORRIDOR_SIM_SPEEDUP": "20"}) as s:
        yield s


@pytest.mark.slow
def test_scene1_plan_mission_flight_report(server, tmp_path):
    with server.client(headers=server.auth) as c:
        r = c.post("/plans", json={"map_id": "scene1", "population": 60, "iterations": 60, "seed": 1})
        assert r.status_code == 202, r.text
        plan = server.wait_plan(r.json()["id"], timeout=180)
        assert plan["status"] == "done", plan
        assert plan["result"]["breakdown"]["feasible"]

        qgc = c.get(f"/plans/{plan['id']}/mission", params={"format": "plan"})
        assert qgc.status_code == 200
        doc = qgc.json()
        assert doc["fileType"] == "Plan" and doc["mission"]["version"] == 2
        n_wp = sum(it.get("command") == 16 for it in doc["mission"]["items"])
        assert len(plan["result"]["fixed_index"]) <= n_wp <= len(plan["result"]["waypoints"])

        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"})
        assert r.status_code == 202, r.text
        fid = r.json()["id"]
        busy = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"})
        assert busy.status_code == 409 and "busy" in busy.json()["detail"]

        f = server.wait_flight(fid, timeout=400)
        assert f["status"] == "done", f
        rep = f["report"]
        assert rep["inspection_points_reached"], rep["inspection_points_missed"]
        assert rep["cross_track"]["max_m"] < TARGET_MAX_XTE_M
        assert rep["clearance"]["min_m"] >= plan["result"]["uav_radius"]
        assert rep["targets"]["all_met"]
        # the flight flew exactly the mission the .plan describes
        assert len(rep["waypoints"]) == n_wp

        track = c.get(f"/flights/{fid}/track")
        assert track.status_code == 200
        rows = list(csv.DictReader(line for line in io.StringIO(track.text) if not line.startswith("#")))
        assert len(rows) > 10 * rep["flight_time_s"] * 0.9  # 10 Hz or more over the flight
        tlog = c.get(f"/flights/{fid}/tlog")
        assert tlog.status_code == 200 and len(tlog.content) > 10_000
        (tmp_path / "f.tlog").write_bytes(tlog.content)
        from flight.tlog import read_tlog

        assert len(read_tlog(tmp_path / "f.tlog").track) == len(rows)  # the report's track is the tlog's
        png = c.get(f"/flights/{fid}/report.png")
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"

        # the vehicle is free again
        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim", "profile": {"hold_s": -1}})
        assert r.status_code in (400, 422) and "hold_s" in r.text


@pytest.mark.slow
def test_gps_off_is_checked_before_the_flight_is_queued(server):
    """A GPS-denied request names what is wrong: a vehicle without the product's position feed
    (422), an error model on a GPS flight (422), a bad error-model field (400 naming it)."""
    with server.client(headers=server.auth) as c:
        r = c.post("/plans", json={"map_id": "scene1", "population": 10, "iterations": 5, "seed": 0})
        plan = server.wait_plan(r.json()["id"], timeout=180)
        assert plan["status"] == "done", plan
        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim", "gps": "off"})
        assert r.status_code == 422 and "px4-sitl" in r.json()["detail"], r.text
        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim", "odometry": {"noise_m": 0.05}})
        assert r.status_code == 422 and "gps" in r.json()["detail"], r.text
        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim", "gps": "off",
                                     "odometry": {"dropouts": [{"start_s": 9, "end_s": 3}]}})
        assert r.status_code == 400 and "dropouts.0" in r.json()["detail"], r.text
        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim", "gps": "sometimes"})
        assert r.status_code == 422 and "gps" in r.text, r.text
        assert c.get("/flights", params={"plan_id": plan["id"]}).json()["flights"] == []
