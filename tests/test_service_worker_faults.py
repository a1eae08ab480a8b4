"""Issue 9 item 1 and the flaky worker test: the worker backend heals itself. A worker killed
between tasks used to break pebble's pool for good ("Unexpected error within the Pool" for
every later plan) and killing the Manager failed every plan, while ``/health`` said ok. Now a
new pool is started, the plan that was running is re-run, and ``/health`` says ``degraded``
while it cannot. The job reports the pids of the workers that ran its legs, so a test kills
exactly the right process (no "busiest process" guess)."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

SMALL = {"population": 16, "iterations": 10, "waypoints": 8}
ENV = {"CORRIDOR_MAX_BUDGET": str(50_000_000)}
ONE_LONG_LEG = {"map_id": "scene1", "start": [2, 1.5, 1.5], "inspection_points": [], "end": [30, 1.5, 1.5],
                "population": 100, "iterations": 10000, "waypoints": 20}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """One server for the three faults, one after another: each test first checks the server
    healed from the previous one."""
    with ServerProcess(tmp_path_factory.mktemp("faults"), workers=2, env=ENV) as s:
        yield s


def _children(s: ServerProcess) -> list[psutil.Process]:
    return psutil.Process(s.proc.pid).children(recursive=True)


def _forked(p: psutil.Process) -> bool:
    """Whether ``p`` is the workers' forkserver or a worker it forked (they share its command line)."""
    try:
        return "multiprocessing.forkserver" in " ".join(p.cmdline())
    except psutil.Error:
        return False


def _workers(s: ServerProcess) -> list[psutil.Process]:
    """The pool's workers: the processes the forkserver (the server's child) forked."""
    return [w for p in psutil.Process(s.proc.pid).children() if _forked(p) for w in p.children()]


def _manager(s: ServerProcess) -> psutil.Process:
    """The multiprocessing Manager (progress queue, stop flags): the one spawned child listening
    on a ``listener-*`` unix socket (the forkserver listens on one too)."""
    for p in _children(s):
        try:
            if not _forked(p) and any("listener-" in (c.laddr or "") for c in p.net_connections(kind="unix")):
                return p
        except psutil.Error:
            continue
    raise AssertionError("no Manager process found")


def _plans_run(s: ServerProcess, c, n: int = 1) -> None:
    ids = [c.post("/plans", json={"map_id": m, **SMALL}).json()["id"] for m in ("scene1", "scene2")[:n]]
    for i in ids:
        d = s.wait_plan(i, timeout=120)
        assert d["status"] == "done", d


def _health_ok(s: ServerProcess, c, timeout: float = 60) -> dict:
    t0 = time.time()
    while time.time() - t0 < timeout:
        h = c.get("/health").json()
        if h["status"] == "ok":
            return h
        time.sleep(0.3)
    raise AssertionError(f"/health still {h}")


def _maps_numba(p: psutil.Process) -> bool:
    """Whether the process has numba's LLVM library loaded (``import numba`` maps it)."""
    try:
        return any("llvmlite" in m.path for m in p.memory_maps())
    except psutil.Error:
        return False


def test_the_workers_import_the_planner_before_the_first_plan(server):
    """The pool's workers start with the server and import what its tasks need (the planner,
    numba) while it is idle (``service.workers.WARM_MODULES``), so the first plan does not wait
    for those imports. Runs first in this file: no task has reached the pool yet."""
    t0 = time.time()
    while sum(_maps_numba(p) for p in _workers(server)) < server.workers:
        assert time.time() - t0 < 120, [(p.pid, p.cmdline()[-2:]) for p in _children(server)]
        time.sleep(0.2)
    assert not _maps_numba(_manager(server))  # the Manager imports nothing of the planner


@pytest.mark.slow
def test_a_worker_that_dies_fails_only_its_job(server):
    s = server
    with s.client() as c:
        pid = c.post("/plans", json=ONE_LONG_LEG).json()["id"]
        t0 = time.time()
        while True:  # the plan says which worker runs its one leg
            d = c.get(f"/plans/{pid}").json()
            if d["workers"]:
                break
            assert time.time() - t0 < 60, d
            time.sleep(0.2)
        psutil.Process(d["workers"][0]).kill()
        d = s.wait_plan(pid, timeout=60)
        assert d["status"] == "failed" and "worker process died" in d["error"], d
        assert "signal 9" in d["error"]
        _plans_run(s, c)  # the pool replaced the worker: the next plans run as usual
        assert c.get("/health").json()["status"] == "ok"


@pytest.mark.slow
def test_an_idle_worker_killed_does_not_break_the_pool(server):
    s = server
    with s.client() as c:
        d = s.wait_plan(c.post("/plans", json={"map_id": "scene2", **SMALL}).json()["id"])
        assert d["status"] == "done" and d["workers"]
        psutil.Process(d["workers"][0]).kill()  # idle now: between tasks
        _plans_run(s, c)
        _health_ok(s, c)


def test_a_dead_manager_is_replaced_and_the_running_plan_re_run(server):
    s = server
    with s.client() as c:
        d = s.wait_plan(c.post("/plans", json={"map_id": "scene2", **SMALL}).json()["id"])
        manager = _manager(s)
        assert manager.pid not in d["workers"]
        long = {**ONE_LONG_LEG, "population": 40, "iterations": 400}  # still running when the manager dies, even unloaded
        pid = c.post("/plans", json=long).json()["id"]
        s.wait_plan(pid, until=("running",), timeout=60)
        manager.kill()
        d = s.wait_plan(pid, timeout=180)
        assert d["status"] == "done", d
        assert d["attempts"] == 2  # re-run on the new pool
        _plans_run(s, c)
        _health_ok(s, c)


#: a "server" of one LocalBackend whose worker is busy with a task that reports nothing
_BUSY_BACKEND = """
import os, time
from service.workers import LocalBackend
b = LocalBackend(1)
print(b.call(os.getpid), flush=True)
b.submit(time.sleep, 120)
time.sleep(120)
"""


def test_a_busy_worker_ends_when_the_server_alone_is_killed(tmp_path):
    """Only the server SIGKILLed (an OOM kill; not its process group, as ServerProcess.kill
    does): its worker, busy in a task that never asks the Manager, exits within seconds. A
    worker's parent is the forkserver, which waits for its workers before it exits: the worker
    watches the server itself (``die_with_parent(server)``)."""
    proc = subprocess.Popen([sys.executable, "-c", _BUSY_BACKEND], stdout=subprocess.PIPE, cwd=tmp_path,
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)})
    try:
        worker = psutil.Process(int(proc.stdout.readline()))
        time.sleep(1.0)  # the worker has the sleep
        proc.kill()
        proc.wait(10)
        t0 = time.time()
        while worker.is_running() and worker.status() != psutil.STATUS_ZOMBIE:
            assert time.time() - t0 < 10, "the worker outlived the server"
            time.sleep(0.2)
    finally:
        proc.kill()
