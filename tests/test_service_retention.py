"""Issue 9 item 15: what the service keeps can be deleted (maps, plans, flights and replays by
``DELETE``; tests of flights and replays are in test_service_replays.py) and expires by age
(``CORRIDOR_RETENTION_DAYS``): finished jobs older than that are purged, running ones never;
nothing in use is pulled from under a job (409). Also: the octree statistics of a map are
computed on the workers, not in the API process (item 14)."""
from __future__ import annotations

import time

import psutil
import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

SMALL = {"population": 16, "iterations": 6, "waypoints": 6}
BOXES = {"name": "pillar", "resolution": 0.25, "bounds": [[0, 0, 0], [10, 4, 3]],
         "boxes": [{"min": [4, 0, 0], "max": [5, 2.5, 3]}]}
#: one long leg of a long corridor: minutes of work (a population of 100 for 10 000 iterations takes ~13 s; this is ten times that), still
#: running when the test ends (it is cancelled then)
LONG = {"map_id": "scene1", "start": [2, 1.5, 1.5], "inspection_points": [], "end": [30, 1.5, 1.5],
        "population": 1000, "iterations": 10_000, "waypoints": 20}
MISSION = {"start": [1, 2, 1.5], "inspection_points": [], "end": [9, 2, 1.5]}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """One server with the default settings for the tests that need nothing else (each leaves
    no job running: what it started it waits for or cancels and waits for)."""
    with ServerProcess(tmp_path_factory.mktemp("retention") / "data", workers=1) as s:
        yield s


@pytest.mark.slow
def test_delete_maps_and_plans(server):
    with server.client() as c:
        m = c.post("/maps", json=BOXES).json()
        f = server.data_dir / "maps" / f"{m['id']}.npz"
        assert f.is_file()
        plan = server.wait_plan(c.post("/plans", json={"map_id": m["id"], **MISSION, **SMALL}).json()["id"])
        assert plan["status"] == "done"
        long = c.post("/plans", json={"map_id": m["id"], **MISSION, "population": 40, "iterations": 5000}).json()["id"]
        server.wait_plan(long, until=("running",))
        r = c.delete(f"/maps/{m['id']}")
        assert r.status_code == 409 and "running" in r.json()["detail"]  # in use
        assert c.delete(f"/plans/{long}", params={"purge": True}).status_code == 409  # cancel it first
        c.delete(f"/plans/{long}")
        assert server.wait_plan(long)["status"] == "cancelled"
        assert c.delete(f"/maps/{m['id']}").status_code == 204
        assert not f.exists() and c.get(f"/maps/{m['id']}").status_code == 404
        assert c.delete("/maps/scene1").status_code == 409  # the scenes are configuration
        # the finished plan outlives its map (its result is self-contained) and can be deleted
        assert c.get(f"/plans/{plan['id']}").json()["status"] == "done"
        assert c.delete(f"/plans/{plan['id']}", params={"purge": True}).status_code == 204
        assert c.get(f"/plans/{plan['id']}").status_code == 404


@pytest.mark.slow
def test_retention_purges_old_finished_jobs_only(tmp_path):
    env = {"CORRIDOR_RETENTION_DAYS": str(5 / 86400),  # 5 s after a job *finished*
           "CORRIDOR_RETENTION_CHECK_S": "0.5", "CORRIDOR_MAX_BUDGET": str(500_000_000)}
    with ServerProcess(tmp_path / "data", workers=1, env=env) as s, s.client() as c:
        done = s.wait_plan(c.post("/plans", json={"map_id": "scene2", **SMALL}).json()["id"])["id"]
        running = c.post("/plans", json=LONG).json()["id"]
        s.wait_plan(running, until=("running",))
        t0 = time.time()
        while c.get(f"/plans/{done}").status_code != 404:
            assert time.time() - t0 < 60, "the finished plan was not purged"
            time.sleep(0.1)
        time.sleep(1.5)  # a few more retention checks
        r = c.get(f"/plans/{running}")
        assert r.status_code == 200 and r.json()["status"] == "running", r.text  # never a running one
        c.delete(f"/plans/{running}")


#: a box map of 1.5 M cells, 192 000 of them occupied: a few seconds of octree work (open3d)
SHELVES = {"name": "shelves", "resolution": 0.05, "bounds": [[0, 0, 0], [12, 4, 4]],
           "boxes": [{"min": [x, 0, 0], "max": [x + 1, 3, 4]} for x in (3, 8)]}


@pytest.mark.slow
def test_octree_statistics_are_computed_on_the_workers(server):
    """An uploaded map's octree statistics (GET /maps/{id}) are computed on a worker, not in
    the API process. (The scenes' are computed once per scene version and kept beside the
    scene cache, so a server with a fresh data folder does not compute them again.)"""
    with server.client() as c:
        r = c.post("/maps", json=SHELVES, timeout=300)
        assert r.status_code == 201, r.text
        m = r.json()
        api = psutil.Process(server.proc.pid)
        before = sum(api.cpu_times()[:2])
        kids = {p.pid: sum(p.cpu_times()[:2]) for p in api.children(recursive=True)}
        d = c.get(f"/maps/{m['id']}", timeout=300).json()
        assert d["octree"]["leaf_nodes"] == d["occupied_cells"] > 150_000
        api_cpu = sum(api.cpu_times()[:2]) - before
        workers_cpu = sum(sum(p.cpu_times()[:2]) - kids.get(p.pid, 0) for p in api.children(recursive=True))
        assert workers_cpu > 2 * api_cpu, (api_cpu, workers_cpu)
        assert c.get("/maps/scene1").json()["octree"]["leaf_nodes"] > 0  # the scenes' too
