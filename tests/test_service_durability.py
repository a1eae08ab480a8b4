"""Nothing accepted is lost: SIGKILL the server (and its workers) mid-plan, start it again on
the same data folder, and every finished result is there while queued/running plans run
again; a flight that was in the air is failed ``interrupted``. A worker process that dies
fails only the job it was running."""
from __future__ import annotations

import time

import psutil
import pytest

from service.store import Store
from service.testing import ServerProcess

SMALL = {"population": 16, "iterations": 10, "waypoints": 8}
LONG = {"map_id": "scene2", "population": 60, "iterations": 400, "waypoints": 20}  # ~10 s on 2 workers
ENV = {"CORRIDOR_MAX_BUDGET": str(50_000_000)}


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


def _busiest_worker(server_pid: int) -> psutil.Process:
    """The child process using the most CPU right now: a planning worker (not the Manager)."""
    kids = psutil.Process(server_pid).children(recursive=True)
    before = {p.pid: sum(p.cpu_times()[:2]) for p in kids}
    time.sleep(1.0)
    return max(kids, key=lambda p: sum(p.cpu_times()[:2]) - before.get(p.pid, 0))


def test_a_worker_that_dies_fails_only_its_job(tmp_path):
    with ServerProcess(tmp_path / "data", workers=2, env=ENV) as s, s.client(headers=s.auth) as c:
        # one long plan with one leg (start -> end) so exactly one worker is busy with it
        body = {"map_id": "scene1", "start": [2, 1.5, 1.5], "inspection_points": [], "end": [30, 1.5, 1.5],
                "population": 100, "iterations": 10000, "waypoints": 20}
        pid = c.post("/plans", json=body).json()["id"]
        s.wait_plan(pid, until=("running",), timeout=30)
        time.sleep(2.0)  # the grid lower bound (the other task) is done, the leg is still running
        _busiest_worker(s.proc.pid).kill()
        d = s.wait_plan(pid, timeout=30)
        assert d["status"] == "failed" and "worker process died" in d["error"], d
        assert "signal 9" in d["error"]
        # the pool replaced the worker: the next plans run as usual
        ids = [c.post("/plans", json={"map_id": m, **SMALL}).json()["id"] for m in ("scene1", "scene2")]
        for i in ids:
            assert s.wait_plan(i, timeout=60)["status"] == "done"
