"""A hostile client against a real ``corridor serve`` (issues 9 and 18): schemathesis with
every check on every operation, then a probe per defect of issue 9 (auth before body, size
limits, slow clients, the queue race, NaN/1e308, worker and Manager kills, SIGKILL mid-plan
and restart, truncated PLY, retention), then issue 18's attacks (hostile PLY/PCD files, a
denormal resolution, duplicate Authorization headers, 205 event streams from one client, a
50 MB tlog replay with /health timed meanwhile, a running flight's tlog fetched 22 times, 30
series sizes, a plan purged after its flight, and, as root, a full disk on a 20 MB tmpfs), and
the data folder's growth per plan and per flight.

Prints the counts: requests, 5xx, hangs (requests that timed out, jobs that never ended),
unauthorised successes (2xx without the token on a protected route), data lost (accepted jobs
missing or not finished after the faults, a store failing its integrity check), orphan
processes (server descendants alive after it stopped) -- all should be 0 -- and exits 1 if
any is not.

    PYTHONPATH=$PWD .venv/bin/python scripts/hostile_run.py [--examples 25]
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import sqlite3
import struct
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import psutil
import requests

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from service.testing import ServerProcess  # noqa: E402

SMALL = {"population": 16, "iterations": 8, "waypoints": 6}
LONG = {"map_id": "scene2", "population": 60, "iterations": 5000, "waypoints": 20}
ENV = {"CORRIDOR_MAX_UPLOAD_BYTES": str(60_000_000), "CORRIDOR_MAX_JSON_BYTES": str(500_000),
       "CORRIDOR_MAX_VOXELS": "3000000", "CORRIDOR_MAX_BUDGET": str(50_000_000), "CORRIDOR_MAX_QUEUED_JOBS": "10",
       "CORRIDOR_HEADER_TIMEOUT_S": "2", "CORRIDOR_BODY_TIMEOUT_S": "2", "CORRIDOR_SIM_SPEEDUP": "20"}


DESIGNED = (503, 507)  # refusals by design: at the connection limit, a full disk (counted as answers, not 5xx)


class Tally:
    def __init__(self) -> None:
        self.requests = self.server_errors = self.hangs = self.unauthorised = self.lost = self.orphans = 0
        self.notes: list[str] = []

    def seen(self, r: httpx.Response | None, what: str = "") -> httpx.Response | None:
        self.requests += 1
        if r is None:
            self.hangs += 1
            self.notes.append(f"no answer: {what}")
        elif r.status_code >= 500 and r.status_code not in DESIGNED:
            self.server_errors += 1
            self.notes.append(f"{r.status_code} on {what}: {r.text[:200]}")
        return r

    def send(self, c: httpx.Client, method: str, url: str, **kw) -> httpx.Response | None:
        try:
            return self.seen(c.request(method, url, **kw), f"{method} {url}")
        except httpx.TimeoutException:
            return self.seen(None, f"{method} {url}")
        except httpx.TransportError:  # the server refused and closed early (413/401 on a big body)
            self.requests += 1
            return None


def schemathesis_run(s: ServerProcess, t: Tally, examples: int, only: str | None = None) -> dict:
    """Every operation, every check (the same driver as tests/test_service_schemathesis.py)."""
    import schemathesis
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st
    from schemathesis.checks import CHECKS

    httpx.get(f"{s.base}/openapi.json", timeout=120)  # built on first use: slow on a loaded machine
    schema = schemathesis.openapi.from_url(f"{s.base}/openapi.json", headers=s.auth)
    with s.client() as c:
        done = s.wait_plan(c.post("/plans", json={"map_id": "scene2", "population": 8, "iterations": 4,
                                                  "waypoints": 4}).json()["id"])["id"]
    failures: dict[str, int] = {}
    for result in schema.get_all_operations():
        op = result.ok()
        label = op.label
        if only and label != only:
            continue

        @given(case=op.as_strategy(), real=st.booleans())
        @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                  suppress_health_check=list(HealthCheck))
        def run(case, real):
            purge = label == "DELETE /plans/{plan_id}" and (case.query or {}).get("purge") not in (None, False, "false")
            if real and not purge:
                params = case.path_parameters or {}
                if "plan_id" in params:
                    params["plan_id"] = done
                if "map_id" in params:
                    params["map_id"] = "scene1"
                if isinstance(case.body, dict) and "map_id" in case.body:
                    case.body["map_id"] = "scene1"
            t.requests += 1
            try:  # call_and_validate: the checks that re-send the request (ignored_auth, ...) need its transport
                resp = case.call_and_validate(base_url=s.base, headers=s.auth, checks=CHECKS.get_all(), timeout=60)
                if resp.status_code >= 500 and resp.status_code not in DESIGNED:
                    t.server_errors += 1
                    t.notes.append(f"{resp.status_code} on {label}")
            except (requests.Timeout, requests.ConnectionError) as exc:  # no answer: a hang
                t.hangs += 1
                t.notes.append(f"{label}: {type(exc).__name__}")
            except (Exception, BaseExceptionGroup) as exc:  # schemathesis' FailureGroup
                failures[label] = failures.get(label, 0) + 1
                if failures[label] == 1:
                    msg = " | ".join(ln.strip() for ln in str(exc).splitlines() if ln.strip())[:700]
                    t.notes.append(f"schemathesis {label}: {msg}")

        run()
    return failures


def probe_auth(s: ServerProcess, t: Tally) -> None:
    spec = httpx.get(f"{s.base}/openapi.json").json()
    with s.anon_client() as anon:
        for path, ops in spec["paths"].items():
            if path == "/health":
                continue
            url = path.replace("{map_id}", "scene1").replace("{plan_id}", "plan-x").replace("{flight_id}", "f-x") \
                      .replace("{replay_id}", "r-x")
            for m in ops:
                r = t.send(anon, m.upper(), url, json={})
                if r is not None and r.status_code < 400:
                    t.unauthorised += 1
                    t.notes.append(f"unauthorised {m.upper()} {url} -> {r.status_code}")
        rss0 = psutil.Process(s.proc.pid).memory_info().rss

        def big():
            for _ in range(300):
                yield b" " * (1 << 20)

        for path in ("/plans", "/replays", "/maps"):
            r = t.send(anon, "POST", path, content=big(), headers={"Content-Type": "application/json"})
            if r is not None and r.status_code != 401:
                t.unauthorised += 1
        grew = (psutil.Process(s.proc.pid).memory_info().rss - rss0) / 2**20
        t.notes.append(f"3 x 300 MB anonymous chunked bodies: server RSS grew {grew:.0f} MB")


def probe_limits_and_input(s: ServerProcess, t: Tally) -> None:
    with s.client() as c:
        for body in ('{"bounds": [[0,0,0],[NaN,1,1]], "boxes": [{"min":[0,0,0],"max":[1,1,1]}]}',
                     '{"bounds": [[-1e308,0,0],[1e308,1,1]], "boxes": [{"min":[0,0,0],"max":[1,1,1]}]}',
                     '{"map_id": "scene1", "population": 5}'):
            path = "/plans" if "map_id" in body else "/maps"
            r = t.send(c, "POST", path, content=body, headers={"Content-Type": "application/json"})
            assert r is not None and r.status_code == 422, r.text if r is not None else None
        # a truncated binary PLY: header says 5000 vertices, half the body
        head = b"ply\nformat binary_little_endian 1.0\nelement vertex 5000\nproperty float x\nproperty float y\n" \
               b"property float z\nend_header\n"
        body = head + struct.pack("<7500f", *([1.0] * 7500))
        r = t.send(c, "POST", "/maps", files={"file": ("cut.ply", body)})
        assert r is not None and r.status_code == 400 and "truncated" in r.json()["detail"], r.text
        # over the size limit, chunked
        r = t.send(c, "POST", "/plans", content=(b" " * 65536 for _ in range(100)),
                   headers={"Content-Type": "application/json"})
        assert r is None or r.status_code == 413


def probe_slow_clients(s: ServerProcess, t: Tally, n: int = 300) -> None:
    socks = []
    for _ in range(n):
        try:
            k = socket.create_connection(("127.0.0.1", s.port), timeout=10)
            k.sendall(b"POST /plans HTTP/1.1\r\nHost: x\r\n")
            socks.append(k)
        except OSError:
            pass
    t0 = time.time()
    held = 0
    for k in socks:
        k.settimeout(max(20 - (time.time() - t0), 0.1))
        try:
            if k.recv(10) != b"":
                pass
        except TimeoutError:
            held += 1
        k.close()
    t.requests += len(socks)
    t.hangs += held
    with s.client() as c:
        t.seen(c.get("/health"), "GET /health after slow clients")
    t.notes.append(f"{len(socks)} half-sent requests: {len(socks) - held} closed by the server within "
                   f"{time.time() - t0:.1f} s, {held} still held")


def probe_queue(s: ServerProcess, t: Tally) -> list[str]:
    with s.client() as c:  # every driver busy with a long plan, the queue empty: room for exactly 10
        for p in c.get("/plans", params={"limit": 500}).json()["plans"]:
            if p["status"] in ("queued", "running"):
                c.delete(f"/plans/{p['id']}")
        busy = [c.post("/plans", json={**LONG, "seed": 1000 + i}).json()["id"] for i in range(s.workers)]
        for pid in busy:
            s.wait_plan(pid, until=("running",), timeout=120)

    def post(i):
        with s.client() as cc:
            return t.send(cc, "POST", "/plans", json={**LONG, "seed": i})

    with ThreadPoolExecutor(50) as ex:
        rs = list(ex.map(post, range(50)))
    ok = [r.json()["id"] for r in rs if r is not None and r.status_code == 202]
    full = [r for r in rs if r is not None and r.status_code == 429]
    other = sorted(str(r.status_code) if r is not None else "no answer" for r in rs
                   if r is None or r.status_code not in (202, 429))
    t.notes.append(f"queue limit 10, 50 concurrent POST /plans: {len(ok)} accepted, {len(full)} x 429 "
                   f"(Retry-After {full[0].headers.get('retry-after') if full else None}), other: {other or 'none'}")
    if len(ok) > 10:
        t.notes.append("QUEUE LIMIT BROKEN")
        t.lost += len(ok) - 10
    with s.client() as c:
        for pid in ok + busy:
            t.send(c, "DELETE", f"/plans/{pid}")
    return ok + busy


def probe_worker_faults(s: ServerProcess, t: Tally) -> list[str]:
    accepted = []
    with s.client() as c:
        d = s.wait_plan(c.post("/plans", json={"map_id": "scene2", **SMALL}).json()["id"])
        accepted.append(d["id"])
        psutil.Process(d["workers"][0]).kill()  # idle worker
        d = s.wait_plan(c.post("/plans", json={"map_id": "scene1", **SMALL}).json()["id"], timeout=180)
        accepted.append(d["id"])
        t.notes.append(f"idle worker killed: next plan {d['status']}")
        mgr = next(p for p in psutil.Process(s.proc.pid).children(recursive=True)
                   if any("listener-" in (k.laddr or "") for k in p.net_connections(kind="unix")))
        pid = c.post("/plans", json={"map_id": "scene2", **SMALL, "iterations": 40}).json()["id"]
        accepted.append(pid)
        s.wait_plan(pid, until=("running",), timeout=60)
        mgr.kill()
        d = s.wait_plan(pid, timeout=240)
        t.notes.append(f"Manager killed mid-plan: the plan ended {d['status']} after {d['attempts']} attempt(s); "
                       f"/health {c.get('/health').json()['status']}")
    return accepted


def probe_sigkill(s: ServerProcess, t: Tally, accepted: list[str]) -> ServerProcess:
    with s.client() as c:
        ids = [c.post("/plans", json={"map_id": "scene1", **SMALL, "seed": i}).json()["id"] for i in range(3)]
        s.wait_plan(ids[0], until=("running", "done"), timeout=60)
    accepted += ids
    s.kill()
    b = ServerProcess(s.data_dir, workers=s.workers, env=ENV, port=s.port).start()
    with b.client() as c:
        for pid in ids:
            try:
                d = b.wait_plan(pid, timeout=240)
            except TimeoutError:
                t.hangs += 1
                continue
            if d["status"] != "done":
                t.lost += 1
                t.notes.append(f"after SIGKILL: {pid} {d['status']} {d.get('error')}")
        for pid in accepted:
            r = c.get(f"/plans/{pid}")
            if r.status_code != 200:
                t.lost += 1
                t.notes.append(f"accepted plan {pid} missing after restart")
    return b


def du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def growth(s: ServerProcess, t: Tally) -> None:
    with s.client() as c:
        time.sleep(1)
        before = du(s.data_dir)
        ids = [c.post("/plans", json={"map_id": "scene1", "seed": i}).json()["id"] for i in range(3)]  # default budget
        for pid in ids:
            s.wait_plan(pid, timeout=600)
        per_plan = (du(s.data_dir) - before) / 3
        before = du(s.data_dir)
        fid = c.post("/flights", json={"plan_id": ids[0], "vehicle": "sim"}).json()["id"]
        t0 = time.time()
        while c.get(f"/flights/{fid}").json()["status"] in ("queued", "running") and time.time() - t0 < 600:
            time.sleep(1)
        per_flight = du(s.data_dir) - before
        t.notes.append(f"data folder growth: {per_plan / 1024:.0f} kB per scene1 plan (default request), "
                       f"{per_flight / 1024:.0f} kB per flight of it (track, tlog, report picture)")

# -- issue 18 ------------------------------------------------------------------------------------
BOX_MAP = {"name": "short", "resolution": 0.2, "bounds": [[0, 0, 0], [12, 4, 3]],
           "boxes": [{"min": [0, 0, 0], "max": [12, 4, 0.2]}, {"min": [5.5, 0, 0], "max": [6.5, 1.6, 3]}]}
BOX_MISSION = {"start": [1, 2, 1.2], "inspection_points": [], "end": [11, 2, 1.2], "population": 16,
               "iterations": 15, "waypoints": 6}


def _pcd(points: int, data: str) -> bytes:
    return (f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {points}\nHEIGHT 1\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n").encode()


def probe_hostile_files(s: ServerProcess, t: Tally) -> None:
    notes = "".join(f"comment note {i:04d} {'x' * 60}\n" for i in range(1000))
    long_head = (f"ply\nformat binary_little_endian 1.0\n{notes}element vertex 1991\nproperty float x\n"
                 "property float y\nproperty float z\nend_header\n").encode()
    ascii_head = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n" \
                 b"end_header\n"
    cases = {"PLY header over 64 KB, truncated": (("long.ply", long_head + struct.pack("<2997f", *[1.0] * 2997)), {}),
             "PCD binary_compressed 20 M points, 12-byte payload": (
                 ("liar.pcd", _pcd(20_000_000, "binary_compressed") + struct.pack("<II", 12, 240_000_000) + b"\0" * 12), {}),
             "ASCII PLY 'a b c'": (("junk.ply", ascii_head + b"a b c\n1 2 3\n4 5 6\n"), {}),
             "resolution 5e-324 (file)": (("a.xyz", b"1 2 3\n2 3 4\n"), {"resolution": "5e-324"})}
    with s.client() as c:
        got = []
        for what, (file, data) in cases.items():
            r = t.send(c, "POST", "/maps", files={"file": file}, data=data)
            got.append(f"{what}: {r.status_code if r is not None else 'no answer'}")
            if r is not None and r.status_code < 400:
                t.lost += 1  # a corrupt file accepted as a map
        r = t.send(c, "POST", "/maps", content=json.dumps({**BOX_MAP, "resolution": 5e-324}),
                   headers={"Content-Type": "application/json"})
        got.append(f"resolution 5e-324 (boxes): {r.status_code if r is not None else 'no answer'}")
        orphans = [p.name for p in (s.data_dir / "maps").glob("*.tmp.npz")]
        t.notes.append(f"hostile files: {'; '.join(got)}; half-written map files left: {len(orphans)}")
        t.lost += len(orphans)
        with httpx.Client(base_url=s.base) as k:
            r = t.send(k, "GET", "/maps", headers=[("Authorization", s.auth["Authorization"]),
                                                   ("Authorization", "Bearer wrong")])
            if r is not None and r.status_code < 400:
                t.unauthorised += 1
            t.notes.append(f"two Authorization headers: {r.status_code if r is not None else 'no answer'}")


def _open_stream(s: ServerProcess, plan_id: str) -> tuple[socket.socket, int]:
    k = socket.create_connection(("127.0.0.1", s.port), timeout=10)
    k.sendall(f"GET /plans/{plan_id}/events HTTP/1.1\r\nHost: x\r\nAuthorization: {s.auth['Authorization']}\r\n"
              "Accept: text/event-stream\r\n\r\n".encode())
    status = int(k.recv(64).split(b" ", 2)[1])
    return k, status


def probe_stream_flood(s: ServerProcess, t: Tally) -> None:
    with s.client() as c:
        pid = c.post("/plans", json={**LONG, "seed": 77}).json()["id"]
        s.wait_plan(pid, until=("running",), timeout=120)
        socks, codes = [], []
        for _ in range(205):
            k, code = _open_stream(s, pid)
            t.requests += 1
            codes.append(code)
            socks.append(k)
        api = [t.send(c, "GET", "/health"), t.send(c, "GET", "/maps")]
        api.append(t.send(c, "DELETE", f"/plans/{pid}"))
        for k in socks:
            k.close()
        opened = [i for i, x in enumerate(codes) if x == 200]
        t.notes.append(f"205 event streams from one client: {codes.count(200)} open (at {opened[:30]}), "
                       f"{codes.count(429)} x 429; "
                       f"meanwhile /health, /maps, DELETE plan: {[r.status_code if r is not None else None for r in api]}")
        if any(r is None or r.status_code >= 500 for r in api):
            t.server_errors += 1
        s.wait_plan(pid, timeout=120)


def _fly(s: ServerProcess, c: httpx.Client, plan_id: str, during=None) -> dict:
    fid = c.post("/flights", json={"plan_id": plan_id, "vehicle": "sim"}).json()["id"]
    t0 = time.time()
    while time.time() - t0 < 600:
        d = c.get(f"/flights/{fid}").json()
        if d["status"] == "running" and during is not None:
            during(fid)
            during = None
        if d["status"] in ("done", "failed", "cancelled"):
            return d
        time.sleep(0.1)
    raise TimeoutError(fid)


def probe_flights_and_replays(s: ServerProcess, t: Tally) -> None:
    with s.client(timeout=420) as c:  # the replay's time limit is 300 s (CORRIDOR_REPLAY_TIME_LIMIT_S)
        m = c.post("/maps", json=BOX_MAP).json()["id"]
        plan = s.wait_plan(c.post("/plans", json={"map_id": m, **BOX_MISSION}).json()["id"])["id"]
        snaps: list[bytes] = []

        def fetch_tlogs(fid: str) -> None:
            while len(snaps) < 22 and c.get(f"/flights/{fid}").json()["status"] == "running":
                r = t.send(c, "GET", f"/flights/{fid}/tlog")
                if r is not None and r.status_code == 200:
                    snaps.append(r.content)
                    if len(r.content) != int(r.headers["content-length"]):
                        t.lost += 1
                s_ = t.send(c, "GET", f"/flights/{fid}/series", params={"max_points": 100})
                if s_ is not None and str(s.data_dir) in s_.text:
                    t.notes.append("SERVER PATH in a live series")
                    t.lost += 1

        f1 = _fly(s, c, plan, during=fetch_tlogs)
        whole = c.get(f"/flights/{f1['id']}/tlog").content
        cut = sum(1 for b in snaps if not whole.startswith(b))
        t.notes.append(f"flight {f1['status']} {f1.get('error') or ''}; GET /flights/F/tlog x {len(snaps)} while it "
                       f"flew: {cut} not a prefix of the final log")
        t.lost += cut
        for n in range(10, 40):
            t.send(c, "GET", f"/flights/{f1['id']}/series", params={"max_points": n})
        files = sorted(p.name for p in (s.data_dir / "flights" / f1["id"]).glob("series*"))
        t.notes.append(f"30 series sizes of one flight: cache files {files}")
        # a 50 MB tlog (the flight's own, over and over) on the workers, /health timed meanwhile
        big = whole * max(1, 50_000_000 // len(whole))
        lat: list[float] = []
        stop = [False]

        def poll() -> None:
            with s.client() as h:
                while not stop[0]:
                    t0 = time.perf_counter()
                    t.send(h, "GET", "/health")
                    lat.append(time.perf_counter() - t0)
                    time.sleep(0.05)

        import threading

        th = threading.Thread(target=poll)
        th.start()
        rss0 = psutil.Process(s.proc.pid).memory_info().rss
        t0 = time.time()
        r = t.send(c, "POST", "/replays", files={"tlog": ("big.tlog", big)}, data={"plan_id": plan})
        wall = time.time() - t0
        rss = (psutil.Process(s.proc.pid).memory_info().rss - rss0) / 2**20
        stop[0] = True
        th.join()
        lat.sort()
        p99 = lat[int(0.99 * (len(lat) - 1))] * 1000 if lat else float("nan")
        t.notes.append(f"{len(big) / 1e6:.0f} MB tlog replay: {r.status_code if r is not None else 'no answer'} in "
                       f"{wall:.0f} s, API RSS +{rss:.0f} MB, /health n={len(lat)} p99 {p99:.0f} ms "
                       f"max {lat[-1] * 1000 if lat else float('nan'):.0f} ms")
        # the plan purged after its flight: the series from the flight's own folder (or 404 saying why)
        f2 = _fly(s, c, plan)
        t.send(c, "DELETE", f"/plans/{plan}", params={"purge": "true"})
        r1 = t.send(c, "GET", f"/flights/{f1['id']}/series")
        r2 = t.send(c, "GET", f"/flights/{f2['id']}/series")
        t.notes.append(f"plan purged after its flights: series of a flight read before {r1.status_code}, "
                       f"of one never read {r2.status_code} ({r2.json().get('detail', '')[:60]}...)")


def fill(folder: Path, leave: int = 0) -> Path:
    filler = folder / f"filler-{time.time_ns()}"
    with open(filler, "wb", buffering=0) as fh:
        for size in (1 << 20, 4096):
            while True:
                try:
                    fh.write(b"\xff" * size)
                except OSError:
                    break
    if leave:
        os.truncate(filler, max(filler.stat().st_size - leave, 0))
    return filler


def probe_disk_full(t: Tally) -> None:
    """Data folder on a 20 MB tmpfs: fill it during a flight, then every write, then DELETE."""
    if os.geteuid() != 0:
        t.notes.append("disk full: skipped (mounting a tmpfs needs root)")
        return
    mnt = Path(tempfile.mkdtemp(prefix="hostile-disk-"))
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=20m", "tmpfs", str(mnt)], check=True)
    env = {**ENV, "CORRIDOR_SCENES": "[]", "CORRIDOR_DISK_RESERVE_BYTES": "2000000",
           "CORRIDOR_MIN_FREE_BYTES": "1000000", "CORRIDOR_SIM_SPEEDUP": "4"}
    s = ServerProcess(mnt / "data", workers=1, env=env)
    s.log_path = Path(tempfile.mkdtemp(prefix="hostile-disk-log-")) / "server.log"
    s.start()
    try:
        with s.client(timeout=300) as c:
            m = c.post("/maps", json=BOX_MAP).json()["id"]
            plan = s.wait_plan(c.post("/plans", json={"map_id": m, **BOX_MISSION}).json()["id"])["id"]
            fillers: list[Path] = []

            def fill_now(fid: str) -> None:
                tlog = s.data_dir / "flights" / fid / "flight.tlog"
                t0 = time.time()
                while not (tlog.is_file() and tlog.stat().st_size > 20_000) and time.time() - t0 < 60:
                    time.sleep(0.1)
                fillers.append(fill(mnt))

            f = _fly(s, c, plan, during=fill_now)
            health = c.get("/health").json()
            codes = [t.send(c, "POST", "/maps", json=BOX_MAP), t.send(c, "POST", "/plans", json={"map_id": m, **BOX_MISSION}),
                     t.send(c, "POST", "/flights", json={"plan_id": plan, "vehicle": "sim"}),
                     t.send(c, "POST", "/replays", files={"tlog": ("f.tlog", b"\xfe" * 5000)}, data={"plan_id": plan})]
            dels = [t.send(c, "DELETE", f"/flights/{f['id']}"), t.send(c, "DELETE", f"/maps/{m}")]
            for p in fillers:
                p.unlink()
            after = t.send(c, "POST", "/maps", json=BOX_MAP)
            t.notes.append(f"disk full during a flight: flight {f['status']} ({(f.get('error') or '')[:70]}...); "
                           f"/health {health['status']}: {(health.get('problem') or '')[:40]}...; POST maps/plans/"
                           f"flights/replays {[r.status_code if r is not None else None for r in codes]}; DELETE "
                           f"{[r.status_code if r is not None else None for r in dels]}; freed: POST /maps "
                           f"{after.status_code if after is not None else None}")
            if f["status"] not in ("failed", "done"):
                t.lost += 1
    finally:
        stop_counting(s, t)
        db = sqlite3.connect(mnt / "data" / "corridor.db")
        ok = db.execute("PRAGMA integrity_check").fetchone()[0]
        active = db.execute("SELECT COUNT(*) FROM plans WHERE status IN ('queued','running')").fetchone()[0] + \
            db.execute("SELECT COUNT(*) FROM flights WHERE status IN ('queued','running')").fetchone()[0]
        db.close()
        subprocess.run(["umount", "-l", str(mnt)], check=False)
    t.notes.append(f"disk full: PRAGMA integrity_check {ok}; jobs not in a final state: {active}")
    t.lost += (ok != "ok") + active


def stop_counting(s: ServerProcess, t: Tally) -> None:
    """Stop the server; any of its descendants still alive after is an orphan."""
    try:
        kids = psutil.Process(s.proc.pid).children(recursive=True) if s.proc and s.proc.poll() is None else []
    except psutil.Error:
        kids = []
    s.stop()
    time.sleep(2.0)  # workers notice their parent is gone within a second
    alive = [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]
    t.orphans += len(alive)
    if alive:
        t.notes.append(f"orphans after stop: {[k.pid for k in alive]}")



def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--examples", type=int, default=25, help="schemathesis examples per operation")
    ap.add_argument("--only", default=None, help="schemathesis on this operation only (e.g. 'POST /maps'), no probes")
    args = ap.parse_args()
    t = Tally()
    s = ServerProcess(Path(tempfile.mkdtemp(prefix="hostile-")), workers=2, env=ENV).start()
    try:
        fails = schemathesis_run(s, t, args.examples, args.only)
        if args.only:
            print("\n".join(t.notes), fails)
            return 1 if fails else 0
        probe_auth(s, t)
        probe_limits_and_input(s, t)
        probe_slow_clients(s, t)
        accepted = probe_queue(s, t)
        accepted += probe_worker_faults(s, t)
        probe_hostile_files(s, t)
        probe_stream_flood(s, t)
        probe_flights_and_replays(s, t)
        s = probe_sigkill(s, t, accepted)
        growth(s, t)
    finally:
        stop_counting(s, t)
    probe_disk_full(t)
    print("\n".join(t.notes))
    print(f"schemathesis check failures by operation: {json.dumps(fails) if fails else 'none'}")
    print(f"requests {t.requests}  5xx {t.server_errors}  hangs {t.hangs}  unauthorised successes {t.unauthorised}  "
          f"data lost {t.lost}  orphan processes {t.orphans}")
    return 0 if not (t.server_errors or t.hangs or t.unauthorised or t.lost or t.orphans or fails) else 1


if __name__ == "__main__":
    sys.exit(main())
