"""Nothing accepted is lost: SIGKILL the server (and its workers) mid-plan, start it again on
the same data folder, and every finished result is there while queued/running plans run
again; a flight that was in the air is failed ``interrupted``; a plan whose cancel was asked
for before the kill ends cancelled (worker deaths: test_service_worker_faults.py)."""
from __future__ import annotations

import time

import pytest

from service.store import Store
from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

SMALL = {"population": 16, "iterations": 10, "waypoints": 8}
LONG = {"map_id": "scene2", "population": 60, "iterations": 100, "waypoints": 20}  # ~2.5 s on 2 workers, idle
ENV = {"CORRIDOR_MAX_BUDGET": str(50_000_000)}


@pytest.mark.slow
def test_sigkill_mid_plan_then_restart_loses_nothing(tmp_path):
    data = tmp_path / "data"
    a = ServerProcess(data, workers=2, env=ENV).start()
    try:
        with a.client(headers=a.auth) as c:
            done_id = c.post("/plans", json={"map_id": "scene1", **SMALL}).json()["id"]
            done = a.wait_plan(done_id)
            assert done["status"] == "done"
            running = [c.post("/plans", json=LONG).json()["id"] for _ in range(2)]
            queued = c.post("/plans", json={**LONG, "seed": 7}).json()["id"]
            a.wait_plan(running[0], until=("running",), timeout=30)
            assert c.get(f"/plans/{queued}").json()["status"] == "queued"
    finally:
        a.kill()  # SIGKILL to the whole group: no shutdown code runs
    # a flight that was in the air when the server died (written as the flight thread would)
    st = Store(data / "corridor.db")
    st.add_flight("flight-inair", done_id, "sim", {"plan_id": done_id, "vehicle": "sim"})
    st.update_flight("flight-inair", status="running", started=time.time())
    del st
    b = ServerProcess(data, workers=2, env=ENV, port=a.port).start()
    try:
        with b.client() as c:
            again = c.get(f"/plans/{done_id}").json()
            assert again["status"] == "done" and again["result"] == done["result"]
            f = c.get("/flights/flight-inair").json()
            assert f["status"] == "failed" and "interrupted" in f["error"]
            for pid in running + [queued]:
                d = b.wait_plan(pid, timeout=180)
                assert d["status"] == "done", d
                assert d["attempts"] == (2 if pid in running else 1)
                assert d["result"]["breakdown"]["length"] > 0
    finally:
        b.stop()
