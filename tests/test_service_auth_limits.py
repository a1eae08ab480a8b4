"""Issue 9 items 3, 7, 11, 12, 13, 16 against a real server: the token is checked before any
body byte is read, every route has a size limit enforced while the body streams, slow clients
are cut off, reads need the token, errors are problem+json without server paths, and the
minor ones (token not printed, 405 Allow, CORS preflight)."""
from __future__ import annotations

import json
import socket
import time

import httpx
import psutil
import pytest

from planner.algorithms import min_population
from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

ENV = {"CORRIDOR_MAX_UPLOAD_BYTES": str(2_000_000), "CORRIDOR_MAX_JSON_BYTES": str(200_000),
       "CORRIDOR_HEADER_TIMEOUT_S": "1.5", "CORRIDOR_BODY_TIMEOUT_S": "1.5",
       "CORRIDOR_CORS_ORIGINS": '["http://ui.example"]'}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(tmp_path_factory.mktemp("auth"), workers=1, env=ENV) as s:
        yield s


def _chunks(total: int, size: int = 1 << 20):
    sent = 0
    while sent < total:
        n = min(size, total - sent)
        sent += n
        yield b" " * n


def _rss(pid: int) -> int:
    return psutil.Process(pid).memory_info().rss


@pytest.mark.slow
def test_anonymous_big_body_is_refused_before_it_is_read(server):
    """A chunked 60 MB body without the token: 401 at once, the server does not buffer it."""
    before = _rss(server.proc.pid)
    with server.anon_client() as anon:
        for path in ("/plans", "/replays", "/maps"):
            try:
                r = anon.post(path, content=_chunks(60 << 20), headers={"Content-Type": "application/json"})
                code = r.status_code
                assert r.headers["content-type"] == "application/problem+json"
            except httpx.HTTPError:  # the server answered and closed while we were still sending
                code = 401
            assert code == 401, path
    assert _rss(server.proc.pid) - before < 40 << 20  # 3 x 60 MB sent; nothing of it kept
    assert not any((server.data_dir / "replays").glob("*/flight.tlog"))


def test_every_route_has_a_streaming_size_limit(server):
    with server.client() as c:
        # declared length over the JSON limit: 413 without reading
        r = c.post("/plans", content=b"{" + b" " * 300_000 + b"}", headers={"Content-Type": "application/json"})
        assert r.status_code == 413 and "limit" in r.json()["detail"]
        # chunked (no Content-Length): counted as it arrives
        try:
            r = c.post("/plans", content=_chunks(5 << 20, 64 << 10), headers={"Content-Type": "application/json"})
            assert r.status_code == 413
        except httpx.HTTPError:
            pass
        # a chunked multipart upload over max_upload_bytes: refused while it streams, nothing left on disk
        boundary = "xyzzy"
        head = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"big.xyz\"\r\n"
                "Content-Type: text/plain\r\n\r\n").encode()

        def body():
            yield head
            for _ in range(40):
                yield b"1 2 3\n" * 20_000  # 120 kB each, 4.8 MB in all
            yield f"\r\n--{boundary}--\r\n".encode()

        try:
            r = c.post("/maps", content=body(), headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
            assert r.status_code == 413, r.text
        except httpx.HTTPError:
            pass
        assert not list((server.data_dir / "uploads").glob("*")) if (server.data_dir / "uploads").exists() else True
        assert c.get("/health").json()["status"] == "ok"


def test_reads_need_the_token_and_health_does_not(server):
    with server.anon_client() as anon:
        for path in ("/maps", "/maps/scene1", "/maps/scene1/voxels", "/plans", "/flights", "/vehicles", "/replays"):
            r = anon.get(path)
            assert r.status_code == 401, path
            assert r.headers["www-authenticate"] == "Bearer"
        assert anon.get("/health").status_code == 200
        assert anon.get("/openapi.json").status_code == 200
        r = anon.get("/plans", headers={"Authorization": "Bearer wrong"})
        assert r.status_code == 401 and "wrong" in r.json()["detail"]


@pytest.mark.slow
def test_public_reads_setting_opens_reads_only(tmp_path):
    with ServerProcess(tmp_path / "open", workers=1, env={"CORRIDOR_PUBLIC_READS": "true"}) as s, s.anon_client() as anon:
        assert anon.get("/maps").status_code == 200
        assert anon.post("/plans", json={"map_id": "scene1"}).status_code == 401


def test_the_token_from_the_environment_is_not_printed(server):
    log = server.log()
    assert "corridor serve:" in log
    assert server.token not in log


def test_non_finite_and_huge_numbers_are_422_with_an_encodable_body(server):
    with server.client() as c:
        for body in ('{"bounds": [[0,0,0],[NaN,1,1]], "boxes": [{"min":[0,0,0],"max":[1,1,1]}]}',
                     '{"bounds": [[0,0,0],[1,1,1]], "boxes": [{"min":[0,0,0],"max":[Infinity,1,1]}]}',
                     '{"bounds": [[-1e308,0,0],[1e308,1,1]], "boxes": [{"min":[0,0,0],"max":[1,1,1]}]}',
                     '{"bounds": [[0,0,0],[1,1,1]], "resolution": 1e-300, "boxes": [{"min":[0,0,0],"max":[1,1,1]}]}'):
            r = c.post("/maps", content=body, headers={"Content-Type": "application/json"})
            assert r.status_code in (413, 422), (body, r.status_code, r.text)
            doc = r.json()  # it parsed: the body is valid JSON
            assert doc["status"] == r.status_code and doc["detail"]
            json.dumps(doc, allow_nan=False)
        r = c.post("/plans", content='{"map_id": "scene1", "start": [NaN, 1, 1]}',
                   headers={"Content-Type": "application/json"})
        assert r.status_code == 422 and r.json()["errors"][0]["loc"][:2] == ["body", "start"]


def test_population_below_the_algorithms_minimum_is_refused_at_the_api(server):
    need = min_population("gspsode")
    with server.client() as c:
        r = c.post("/plans", json={"map_id": "scene1", "population": need - 1})
        assert r.status_code == 422 and f"at least {need}" in r.json()["detail"]
        assert r.json()["errors"][0]["loc"] == ["body", "population"]


@pytest.mark.slow
def test_errors_do_not_reveal_server_paths(server):
    with server.client() as c:
        r = c.post("/maps", files={"file": ("scan.npy", b"\x93NUMPY garbage")})
        assert r.status_code == 400 and "scan.npy" in r.json()["detail"]
        assert str(server.data_dir) not in r.text and "/uploads/" not in r.text and "/tmp" not in r.text


def test_405_lists_every_allowed_method(server):
    with server.client() as c:
        r = c.put("/plans/plan-x")
        assert r.status_code == 405
        assert set(r.headers["allow"].split(", ")) >= {"GET", "DELETE"}


def test_cors_preflight_is_answered_for_configured_origins(server):
    with server.anon_client() as anon:
        r = anon.options("/plans", headers={"Origin": "http://ui.example", "Access-Control-Request-Method": "POST",
                                            "Access-Control-Request-Headers": "authorization, content-type"})
        assert r.status_code == 200 and r.headers["access-control-allow-origin"] == "http://ui.example"
        assert "POST" in r.headers["access-control-allow-methods"]
        r = anon.options("/plans", headers={"Origin": "http://evil.example", "Access-Control-Request-Method": "POST"})
        assert "access-control-allow-origin" not in r.headers


def test_slow_clients_are_cut_off(server):
    """Half-sent headers: the connection is closed after header_timeout_s; a stalled body: 408."""
    socks = []
    try:
        for _ in range(20):
            s = socket.create_connection(("127.0.0.1", server.port), timeout=10)
            s.sendall(b"GET /health HTTP/1.1\r\nHost: x\r\n")  # never finished
            socks.append(s)
        t0 = time.time()
        for s in socks:
            s.settimeout(15)
            assert s.recv(100) == b""  # closed by the server
        assert time.time() - t0 < 14
        s = socket.create_connection(("127.0.0.1", server.port), timeout=15)
        socks.append(s)
        s.sendall(b"POST /plans HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + server.token.encode() +
                  b"\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"map_id\"")
        reply = s.recv(1000)
        assert reply.startswith(b"HTTP/1.1 408"), reply
    finally:
        for s in socks:
            s.close()
    with server.client() as c:
        assert c.get("/health").status_code == 200
