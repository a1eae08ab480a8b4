"""Issue 18 (a second hostile run) against one real ``corridor serve``, plus issue 9's upload
items (moved here from test_service_uploads.py so they share this server): hostile files (a
PLY header over 64 KB, a PCD whose header lies about its compressed payload, garbage ASCII
data, a denormal resolution), event-stream floods, a big replay on the workers, a running
flight's tlog and series, a plan purged after its flight, and the minor items (duplicate
Authorization headers, one error shape, documented responses, no server paths).

The full-disk items are in test_service_disk_full.py (their own server on a small tmpfs)."""
from __future__ import annotations

import io
import json
import socket
import struct
import threading
import time

import httpx
import numpy as np
import psutil
import pytest

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # starts a server and flies the built-in vehicle

SECRET_BUILD = "/opt/hidden-build-dir/px4_sitl_default"  # never started here: only its name must not leak
ENV = {"CORRIDOR_MAX_UPLOAD_BYTES": str(16_000_000), "CORRIDOR_MAX_STREAMS_PER_CLIENT": "3",
       "CORRIDOR_STREAM_IDLE_S": "6", "CORRIDOR_BODY_TIMEOUT_S": "2", "CORRIDOR_SIM_SPEEDUP": "10", "CORRIDOR_LIMIT_CONCURRENCY": "12",
       "CORRIDOR_PX4_SITL": SECRET_BUILD}
BOX_MAP = {"name": "short", "resolution": 0.2, "bounds": [[0, 0, 0], [12, 4, 3]],
           "boxes": [{"min": [0, 0, 0], "max": [12, 4, 0.2]}, {"min": [5.5, 0, 0], "max": [6.5, 1.6, 3]}]}
MISSION = {"start": [1, 2, 1.2], "inspection_points": [], "end": [11, 2, 1.2],
           "population": 16, "iterations": 15, "waypoints": 6}
LONG = {"map_id": "scene2", "population": 60, "iterations": 5000, "waypoints": 20}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("hostile"), workers=1, env=ENV) as s:
        yield s


@pytest.fixture(scope="module")
def c(server):
    with server.client(timeout=120) as client:
        yield client


@pytest.fixture(scope="module")
def flown(server, c):
    """A done plan on a box map and one done flight of it (F1)."""
    m = c.post("/maps", json=BOX_MAP)
    assert m.status_code == 201, m.text
    plan = server.wait_plan(c.post("/plans", json={"map_id": m.json()["id"], **MISSION}).json()["id"])
    assert plan["status"] == "done", plan
    f1 = server.wait_flight(c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"}).json()["id"])
    assert f1["status"] == "done", f1
    return {"plan": plan, "f1": f1}


def _no_orphan_map_files(server, c) -> None:
    files = {p.stem for p in (server.data_dir / "maps").glob("*.npz")}
    rows = {m["id"] for m in c.get("/maps").json()["maps"]}
    assert files <= rows, files - rows  # no map file without its row, no half-written .tmp.npz


# -- hostile files (items 1, 2, 6, 7; issue 9's 4, 8, 16) ------------------------------------------
def _ply_binary(n_header: int, n_body: int, comments: int = 0) -> bytes:
    notes = "".join(f"comment scanner note {i:04d}: {'x' * 60}\n" for i in range(comments))
    head = (f"ply\nformat binary_little_endian 1.0\n{notes}element vertex {n_header}\nproperty float x\n"
            "property float y\nproperty float z\nend_header\n").encode()
    pts = np.random.default_rng(0).uniform(0, 5, (n_body, 3)).astype("<f4")
    return head + pts.tobytes()


def test_truncated_ply_is_refused(c):
    r = c.post("/maps", files={"file": ("cut.ply", _ply_binary(5000, 2500))}, data={"resolution": "0.25"})
    assert r.status_code == 400 and "truncated" in r.json()["detail"] and "5000" in r.json()["detail"], r.text
    ascii_cut = b"ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\nproperty float y\nproperty float z\n" \
                b"end_header\n" + b"1 2 3\n" * 50
    r = c.post("/maps", files={"file": ("cut2.ply", ascii_cut)}, data={"resolution": "0.25"})
    assert r.status_code == 400 and "truncated" in r.json()["detail"], r.text
    r = c.post("/maps", files={"file": ("whole.ply", _ply_binary(5000, 5000))}, data={"resolution": "0.25"})
    assert r.status_code == 201, r.text


def test_truncated_ply_with_a_header_over_64_kb_is_refused(server, c):
    """Item 1: 1,000 comment lines put end_header past 64 KB; the size check read only that much
    and let a map with half its cells through."""
    cut = _ply_binary(2000, 1000, comments=1000)
    assert cut.index(b"end_header") > 65536
    r = c.post("/maps", files={"file": ("long-header.ply", cut)}, data={"resolution": "0.25"})
    assert r.status_code == 400 and "truncated" in r.json()["detail"] and "2000" in r.json()["detail"], r.text
    whole = c.post("/maps", files={"file": ("long-header.ply", _ply_binary(2000, 2000, comments=1000))},
                   data={"resolution": "0.25"})
    assert whole.status_code == 201, whole.text
    _no_orphan_map_files(server, c)


def _pcd_header(points: int, data: str) -> bytes:
    return (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
            f"COUNT 1 1 1\nWIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n").encode()


def test_pcd_whose_header_lies_about_its_payload_is_400_not_a_worker_crash(c, tmp_path):
    """Item 2: binary_compressed declaring 20 M points with a 12-byte payload killed the worker
    inside open3d (SIGSEGV, 503 every time). Now refused before open3d reads it."""
    liar = _pcd_header(20_000_000, "binary_compressed") + struct.pack("<II", 12, 240_000_000) + b"\x00" * 12
    assert len(liar) < 300
    for name, body in (("liar.pcd", liar),
                       ("liar2.pcd", _pcd_header(20_000_000, "binary_compressed") + struct.pack("<II", 12, 12) + b"\0" * 12),
                       ("short.pcd", _pcd_header(1000, "binary") + b"\0" * 120),
                       ("bad-ascii.pcd", _pcd_header(2, "ascii") + b"1 2 3\n1 x 3\n")):
        r = c.post("/maps", files={"file": (name, body)}, data={"resolution": "0.25"})
        assert r.status_code == 400, (name, r.status_code, r.text)
        assert r.headers["content-type"] == "application/problem+json"
    assert "line 13" in r.json()["detail"], r.text  # the ascii one names its bad line
    detail = c.post("/maps", files={"file": ("liar.pcd", liar)}).json()["detail"]
    assert "20,000,000 points" in detail and "12 bytes" in detail, detail
    import open3d as o3d  # a real binary_compressed file (open3d's writer) still loads

    pts = np.random.default_rng(1).uniform(0, 4, (3000, 3))
    path = tmp_path / "good.pcd"
    o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)), compressed=True)
    assert b"binary_compressed" in path.read_bytes()[:400]
    r = c.post("/maps", files={"file": ("good.pcd", path.read_bytes())}, data={"resolution": "0.25"})
    assert r.status_code == 201, r.text
    assert c.get("/health").json()["status"] == "ok"


def test_ascii_ply_with_garbage_data_lines_names_the_line(c):
    """Item 7: open3d read 'a b c' as 0 0 0 (201, one voxel at the origin)."""
    head = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    r = c.post("/maps", files={"file": ("junk.ply", head + b"1 2 3\na b c\n4 5 6\n")}, data={"resolution": "0.25"})
    assert r.status_code == 400 and "line 9" in r.json()["detail"] and "'a'" in r.json()["detail"], r.text
    r = c.post("/maps", files={"file": ("fine.ply", head + b"1 2 3\n2 2 2\n4 5 6\n")}, data={"resolution": "0.25"})
    assert r.status_code == 201, r.text


def test_resolution_outside_1_mm_to_1_m_is_422_with_the_range_and_leaves_no_file(server, c):
    """Item 6: 5e-324 passed gt=0, then 500 with a .npz left behind without a row."""
    for res in ("5e-324", "0.0009", "1.5"):
        r = c.post("/maps", files={"file": ("a.xyz", b"1 2 3\n2 3 4\n")}, data={"resolution": res})
        assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "resolution"], r.text
        assert "0.001" in r.json()["detail"] and "1 m" in r.json()["detail"], r.text
        r = c.post("/maps", content=json.dumps({**BOX_MAP, "resolution": float(res)}),
                   headers={"Content-Type": "application/json"})
        assert r.status_code == 422 and "between" in r.json()["detail"], r.text
    spec = c.get("/openapi.json").json()
    assert spec["components"]["schemas"]["BoxesMapRequest"]["properties"]["resolution"]["minimum"] == 0.001
    _no_orphan_map_files(server, c)


def test_xyz_bad_line_is_named_past_the_first_chunk(c):
    from mapping.loaders import XYZ_CHUNK_LINES

    n = XYZ_CHUNK_LINES + 1000
    lines = [f"{i % 50 * 0.1:.1f} {i % 7 * 0.3:.1f} {i % 11 * 0.2:.1f}" for i in range(n)]
    bad = XYZ_CHUNK_LINES + 500
    lines[bad - 1] = "1.0 oops 2.0"
    r = c.post("/maps", files={"file": ("scan.xyz", "\n".join(lines).encode())}, data={"resolution": "0.25"})
    assert r.status_code == 400 and f"line {bad}" in r.json()["detail"], r.text
    lines[bad - 1] = "1.0 2.0 2.0 255 0 0"  # extra columns (colour) are fine
    r = c.post("/maps", files={"file": ("scan.xyz", "\n".join(lines).encode())}, data={"resolution": "0.25"})
    assert r.status_code == 201, r.text


def test_complex_npy_and_unsafe_names_are_refused(c):
    buf = io.BytesIO()
    np.save(buf, np.ones((10, 3), complex))
    r = c.post("/maps", files={"file": ("c.npy", buf.getvalue())})
    assert r.status_code == 400 and "numbers" in r.json()["detail"], r.text
    for name in ("bad\x01name.xyz", ".hidden.xyz", "a" * 200 + ".xyz"):
        r = c.post("/maps", files={"file": (name, b"1 2 3\n")})
        assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "file"], (name, r.text)
    r = c.post("/maps", files={"file": ("ok.xyz", b"1 2 3\n")}, data={"name": "../../etc"})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "name"]


# -- event streams (item 8) ------------------------------------------------------------------------
def _first_event(lines) -> str:
    """The first event's name from a stream's line iterator (kept open by the caller: a line
    iterator dropped mid-stream closes the response)."""
    for line in lines:
        if line.startswith("event:"):
            return line.split(":", 1)[1].strip()
    return ""


def test_event_streams_are_capped_per_client_and_idle_ones_end(server, c):
    """Item 8: 205 streams from one client took every connection (503 for everyone). Now 3 per
    client here (CORRIDOR_MAX_STREAMS_PER_CLIENT), the 4th is 429 while the API answers, and a
    stream with nothing new for CORRIDOR_STREAM_IDLE_S (6 s) ends with an ``idle`` event. The
    hostile run found streams cut after CORRIDOR_BODY_TIMEOUT_S (the guard timed out a GET's
    body that never comes): held past it here."""
    running = c.post("/plans", json=LONG).json()["id"]
    server.wait_plan(running, until=("running",), timeout=120)
    # one worker: these wait. LONG alone takes ~10 s on an idle machine, about what the test
    # needs the last one queued for: it waits behind two
    ahead = c.post("/plans", json={**LONG, "seed": 3}).json()["id"]
    queued = c.post("/plans", json={**LONG, "seed": 2}).json()["id"]
    clients = [server.client(timeout=30) for _ in range(3)]
    streams, held = [], []
    try:
        for k in clients:
            cm = k.stream("GET", f"/plans/{running}/events")
            resp = cm.__enter__()
            streams.append(cm)
            lines = resp.iter_lines()
            held.append(lines)
            assert resp.status_code == 200 and _first_event(lines) == "status"
        time.sleep(2.5)  # past CORRIDOR_BODY_TIMEOUT_S: a stream has no body to wait for, it stays open
        r = c.get(f"/plans/{running}/events")
        assert r.status_code == 429 and r.headers["content-type"] == "application/problem+json", r.text
        assert "3 event streams" in r.json()["detail"] and r.headers["retry-after"]
        for path in ("/health", "/maps", f"/plans/{running}"):
            assert c.get(path).status_code == 200, path
        streams.pop().__exit__(None, None, None)  # one closed: room for one again
        t0 = time.time()
        for _ in range(50):  # the server notices the close within a poll (0.25 s)
            r = c.get(f"/plans/{queued}/events", timeout=30)  # a queued plan: one event, then idle
            if r.status_code != 429:
                break
            time.sleep(0.2)
        assert r.status_code == 200, r.text
        events = [ln.split(":", 1)[1].strip() for ln in r.text.splitlines() if ln.startswith("event:")]
        assert events == ["status", "idle"], r.text
        assert time.time() - t0 >= 6.0
    finally:
        for cm in streams:
            cm.__exit__(None, None, None)
        for k in clients:
            k.close()
        for pid in (queued, ahead, running):  # the waiting ones first: none starts when the worker frees
            c.delete(f"/plans/{pid}")
    for pid in (queued, ahead, running):
        server.wait_plan(pid, timeout=60)


# -- replays on the workers (item 10) --------------------------------------------------------------
def test_a_big_replay_runs_on_a_worker_while_the_api_answers(server, c, flown):
    """Item 10: a 50 MB tlog was parsed in the API process (125 s, /health up to 1.65 s). Now on
    the worker pool: the API process spends a small part of the replay's time on CPU, and
    /health answers all along. (A megabyte of zeros is refused at once: no MAVLink frame.)"""
    plan, f1 = flown["plan"], flown["f1"]
    tlog = c.get(f"/flights/{f1['id']}/tlog").content
    big = tlog * max(2, 2_000_000 // len(tlog))  # ~2 MB: the same flight over and over
    api = psutil.Process(server.proc.pid)
    latencies: list[float] = []
    done = threading.Event()

    def poll():
        with server.client(timeout=30) as h:
            while not done.is_set():
                t = time.perf_counter()
                assert h.get("/health").status_code == 200
                latencies.append(time.perf_counter() - t)
                time.sleep(0.05)

    th = threading.Thread(target=poll)
    cpu0, t0 = sum(api.cpu_times()[:2]), time.time()
    th.start()
    try:
        r = c.post("/replays", files={"tlog": ("big.tlog", big)}, data={"plan_id": plan["id"]}, timeout=400)
    finally:
        done.set()
        th.join()
    wall, cpu = time.time() - t0, sum(api.cpu_times()[:2]) - cpu0
    assert r.status_code in (201, 400), r.text
    assert str(server.data_dir) not in r.text
    p99 = float(np.percentile(latencies, 99)) if latencies else float("nan")
    print(f"replay of {len(big) / 1e6:.1f} MB: {wall:.1f} s, API process CPU {cpu:.1f} s, "
          f"/health n={len(latencies)} p99 {p99 * 1000:.0f} ms max {max(latencies) * 1000:.0f} ms")
    assert wall > 2.0 and cpu < 0.5 * wall, (wall, cpu)
    assert len(latencies) >= 10
    r = c.post("/replays", files={"tlog": ("zeros.tlog", b"\0" * 1_000_000)}, data={"plan_id": plan["id"]})
    assert r.status_code == 400 and "MAVLink" in r.json()["detail"], r.text


# -- a running flight: tlog snapshots, live series (items 11, 12) ----------------------------------
def test_a_running_flights_tlog_is_a_consistent_snapshot_and_its_series_names_no_path(server, c, flown):
    """Item 11: the tlog grew after Content-Length was sent (2 of 22 bodies cut off). Item 12:
    the live series' note named the server's data folder."""
    fid = c.post("/flights", json={"plan_id": flown["plan"]["id"], "vehicle": "sim"}).json()["id"]
    flown["f2"] = fid
    server.wait_flight(fid, until=("running",), timeout=120)
    bodies, notes = [], []
    while c.get(f"/flights/{fid}").json()["status"] == "running":
        r = c.get(f"/flights/{fid}/tlog")
        if r.status_code == 200:
            assert len(r.content) == int(r.headers["content-length"])
            bodies.append(r.content)
        s = c.get(f"/flights/{fid}/series", params={"max_points": 50})
        assert s.status_code == 200, s.text
        notes.append(s.json()["note"])
        assert str(server.data_dir) not in s.text and "/flights/" not in s.json()["note"], s.text
        time.sleep(0.5)  # a page polling: the live series is read in the API process, beside the flight's relay
    final = server.wait_flight(fid)
    assert final["status"] == "done", (final["error"], final["progress"])
    assert str(server.data_dir) not in json.dumps(final) and "/flights/" not in json.dumps(final["report"]["files"])
    assert final["report"]["files"]["tlog"] == "flight.tlog"  # the flight's files by their names
    whole = c.get(f"/flights/{fid}/tlog").content
    assert len(bodies) >= 3, len(bodies)
    assert all(whole.startswith(b) for b in bodies)  # each snapshot is the log as it was
    assert len({len(b) for b in bodies}) > 1  # and it grew between them
    # the loop's last series read can come after the flight ended (status read "running", then
    # the flight finished): the server then computed the done series and kept it. The tests below
    # need F2 as a done flight whose series was never computed, as the page leaves one unopened.
    (server.data_dir / "flights" / fid / "series.json").unlink(missing_ok=True)


# -- series of a done flight (items 9, 12, 5) ------------------------------------------------------
def test_series_is_computed_once_per_flight_and_decimated_on_read(server, c, flown):
    """Item 9: every max_points wrote its own ~120 KB series-N.json and cost 0.9 s of API CPU."""
    fid = flown["f1"]["id"]
    folder = server.data_dir / "flights" / fid
    full = c.get(f"/flights/{fid}/series", params={"max_points": 100_000}).json()
    assert full["complete"] and len(full["t"]) > 50, full["note"]
    api = psutil.Process(server.proc.pid)
    cpu0 = sum(api.cpu_times()[:2])
    for n in range(10, 40):
        s = c.get(f"/flights/{fid}/series", params={"max_points": n}).json()
        assert len(s["t"]) <= n and len(s["flown"]) <= n and len(s["xte"]) == len(s["t"]) == len(s["leg"])
        assert s["t"][0] == full["t"][0] and s["t"][-1] == full["t"][-1]
        assert set(s["t"]) <= set(full["t"])
    cpu = sum(api.cpu_times()[:2]) - cpu0
    assert sorted(p.name for p in folder.glob("series*")) == ["series.json"]
    assert cpu < 0.9 * 30 / 3, cpu  # 30 reads of the cache, not 30 replays


def test_a_done_flights_series_names_no_server_path(server, c, flown):
    """Item 12 for a done flight whose log cannot be read (the message names no folder)."""
    fid = flown["f2"]
    tlog = server.data_dir / "flights" / fid / "flight.tlog"
    keep = tlog.read_bytes()
    tlog.write_bytes(b"\xfe\x09not a log" * 10)
    try:
        s = c.get(f"/flights/{fid}/series").json()
    finally:
        tlog.write_bytes(keep)
    assert not s["complete"] and s["note"], s
    assert str(server.data_dir) not in json.dumps(s) and "/flights/" not in s["note"], s["note"]


def test_a_flight_whose_plan_was_purged_still_has_its_series_or_says_why(c, flown):
    """Item 5: DELETE /plans/P?purge=true, then GET /flights/F/series was a 500 TypeError. A
    series already computed lives in the flight's folder (200, the same); one never computed
    is 404 naming the deleted plan."""
    f1, f2, plan = flown["f1"]["id"], flown["f2"], flown["plan"]["id"]
    before = c.get(f"/flights/{f1}/series", params={"max_points": 500}).json()
    assert c.delete(f"/plans/{plan}", params={"purge": "true"}).status_code == 204
    after = c.get(f"/flights/{f1}/series", params={"max_points": 500})
    assert after.status_code == 200 and after.json() == before
    r = c.get(f"/flights/{f2}/series")
    assert r.status_code == 404 and plan in r.json()["detail"] and "deleted" in r.json()["detail"], r.text
    assert c.get(f"/flights/{f2}").status_code == 200 and c.get(f"/flights/{f2}/tlog").status_code == 200


# -- minor items (13) and the decisions --------------------------------------------------------------
def test_two_authorization_headers_are_refused(server):
    with httpx.Client(base_url=server.base) as k:
        for pair in ([server.auth["Authorization"], "Bearer wrong"], ["Bearer wrong", server.auth["Authorization"]]):
            r = k.get("/maps", headers=[("Authorization", pair[0]), ("Authorization", pair[1])])
            assert r.status_code == 401 and "2 Authorization headers" in r.json()["detail"], r.text
        assert k.get("/maps", headers=server.auth).status_code == 200


def test_every_error_is_problem_json_and_documented(server, c):
    """The 503 past limit_concurrency was plain text; /vehicles documented only its 200."""
    spec = c.get("/openapi.json").json()
    assert "401" in spec["paths"]["/vehicles"]["get"]["responses"]
    assert "429" in spec["paths"]["/plans/{plan_id}/events"]["get"]["responses"]
    assert "507" in spec["paths"]["/maps"]["post"]["responses"]
    socks = []
    try:
        for _ in range(12):  # CORRIDOR_LIMIT_CONCURRENCY=12 connections, idle
            socks.append(socket.create_connection(("127.0.0.1", server.port), timeout=10))
        time.sleep(0.3)
        with httpx.Client(base_url=server.base, headers=server.auth) as k:
            r = k.get("/maps")
        assert r.status_code == 503 and r.headers["content-type"] == "application/problem+json", r.text
        assert r.json()["status"] == 503 and "limit" in r.json()["detail"]
    finally:
        for k in socks:
            k.close()
    for _ in range(50):
        if c.get("/health").status_code == 200:
            break
        time.sleep(0.1)


def test_vehicle_descriptions_name_no_server_path(c):
    vs = {v["name"]: v for v in c.get("/vehicles").json()["vehicles"]}
    assert "px4-sitl" in vs and "PX4" in vs["px4-sitl"]["description"]
    assert "hidden-build-dir" not in json.dumps(vs) and "/opt" not in json.dumps(vs)


def test_an_unexpected_500_keeps_the_connection_open(tmp_path):
    """Item 13: Starlette's outermost handler re-raised every 500 to uvicorn, which closed the
    keep-alive connection. No route of the service fails on purpose, so the service's guard
    and error handler are served here (real uvicorn, real socket) in front of one that does."""
    import uvicorn
    from fastapi import FastAPI

    from service import problem_details
    from service.app import _add_guards
    from service.settings import Settings
    from service.testing import free_port

    app = FastAPI()

    @app.get("/boom")
    def boom():
        raise RuntimeError("a bug")

    @app.get("/fine")
    def fine():
        return {"ok": True}

    app.add_exception_handler(Exception, problem_details.unexpected_handler)
    _add_guards(app, Settings(api_token="t", data_dir=tmp_path))
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=free_port(), log_level="critical"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    try:
        t0 = time.time()
        while not srv.started and time.time() - t0 < 30:
            time.sleep(0.05)
        with httpx.Client(base_url=f"http://127.0.0.1:{srv.config.port}", headers={"Authorization": "Bearer t"}) as k:
            r = k.get("/boom")
            assert r.status_code == 500 and r.headers["content-type"] == "application/problem+json", r.text
            assert "RuntimeError" in r.json()["detail"] and r.headers.get("connection") != "close"
            stream = r.extensions["network_stream"]
            r2 = k.get("/fine")
            assert r2.status_code == 200 and r2.extensions["network_stream"] is stream  # the same connection
    finally:
        srv.should_exit = True
        th.join(10)
