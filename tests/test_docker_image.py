"""The Docker images built and run for real (the opt-in ``docker`` group: CORRIDOR_DOCKER_TESTS=1
and a reachable Docker daemon; ``.ci/run`` starts one when asked). Built the air-gapped way
(``docker/build-offline.sh``: a debootstrapped Debian 12 base and a host wheelhouse, no Docker
Hub, no PyPI inside the build), then: the service starts, ``/health`` answers, scene1 is planned
through the API, and a new container on the same volume still has the plan. The PX4 SITL image
is built from the PX4 build folder CORRIDOR_PX4_SITL names and its MAVLink reaches a container
sharing its network. Every container uses the host's network or none, and the service binds
127.0.0.1 only: nothing but loopback is used. Figures (build time, image size, /health, the plan
before and after) are printed with ``-s``."""
from __future__ import annotations

import json
import os
import subprocess
import time
import uuid
from pathlib import Path

import httpx
import pytest

from service.testing import free_port

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "docker" / "build-offline.sh"
TAG = "corridor-planner:test"
PX4_TAG = "corridor-px4-sitl:test"
TOKEN = "docker-test-token"


def _daemon() -> str | None:
    """Why the group cannot run, or None when it is asked for (``CORRIDOR_DOCKER_TESTS=1``: a
    cold build takes over 30 minutes on a 2-core machine) and a Docker daemon answers."""
    if os.environ.get("CORRIDOR_DOCKER_TESTS") != "1":
        return "the docker group is opt-in: set CORRIDOR_DOCKER_TESTS=1 (a cold image build takes 30+ min)"
    try:
        r = subprocess.run(["docker", "info", "--format", "{{.ServerVersion}}"], capture_output=True, text=True, timeout=20)
    except (FileNotFoundError, subprocess.TimeoutExpired) as exc:
        return f"no docker client or daemon ({type(exc).__name__})"
    return None if r.returncode == 0 else f"no Docker daemon reachable: {r.stderr.strip()[:200]}"


# the limit: a cold build (28.6 min measured) + two starts + a plan
pytestmark = [pytest.mark.docker, pytest.mark.slow, pytest.mark.timeout(4200),
              pytest.mark.skipif(_daemon() is not None, reason=str(_daemon()))]


def _docker(*args: str, timeout: float = 120, check: bool = True) -> str:
    r = subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout)
    if check and r.returncode != 0:
        raise AssertionError(f"docker {' '.join(args)} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}")
    return r.stdout.strip()


def _build(*args: str) -> tuple[float, str]:
    """Run build-offline.sh; its per-step timings are printed for the log."""
    t0 = time.monotonic()
    r = subprocess.run(["bash", str(BUILD), *args], capture_output=True, text=True, timeout=2700,
                       env={**os.environ, "PYTHON": os.environ.get("PYTHON", str(ROOT / ".venv" / "bin" / "python"))})
    took = time.monotonic() - t0
    assert r.returncode == 0, f"build-offline.sh {' '.join(args)} failed:\n{r.stdout[-3000:]}\n{r.stderr[-5000:]}"
    print(r.stdout, end="")
    return took, r.stdout


def _size_mb(tag: str) -> float:
    return int(_docker("image", "inspect", "-f", "{{.Size}}", tag)) / 1e6


class Service:
    """One container of the service image on the host network, bound to 127.0.0.1:port."""

    def __init__(self, volume: str, port: int) -> None:
        self.name = f"corridor-test-{uuid.uuid4().hex[:8]}"
        self.base = f"http://127.0.0.1:{port}"
        _docker("run", "-d", "--name", self.name, "--network", "host", "-v", f"{volume}:/data",
                "-e", "CORRIDOR_HOST=127.0.0.1", "-e", f"CORRIDOR_PORT={port}", "-e", f"CORRIDOR_API_TOKEN={TOKEN}",
                "-e", "CORRIDOR_WORKERS=2", TAG)

    def wait_health(self, timeout: float = 900) -> tuple[dict, float]:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            state = _docker("inspect", "-f", "{{.State.Status}}", self.name)
            assert state == "running", f"container {state}:\n{self.logs()}"
            try:
                r = httpx.get(self.base + "/health", timeout=3)
                if r.status_code == 200:
                    return r.json(), time.monotonic() - t0
            except httpx.HTTPError:
                pass
            time.sleep(0.5)
        raise AssertionError(f"no /health within {timeout} s:\n{self.logs()}")

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)

    def logs(self) -> str:
        r = subprocess.run(["docker", "logs", "--tail", "60", self.name], capture_output=True, text=True, timeout=30)
        return r.stdout + r.stderr

    def remove(self) -> None:
        _docker("rm", "-f", self.name, check=False)


def _wait_plan(c: httpx.Client, pid: str, timeout: float = 600) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        d = c.get(f"/plans/{pid}").json()
        if d["status"] in ("done", "failed", "cancelled"):
            return d
        time.sleep(0.5)
    raise AssertionError(f"plan {pid} still {d['status']} after {timeout} s")


@pytest.fixture(scope="module")
def service_image() -> str:
    """The service image, built once for the module (cold: debootstrap + wheelhouse + build;
    warm: the cached base tag and wheelhouse, Docker's layer cache)."""
    build_s, _ = _build("service", TAG)
    print(f"docker: service image {TAG} built in {build_s:.1f} s, {_size_mb(TAG):.0f} MB")
    return TAG


def test_service_image_builds_offline_serves_plans_and_keeps_them_across_containers(service_image):
    # nothing from the build leaks into the image: no wheelhouse, no source tree, no pip cache
    listing = _docker("run", "--rm", "--network", "none", "--entrypoint", "sh", TAG, "-c",
                      "find /src /wheels -type f 2>/dev/null | wc -l; find / -xdev -name 'open3d-*.whl' 2>/dev/null | wc -l; "
                      "corridor --help | head -1; id -un")
    files_in_src, wheels, usage, user = listing.splitlines()
    assert files_in_src == "0" and wheels == "0", listing  # no source tree, no wheelhouse (python's own bundled pip/setuptools wheels aside)
    assert usage.startswith("usage: corridor") and user == "corridor", listing  # runs as the unprivileged user

    volume = f"corridor-test-{uuid.uuid4().hex[:8]}"
    _docker("volume", "create", volume)
    port = free_port()
    svc = Service(volume, port)
    try:
        health, first_s = svc.wait_health()
        print(f"docker: first start /health after {first_s:.1f} s (builds the scene maps): {json.dumps(health)}")
        assert health["status"] == "ok" and health["backend"] == "local" and health["workers"] == 2, health
        with svc.client() as c:
            assert c.post("/plans", json={"map_id": "scene1"}, headers={"Authorization": "Bearer wrong"}).status_code == 401
            maps = {m["id"] for m in c.get("/maps").json()["maps"]}
            assert {"scene1", "scene2", "scene3"} <= maps, maps
            t0 = time.monotonic()
            r = c.post("/plans", json={"map_id": "scene1", "seed": 3})
            assert r.status_code in (200, 201, 202), r.text
            plan_id = r.json()["id"]
            before = _wait_plan(c, plan_id)
            assert before["status"] == "done", before
            print(f"docker: plan {plan_id} on scene1 done in {time.monotonic() - t0:.1f} s, "
                  f"cost {before['result']['cost']:.3f}, {len(before['result']['waypoints'])} waypoints")
        # the plan ran the kernels the image's build compiled: numba wrote no cache file anywhere
        # in the container since it started (/etc/hostname: written when the container is made)
        cached = _docker("exec", svc.name, "sh", "-c", "find /opt/corridor/numba-cache -name '*.nbi' | wc -l")
        compiled = _docker("exec", svc.name, "sh", "-c",
                           "find / -xdev \\( -name '*.nbi' -o -name '*.nbc' \\) -newer /etc/hostname 2>/dev/null; true")
        print(f"docker: {cached} kernel index files from the build; written by the container's plan: {compiled or 'none'}")
        assert int(cached) > 0, cached
        assert compiled == "", f"the container compiled kernels the image should have had:\n{compiled}"
        svc.remove()  # the container is gone; only the volume remains

        svc = Service(volume, port)
        health2, second_s = svc.wait_health()
        print(f"docker: new container on the same volume: /health after {second_s:.1f} s: {json.dumps(health2)}")
        assert health2["status"] == "ok", health2
        with svc.client() as c:
            after = c.get(f"/plans/{plan_id}").json()
            listed = [p["id"] for p in c.get("/plans").json()["plans"]]
        print(f"docker: after restart plan {after['id']} {after['status']}, cost {after['result']['cost']:.3f}")
        assert plan_id in listed
        assert after["status"] == "done" and after["result"]["waypoints"] == before["result"]["waypoints"]
        assert after["result"]["cost"] == before["result"]["cost"]
    finally:
        svc.remove()
        _docker("volume", "rm", "-f", volume, check=False)


PX4 = os.environ.get("CORRIDOR_PX4_SITL")


@pytest.mark.skipif(not PX4, reason="CORRIDOR_PX4_SITL does not name a PX4 build folder")
def test_px4_sitl_image_from_a_build_folder_speaks_mavlink_to_its_network_partner(service_image):
    """The compose arrangement: PX4 in its own container, the planner's image in the same network
    namespace (here one with loopback only, ``--network none``) hears PX4's API link on
    127.0.0.1:14540 and sees the SIH vehicle's home position."""
    build_s, _ = _build("px4", str(PX4), PX4_TAG)
    print(f"docker: PX4 SITL image {PX4_TAG} built in {build_s:.1f} s, {_size_mb(PX4_TAG):.0f} MB")
    name = f"corridor-px4-test-{uuid.uuid4().hex[:8]}"
    _docker("run", "-d", "--name", name, "--network", "none", PX4_TAG)
    try:
        probe = ("from pymavlink import mavutil\n"
                 "m = mavutil.mavlink_connection('udpin:0.0.0.0:14540')\n"
                 "hb = m.wait_heartbeat(timeout=90)\n"
                 "assert hb is not None, 'no heartbeat'\n"
                 "p = m.recv_match(type='GLOBAL_POSITION_INT', blocking=True, timeout=60)\n"
                 "assert p is not None, 'no position'\n"
                 "print(hb.autopilot, hb.type, p.lat / 1e7, p.lon / 1e7)\n")
        out = _docker("run", "--rm", "--network", f"container:{name}", "--entrypoint", "python", service_image, "-c", probe,
                      timeout=200)
        print(f"docker: PX4 container heartbeat: autopilot, type, lat, lon = {out}")
        autopilot, mav_type, lat, lon = out.split()
        assert int(autopilot) == 12 and int(mav_type) == 2  # MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR
        assert abs(float(lat) - 47.397742) < 1e-3 and abs(float(lon) - 8.545594) < 1e-3  # SIH's home
    finally:
        logs = subprocess.run(["docker", "logs", "--tail", "15", name], capture_output=True, text=True).stdout
        _docker("rm", "-f", name, check=False)
        print(logs)
