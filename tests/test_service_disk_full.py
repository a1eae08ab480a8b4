"""Issue 18 items 3 and 4 against a real ``corridor serve`` whose data folder is a 20 MB tmpfs
this test mounts (root needed; skipped otherwise): the disk fills during a flight, then every
creating request meets the full disk, then space is freed through the API and from outside.

Before: ENOSPC in the flight thread, its ``failed`` update failed too and the row stayed
``running`` for good; every write was a 500; DELETE needed WAL space, so nothing could be
freed through the API; half-built ``maps/*.tmp.npz`` stayed behind. After the test the store
passes ``PRAGMA integrity_check`` and every accepted job is in a final state."""
from __future__ import annotations

import errno
import io
import json
import os
import sqlite3
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # mounts a file system, starts a server, flies the built-in vehicle

ENV = {"CORRIDOR_SCENES": "[]", "CORRIDOR_DISK_RESERVE_BYTES": str(2_000_000),
       "CORRIDOR_MIN_FREE_BYTES": str(1_000_000), "CORRIDOR_SIM_SPEEDUP": "4"}
BOX_MAP = {"name": "short", "resolution": 0.2, "bounds": [[0, 0, 0], [12, 4, 3]],
           "boxes": [{"min": [0, 0, 0], "max": [12, 4, 0.2]}, {"min": [5.5, 0, 0], "max": [6.5, 1.6, 3]}]}
MISSION = {"start": [1, 2, 1.2], "inspection_points": [], "end": [11, 2, 1.2],
           "population": 16, "iterations": 15, "waypoints": 6}
FINAL = ("done", "failed", "cancelled")


@pytest.fixture(scope="module")
def tmpfs(tmp_path_factory):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    d = tmp_path_factory.mktemp("small-disk")
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=20m", "tmpfs", str(d)], check=True)
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)


@pytest.fixture(scope="module")
def server(tmpfs, tmp_path_factory):
    # the server's log goes outside the small disk (a log that cannot be written hides nothing here)
    s = ServerProcess(tmpfs / "data", workers=1, env=ENV)
    s.log_path = tmp_path_factory.mktemp("disk-full-log") / "server.log"
    with s:
        yield s


def fill(folder: Path, leave: int = 0) -> Path:
    """Another program fills the disk: write until ENOSPC (1 MB, then 4 KB writes), then give
    back ``leave`` bytes."""
    filler = folder / f"filler-{time.time_ns()}"
    with open(filler, "wb", buffering=0) as fh:
        for size in (1 << 20, 4096):
            while True:
                try:
                    fh.write(b"\xff" * size)
                except OSError as exc:
                    assert exc.errno == errno.ENOSPC
                    break
    if leave:
        os.truncate(filler, max(filler.stat().st_size - leave, 0))
    return filler


def _problem_507(r) -> str:
    assert r.status_code == 507, (r.status_code, r.text)
    assert r.headers["content-type"] == "application/problem+json"
    assert "disk is full" in r.json()["detail"], r.text
    return r.json()["detail"]


def test_a_full_disk_during_a_flight_then_every_write_then_freeing_space(server, tmpfs):
    data = server.data_dir
    fillers: list[Path] = []
    with server.client(timeout=120) as c:
        m = c.post("/maps", json=BOX_MAP)
        assert m.status_code == 201, m.text
        map_id = m.json()["id"]
        plan = server.wait_plan(c.post("/plans", json={"map_id": map_id, **MISSION}).json()["id"])
        assert plan["status"] == "done", plan
        assert c.get("/health").json()["status"] == "ok"

        # item 3: the disk fills while the vehicle flies
        fid = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"}).json()["id"]
        server.wait_flight(fid, until=("running",))
        tlog = data / "flights" / fid / "flight.tlog"
        t0 = time.time()
        while not (tlog.is_file() and tlog.stat().st_size > 20_000) and time.time() - t0 < 60:
            time.sleep(0.1)
        fillers.append(fill(tmpfs))
        f = server.wait_flight(fid, timeout=240)
        assert f["status"] == "failed" and "disk" in f["error"] and "landed" in f["error"], f
        health = c.get("/health").json()
        assert health["status"] == "degraded" and "store full" in health["problem"], health
        print(f"flight on a filling disk: {f['status']}: {f['error']}\n/health: {health['problem']}")

        # item 4: every creating request on the full disk is 507 with what is full, and leaves nothing
        print("POST /maps on the full disk:", _problem_507(c.post("/maps", json={**BOX_MAP, "name": "more"})))
        _problem_507(c.post("/maps", files={"file": ("scan.xyz", b"1 2 3\n2 3 4\n" * 1000)}))
        _problem_507(c.post("/plans", json={"map_id": map_id, **MISSION}))
        _problem_507(c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"}))
        _problem_507(c.post("/replays", files={"tlog": ("f.tlog", b"\xfe" * 5000)}, data={"plan_id": plan["id"]}))
        assert not list((data / "maps").glob("*.tmp.npz")) and not list((data / "uploads").glob("*"))

        # DELETE still works on the full disk (the reserve gave SQLite its room) and frees space
        before = os.statvfs(tmpfs).f_bavail
        assert c.delete(f"/flights/{fid}").status_code == 204
        assert c.delete(f"/maps/{map_id}").status_code == 204
        assert c.get(f"/flights/{fid}").status_code == 404 and c.get(f"/maps/{map_id}").status_code == 404
        assert os.statvfs(tmpfs).f_bavail > before

        # the other program's files go: the reserve is made again and work is taken again
        for p in fillers:
            p.unlink()
        fillers.clear()
        assert c.get("/health").json()["status"] == "ok"
        assert (data / ".space-reserve").stat().st_size == 2_000_000
        m2 = c.post("/maps", json=BOX_MAP)
        assert m2.status_code == 201, m2.text

        # a map file that does not fit (2.5 MB free, the minimum is 1 MB): the 1 MB upload is taken,
        # its ~3 MB map file fails while the worker writes it: 507, the half-written file and the
        # upload removed, no row
        fillers.append(fill(tmpfs, leave=2_500_000))
        buf = io.BytesIO()
        np.save(buf, np.random.default_rng(0).uniform([0, 0, 0], [12, 4, 3], (40_000, 3)))
        r = c.post("/maps", files={"file": ("noisy.npy", buf.getvalue())}, data={"resolution": "0.03"})
        _problem_507(r)
        assert not list((data / "maps").glob("*.tmp.npz")) and not list((data / "uploads").glob("*"))
        assert [x["id"] for x in c.get("/maps").json()["maps"]] == [m2.json()["id"]]
        for p in fillers:
            p.unlink()
        fillers.clear()
        log = server.log()
    server.stop()
    assert "cannot rollback" not in log  # a failed COMMIT is reported as itself

    db = sqlite3.connect(data / "corridor.db")
    try:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        states = db.execute("SELECT 'plan', id, status FROM plans UNION ALL "
                            "SELECT 'flight', id, status FROM flights").fetchall()
    finally:
        db.close()
    assert states and all(st in FINAL for _, _, st in states), states
    print(json.dumps({"jobs": states}))
