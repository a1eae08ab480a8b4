"""A hostile client against a real ``corridor serve`` (issue 9's "must show"): schemathesis with
every check on every operation, then a probe per defect of issue 9 (auth before body, size
limits, slow clients, the queue race, NaN/1e308, worker and Manager kills, SIGKILL mid-plan
and restart, truncated PLY, retention), and the data folder's growth per plan and per flight.

Prints the counts: requests, 5xx, hangs (requests that timed out, jobs that never ended),
unauthorised successes (2xx without the token on a protected route), data lost (accepted jobs
missing or not finished after the faults) -- all should be 0 -- and exits 1 if any is not.

    PYTHONPATH=$PWD .venv/bin/python scripts/hostile_run.py [--examples 25]
"""
from __future__ import annotations

import argparse
import json
import socket
import struct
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
ENV = {"CORRIDOR_MAX_UPLOAD_BYTES": str(4_000_000), "CORRIDOR_MAX_JSON_BYTES": str(500_000),
       "CORRIDOR_MAX_VOXELS": "3000000", "CORRIDOR_MAX_BUDGET": str(50_000_000), "CORRIDOR_MAX_QUEUED_JOBS": "10",
       "CORRIDOR_HEADER_TIMEOUT_S": "2", "CORRIDOR_BODY_TIMEOUT_S": "2", "CORRIDOR_SIM_SPEEDUP": "20"}


class Tally:
    def __init__(self) -> None:
        self.requests = self.server_errors = self.hangs = self.unauthorised = self.lost = 0
        self.notes: list[str] = []

    def seen(self, r: httpx.Response | None, what: str = "") -> httpx.Response | None:
        self.requests += 1
        if r is None:
            self.hangs += 1
            self.notes.append(f"no answer: {what}")
        elif r.status_code >= 500 and r.status_code != 503:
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
                if resp.status_code >= 500 and resp.status_code != 503:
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
        except socket.timeout:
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
        s = probe_sigkill(s, t, accepted)
        growth(s, t)
    finally:
        s.stop()
    print("\n".join(t.notes))
    print(f"schemathesis check failures by operation: {json.dumps(fails) if fails else 'none'}")
    print(f"requests {t.requests}  5xx {t.server_errors}  hangs {t.hangs}  unauthorised successes {t.unauthorised}  "
          f"data lost {t.lost}")
    return 0 if not (t.server_errors or t.hangs or t.unauthorised or t.lost or fails) else 1


if __name__ == "__main__":
    sys.exit(main())
