"""The REST service against a real ``corridor serve`` (uvicorn in a subprocess, 2 workers, its
own data folder): maps, plans, missions, cancellation, auth, and a 4xx for each bad input."""
from __future__ import annotations

import json

import httpx
import numpy as np
import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

SMALL = {"population": 16, "iterations": 10, "waypoints": 8}
BIG = {"map_id": "scene3", "population": 100, "iterations": 5000, "waypoints": 20}  # minutes of work


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = ServerProcess(tmp_path_factory.mktemp("serve"), workers=2,
                      env={"CORRIDOR_MAX_UPLOAD_BYTES": str(2_000_000), "CORRIDOR_MAX_VOXELS": str(3_000_000),
                           "CORRIDOR_MAX_BUDGET": str(50_000_000)})
    s.start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def c(server):
    with server.client(headers=server.auth) as client:
        yield client


@pytest.fixture(scope="module")
def done_plan(server, c):
    r = c.post("/plans", json={"map_id": "scene1", **SMALL, "seed": 3})
    assert r.status_code == 202
    d = server.wait_plan(r.json()["id"], timeout=120)
    assert d["status"] == "done", d
    return d


def tunnel_cloud(rng) -> np.ndarray:
    """Points on the walls of a 12 x 3 x 3 m box tunnel (what a LiDAR scan of it gives)."""
    pts = []
    for axis in range(3):
        lo, hi = np.array([0, 0, 0.0]), np.array([12, 3, 3.0])
        n = 6000
        p = rng.uniform(lo, hi, (n, 3))
        p[: n // 2, axis] = lo[axis]
        p[n // 2:, axis] = hi[axis]
        pts.append(p)
    return np.vstack(pts)


# -- maps ----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_scenes_are_there_from_the_start_with_their_points(c):
    maps = {m["id"]: m for m in c.get("/maps").json()["maps"]}
    assert {"scene1", "scene2", "scene3"} <= set(maps)
    s1 = maps["scene1"]
    assert s1["kind"] == "scene" and s1["occupied_cells"] > 1000
    assert len(s1["scene"]["inspection_points"]) >= 1 and len(s1["scene"]["start"]) == 3
    d = c.get("/maps/scene1", timeout=180).json()  # the octree: computed on a (niced) worker
    assert d["octree"]["leaf_nodes"] == d["occupied_cells"]  # one octree leaf per occupied voxel
    v = c.get("/maps/scene1/voxels", params={"max_points": 5000}).json()
    assert 0 < v["count"] <= 5000 and v["step"] >= 2 and v["total_occupied"] == d["occupied_cells"]
    lo, hi = np.array(d["bounds"])
    cen = np.array(v["centres"])
    assert np.all(cen >= lo - 1e-6) and np.all(cen <= hi + v["voxel_size"])


@pytest.mark.slow
def test_uploaded_ply_map_is_planned_on(server, c, tmp_path):
    from mapping.loaders import save_points

    ply = save_points(tmp_path / "tunnel.ply", tunnel_cloud(np.random.default_rng(0)))
    with open(ply, "rb") as fh:
        r = c.post("/maps", files={"file": ("tunnel.ply", fh, "application/octet-stream")},
                   data={"resolution": "0.1", "name": "tunnel"})
    assert r.status_code == 201, r.text
    m = r.json()
    assert m["kind"] == "points" and m["name"] == "tunnel" and m["occupied_cells"] > 500
    assert m["id"] in [x["id"] for x in c.get("/maps").json()["maps"]]
    r = c.post("/plans", json={"map_id": m["id"], "start": [1, 1.5, 1.5], "inspection_points": [[6, 1.0, 2.0]],
                               "end": [11, 1.5, 1.5], **SMALL})
    assert r.status_code == 202, r.text
    d = server.wait_plan(r.json()["id"])
    assert d["status"] == "done", d
    res = d["result"]
    assert res["breakdown"]["feasible"] and res["min_clearance"] >= 0.25
    assert np.allclose(res["waypoints"][0], [1, 1.5, 1.5]) and np.allclose(res["waypoints"][-1], [11, 1.5, 1.5])
    assert res["lower_bound"] is not None and res["breakdown"]["length"] >= 0.95 * res["lower_bound"]


def test_boxes_map_from_json(c):
    body = {"name": "pillar", "resolution": 0.2, "bounds": [[0, 0, 0], [10, 4, 3]],
            "boxes": [{"min": [4, 0, 0], "max": [5, 2.5, 3]}]}
    r = c.post("/maps", json=body)
    assert r.status_code == 201, r.text
    m = r.json()
    assert m["kind"] == "boxes" and m["shape"] == [50, 20, 15]
    assert m["occupied_cells"] == 5 * 13 * 15  # voxel centres inside the box


# -- plans ---------------------------------------------------------------------------------------
def test_plan_on_a_scene_end_to_end(server, c, done_plan):
    res = done_plan["result"]
    assert done_plan["progress"] == 1.0 and done_plan["error"] is None
    assert res["format"] == "corridor-path/1" and res["map"] == "scene1"
    assert len(res["fixed_index"]) == 7 and len(res["waypoints"]) == 7 + 6 * SMALL["waypoints"]
    assert res["cost"] > 0 and len(res["curve"]) == SMALL["iterations"]
    assert res["evaluations"] == 6 * SMALL["population"] * SMALL["iterations"]
    assert res["lower_bound"] > 60 and res["breakdown"]["length"] > 0.95 * res["lower_bound"]
    # the same request is the same plan, bit for bit (seeded legs, whatever worker ran them)
    r = c.post("/plans", json={"map_id": "scene1", **SMALL, "seed": 3})
    again = server.wait_plan(r.json()["id"])
    assert again["result"]["waypoints"] == res["waypoints"]


def test_mission_formats(c, done_plan):
    pid = done_plan["id"]
    items = c.get(f"/plans/{pid}/mission", params={"format": "mavlink", "cruise_speed_m_s": 2.0}).json()["items"]
    assert items[0]["command"] == 22  # NAV_TAKEOFF
    speed = [it for it in items if it["command"] == 178]
    assert speed and speed[0]["param2"] == 2.0
    nwp = sum(it["command"] == 16 for it in items)
    # every fixed point stays; where the path is straight its waypoints are dropped (flight.simplify)
    assert len(done_plan["result"]["fixed_index"]) <= nwp <= len(done_plan["result"]["waypoints"])
    r = c.get(f"/plans/{pid}/mission", params={"format": "plan"})
    assert r.status_code == 200 and r.json()["fileType"] == "Plan"
    assert len(r.json()["mission"]["items"]) == len(items)
    r = c.get(f"/plans/{pid}/mission", params={"format": "wpl"})
    assert r.status_code == 200 and r.text.startswith("QGC WPL 110")
    assert len(r.text.strip().splitlines()) == len(items) + 2  # header + home + items
    r = c.get(f"/plans/{pid}/mission", params={"cruise_speed_m_s": 99})
    assert r.status_code == 422 and "cruise_speed_m_s" in r.text


def test_events_stream_ends_with_the_final_status(server, c):
    pid = c.post("/plans", json={"map_id": "scene2", **SMALL}).json()["id"]
    events = []
    with httpx.stream("GET", f"{server.base}/plans/{pid}/events", timeout=60, headers=server.auth) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if line.startswith("data:"):
                events.append(json.loads(line[5:]))
    assert events[-1]["status"] == "done" and events[-1]["progress"] == 1.0
    assert all(0 <= e["progress"] <= 1 for e in events)


@pytest.mark.slow
def test_cancel_running_and_queued_plans(server, c):
    ids = [c.post("/plans", json=BIG).json()["id"] for _ in range(3)]  # 2 drivers busy, 1 queued
    server.wait_plan(ids[0], until=("running",), timeout=30)
    r = c.delete(f"/plans/{ids[2]}")
    assert r.status_code == 200
    assert c.get(f"/plans/{ids[2]}").json()["status"] == "cancelled"  # a queued plan: at once
    for pid in ids[:2]:
        assert c.delete(f"/plans/{pid}").status_code == 200
    for pid in ids[:2]:
        d = server.wait_plan(pid, timeout=30)
        # stopped where it was: its progress (iterations run / 5000) is a small share, not the end
        assert d["status"] == "cancelled" and d["progress"] < 0.5, d
    assert c.delete(f"/plans/{ids[0]}").status_code == 409  # already cancelled
    # the workers are free again: a new plan runs to the end
    d = server.wait_plan(c.post("/plans", json={"map_id": "scene1", **SMALL}).json()["id"])
    assert d["status"] == "done"


def test_time_limit_fails_the_plan_with_the_reason(server, c):
    r = c.post("/plans", json={**BIG, "time_limit_s": 1.5})
    d = server.wait_plan(r.json()["id"], timeout=30)
    assert d["status"] == "failed" and "time limit" in d["error"]


def test_api_answers_while_every_worker_is_busy(server, c):
    ids = [c.post("/plans", json=BIG).json()["id"] for _ in range(2)]
    for pid in ids:
        server.wait_plan(pid, until=("running",), timeout=30)
    # every read is answered while both workers are still on their minutes-long plans: the API
    # does not wait for a worker (its latency under load is a figure of benchmarks/bench_service_load.py)
    for _ in range(20):
        assert c.get(f"/plans/{ids[0]}").status_code == 200
    h = c.get("/health").json()
    assert h["running_plans"] == 2 and h["workers"] == 2
    assert [c.get(f"/plans/{pid}").json()["status"] for pid in ids] == ["running", "running"]
    for pid in ids:
        c.delete(f"/plans/{pid}")


def test_health(c):
    h = c.get("/health").json()
    assert h["status"] == "ok" and h["backend"] == "local" and h["workers"] == 2
    assert h["queue_depth"] >= 0


def test_vehicles_lists_the_sim_and_px4_only_when_configured(c, server):
    """The built-in vehicle is always there; ``px4-sitl`` only when the server's own setting
    (CORRIDOR_PX4_SITL) names a PX4 build, as CI's does."""
    v = c.get("/vehicles").json()["vehicles"]
    expected = ["sim", "px4-sitl"] if server.env.get("CORRIDOR_PX4_SITL") else ["sim"]
    assert [x["name"] for x in v] == expected and v[0]["kind"] == "sim"


# -- security --------------------------------------------------------------------------------------
def test_state_changes_need_the_token(server, done_plan):
    with server.anon_client() as anon:
        assert anon.post("/plans", json={"map_id": "scene1"}).status_code == 401
        r = anon.post("/plans", json={"map_id": "scene1"}, headers={"Authorization": "Bearer nope"})
        assert r.status_code == 401 and "token" in r.json()["detail"]
        assert anon.delete(f"/plans/{done_plan['id']}").status_code == 401
        assert anon.post("/flights", json={"plan_id": done_plan["id"], "vehicle": "sim"}).status_code == 401
        assert anon.post("/maps", json={"bounds": [[0, 0, 0], [1, 1, 1]], "boxes": []}).status_code == 401
        # reads need the token too (issue 9 item 13; CORRIDOR_PUBLIC_READS opens them)
        assert anon.get("/maps").status_code == 401 and anon.get(f"/plans/{done_plan['id']}").status_code == 401
        assert anon.get("/health").status_code == 200


# -- bad input: a 4xx saying what and where -----------------------------------------------------------
BAD_PLANS = [
    (422, {"map_id": "scene1", "population": 1}, "population"),
    (422, {"map_id": "scene1", "population": 7}, "at least 8"),  # gspsode's own minimum, at the API
    (422, {"map_id": "scene1", "algorithm": "simulated-annealing"}, "algorithm"),
    (422, {"map_id": "scene1", "start": [1, 2]}, "start"),
    (422, {"map_id": "scene1", "start": [1, 2, "x"]}, "start"),
    (422, {"map_id": "scene1", "colour": "red"}, "colour"),
    (422, {"population": 10}, "map_id"),
    (404, {"map_id": "no-such-map"}, "no-such-map"),
    (400, {"map_id": "scene1", "start": [500, 1.5, 1.5]}, "outside"),
    (400, {"map_id": "scene1", "start": [10.05, 2.8, 1.5]}, "start"),  # in a tray support
    (400, {"map_id": "scene1", "inspection_points": [[18, 1.5, 3.45]]}, "inspection point 1"),  # against the ceiling
    (400, {"map_id": "scene1", "population": 2000, "iterations": 10000, "waypoints": 100}, "limit"),
    (400, {"map_id": "scene1", "weights": {"b9": 1}}, "b9"),
    (400, {"map_id": "scene1", "weights": {"b1": -1}}, "b1"),
]


@pytest.mark.parametrize("code,body,word", BAD_PLANS, ids=[f"{c}-{w}" for c, _, w in BAD_PLANS])
def test_bad_plan_requests(c, code, body, word):
    r = c.post("/plans", json=body)
    assert r.status_code == code, r.text
    assert word in json.dumps(r.json()["detail"])


def test_non_finite_numbers_are_refused(c):
    r = c.post("/plans", content='{"map_id": "scene1", "start": [NaN, 1, 1]}', headers={"Content-Type": "application/json"})
    assert r.status_code == 422
    r = c.post("/plans", content='{"map_id": "scene1", "safety_distance": 1e400}',  # inf after parsing
               headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and "safety_distance" in r.text


@pytest.mark.slow
def test_non_scene_map_needs_start_and_end(c):
    m = c.post("/maps", json={"bounds": [[0, 0, 0], [5, 5, 5]], "boxes": [{"min": [2, 2, 0], "max": [3, 3, 5]}],
                              "resolution": 0.5}).json()
    r = c.post("/plans", json={"map_id": m["id"]})
    assert r.status_code == 400 and "start" in r.json()["detail"]


def test_bad_uploads(c, tmp_path):
    r = c.post("/maps", files={"file": ("scan.ply", b"ply\nformat ascii 1.0\ngarbage", "application/octet-stream")})
    assert r.status_code == 400 and "scan.ply" in r.json()["detail"]
    r = c.post("/maps", files={"file": ("scan.docx", b"abc", "application/octet-stream")})
    assert r.status_code == 400 and "format" in r.json()["detail"]
    r = c.post("/maps", files={"file": ("big.xyz", b"1 2 3\n" * 400_000, "text/plain")})
    assert r.status_code == 413 and "bytes" in r.json()["detail"]
    np.save(tmp_path / "wide.npy", np.array([[0, 0, 0], [200, 200, 10.0]]))
    r = c.post("/maps", files={"file": ("wide.npy", (tmp_path / "wide.npy").read_bytes())}, data={"resolution": "0.05"})
    assert r.status_code == 413 and "voxels" in r.json()["detail"]
    r = c.post("/maps", files={"file": ("a.xyz", b"1 2 3\n")}, data={"resolution": "-1"})
    assert r.status_code == 422 and "resolution" in json.dumps(r.json()["detail"])
    r = c.post("/maps", content=b"hello", headers={"Content-Type": "text/plain"})
    assert r.status_code == 415
    r = c.post("/maps", json={"bounds": [[0, 0, 0], [1, 1, 1]], "boxes": [{"min": [0, 0, 0], "max": [1, 1]}]})
    assert r.status_code == 422 and "boxes" in json.dumps(r.json()["detail"])
    r = c.post("/maps", json={"bounds": [[0, 0, 0], [0, 1, 1]], "boxes": [{"min": [0, 0, 0], "max": [1, 1, 1]}]})
    assert r.status_code == 400 and "bounds" in r.json()["detail"]
    r = c.post("/maps", json={"bounds": [[0, 0, 0], [1, 1, 1]], "boxes": []})
    assert r.status_code == 422 and "boxes" in json.dumps(r.json()["detail"])


def test_bad_ids_and_states(c, done_plan):
    assert c.get("/plans/plan-nope").status_code == 404
    assert c.get("/maps/nope").status_code == 404
    assert c.get("/flights/nope").status_code == 404
    assert c.get("/plans/plan-nope/mission").status_code == 404
    assert c.delete(f"/plans/{done_plan['id']}").status_code == 409
    r = c.post("/flights", json={"plan_id": done_plan["id"], "vehicle": "px4-on-the-roof"})
    assert r.status_code == 404 and "not configured" in r.json()["detail"]
    r = c.post("/flights", json={"plan_id": "plan-nope", "vehicle": "sim"})
    assert r.status_code == 404
    r = c.post("/flights", json={"plan_id": done_plan["id"], "vehicle": "sim", "profile": {"hold_s": -1}})
    assert r.status_code in (400, 422) and "hold_s" in json.dumps(r.json()["detail"])
    pid = c.post("/plans", json={"map_id": "scene3", "population": 50, "iterations": 500}).json()["id"]
    r = c.get(f"/plans/{pid}/mission")
    assert r.status_code == 409 and "not done" in r.json()["detail"]
    r = c.post("/flights", json={"plan_id": pid, "vehicle": "sim"})
    assert r.status_code == 409
    c.delete(f"/plans/{pid}")
