"""A two-node Ray cluster with token authentication, started the way the README says (``ray
start --head`` / ``ray start --address``, two raylets on this machine: one CPU on the head, two
on the second node), and ``corridor serve --backend ray --ray-address HEAD`` on it. The second
node's raylet is SIGKILLed while it runs two tasks of a plan (so at least one is a leg: the
plan's only other task is its lower bound): the leg runs again on the live node and the plan ends ``done``
with the same waypoints as the serial planner gives; ``/health`` says ``degraded`` with the
reason while the cluster has fewer CPUs than configured; the plan's ``workers`` name Ray node and
worker ids. Runs in a loopback-only network namespace (Ray binds the interface address it
detects): ``ss -ltn`` is printed there and every listening socket checked to be loopback."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from loopback_netns import assert_loopback_only, loopback_only

from service.testing import ServerProcess, free_port

pytestmark = pytest.mark.slow
pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")

RAY = str(Path(sys.executable).with_name("ray"))
# long enough legs that the kill lands while the second node runs one, on an idle or a loaded machine
PLAN = {"map_id": "scene2", "population": 40, "iterations": 150, "waypoints": 12, "seed": 7}


#: the head's GCS declares a node dead after 3 failed health checks 0.5 s apart (Ray's default:
#: 5 checks 3 s apart, ~15 s): the killed node's tasks are re-run and its CPUs leave the
#: cluster's view ~13 s sooner. What the server does about the loss is the same either way; a
#: live node answers a check within milliseconds, loaded or not (each check may take 10 s).
FAST_NODE_DEATH = {"RAY_health_check_period_ms": "500", "RAY_health_check_failure_threshold": "3"}


def _ray(env: dict, *args: str) -> str:
    r = subprocess.run([RAY, *args], env=env, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, f"ray {' '.join(args)} failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r.stdout + r.stderr


def _raylet(node_manager_port: int):
    """The raylet process of the node started with this node manager port."""
    for p in psutil.process_iter(["cmdline"]):
        cmd = p.info["cmdline"] or []
        if cmd and cmd[0].endswith("raylet") and f"--node_manager_port={node_manager_port}" in cmd:
            return p
    return None


def _node_id(raylet) -> str:
    arg = next(a for a in raylet.cmdline() if a.startswith("--node_id="))
    return arg.split("=", 1)[1]


def _tasks_running_on(raylet) -> int:
    """How many Ray workers of this raylet run one of our tasks (Ray titles them ``ray::_ray_task``)."""
    n = 0
    for c in raylet.children(recursive=True):
        try:
            n += "ray::_ray_task" in " ".join(c.cmdline())
        except psutil.NoSuchProcess:
            pass
    return n


@pytest.mark.timeout(900)
@loopback_only
def test_plan_survives_losing_a_ray_node_mid_plan():
    tmp = Path(tempfile.mkdtemp(prefix="rc-"))  # short: Ray's socket paths live under it
    try:
        _plan_through_a_node_loss(tmp)
    finally:
        _stop_ray()
        shutil.rmtree(tmp, ignore_errors=True)


def _stop_ray() -> None:
    """SIGKILL the cluster's processes, as ``ray stop --force`` does, before the test's folder
    goes (the namespace would end them when the test ends, but they write logs there till then):
    every process of this PID namespace but this test and its parents is the cluster's (the
    server is stopped already). ``ray stop --force`` took 3 s here, most of it the ray CLI's start."""
    me = psutil.Process()
    keep = {me.pid, *(p.pid for p in me.parents())}
    cluster = [p for p in psutil.process_iter() if p.pid not in keep]
    for p in cluster:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass
    psutil.wait_procs(cluster, timeout=10)  # the namespace's init (sh) reaps them


def _plan_through_a_node_loss(tmp: Path) -> None:
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "token",
           "RAY_AUTH_TOKEN_PATH": str(tmp / "auth_token"), **FAST_NODE_DEATH}
    # the README's procedure: a token made once on the head (in its ~/.ray), the same file on
    # every node and for the server
    (tmp / "home").mkdir()
    _ray({**env, "HOME": str(tmp / "home"), "RAY_AUTH_TOKEN_PATH": ""}, "get-auth-token", "--generate")
    shutil.copy(tmp / "home" / ".ray" / "auth_token", tmp / "auth_token")
    head_port, node2_port = free_port(), free_port()
    head = f"127.0.0.1:{head_port}"
    _ray(env, "start", "--head", f"--port={head_port}", "--num-cpus=1", "--include-dashboard=false",
         "--node-ip-address=127.0.0.1", f"--temp-dir={tmp}/ray", "--disable-usage-stats")
    _ray(env, "start", f"--address={head}", "--num-cpus=2", f"--node-manager-port={node2_port}",
         "--node-ip-address=127.0.0.1")
    raylet2 = _raylet(node2_port)
    assert raylet2 is not None, "the second node's raylet is not running"
    node2 = _node_id(raylet2)
    head_node = _node_id(next(p for p in psutil.process_iter(["cmdline"]) if (p.info["cmdline"] or [""])[0].endswith("raylet")
                              and p.pid != raylet2.pid))

    with ServerProcess(tmp / "data", workers=3, backend="ray", env=env,
                       extra_args=["--ray-address", head]) as s, s.client(headers=s.auth) as c:
        h = c.get("/health").json()
        print("health before:", h)
        assert h["status"] == "ok" and h["backend"] == "ray" and h["workers"] == 3, h
        print("ss -ltn with the cluster and the server up:\n" + assert_loopback_only())

        pid = c.post("/plans", json=PLAN).json()["id"]
        t0 = time.monotonic()
        while _tasks_running_on(raylet2) < 2:  # wait until the second node runs a leg for sure
            assert time.monotonic() - t0 < 300, "the second node never ran two tasks at once"
            assert c.get(f"/plans/{pid}").json()["status"] in ("queued", "running")
            time.sleep(0.05)
        progress = c.get(f"/plans/{pid}").json()["progress"]
        raylet2.send_signal(signal.SIGKILL)
        print(f"killed the second node's raylet (node {node2}) while it ran two tasks; plan progress {progress:.2f}")

        d = s.wait_plan(pid, timeout=600)
        assert d["status"] == "done", d
        assert d["attempts"] == 1, d  # the lost leg ran again; the plan as a whole did not
        log = s.log()
        reruns = [ln for ln in log.splitlines() if "running it again" in ln]
        print("server log:", *reruns, sep="\n  ")
        assert any(f"plan {pid}: leg" in ln for ln in reruns), log  # a leg, not only the lower bound
        assert all("run 2 of 3" in ln or "run 3 of 3" in ln for ln in reruns), log
        # the plan's workers: "node id/worker id" of the legs that finished; they ran on live nodes
        workers = d["workers"]
        print("workers:", workers)
        assert workers and all(isinstance(w, str) and len(w.split("/")) == 2 for w in workers), workers
        assert {w.split("/")[0] for w in workers} <= {head_node, node2} and any(w.startswith(head_node) for w in workers)
        # Ray's resource view drops the dead node's CPUs some seconds after the tasks there fail:
        # a plan that ends soon after the loss (its join is a short Ray task) can be done first
        t1 = time.monotonic()
        while (h2 := c.get("/health").json())["status"] != "degraded" and time.monotonic() - t1 < 90:
            time.sleep(0.5)
        print(f"health after ({time.monotonic() - t1:.1f} s after the plan ended):", h2)
        assert h2["status"] == "degraded" and h2["workers"] == 1, h2
        assert "1 CPU(s), 3 configured" in h2["problem"] and node2 in h2["problem"], h2

        # the re-run leg gives what it would have: the plan equals the serial planner's, bit for bit
        from mapping import Map
        from planner import plan_route
        from service.plan_runner import build_problem
        from service.schemas import PlanSpec

        spec = PlanSpec.model_validate(d["request"])
        serial = plan_route(build_problem(spec, Map.load(tmp / "data" / "maps" / "scene2.npz")),
                            algorithm=spec.algorithm, population=PLAN["population"],
                            iterations=PLAN["iterations"], seed=PLAN["seed"], lower_bound=False)
        assert d["result"]["waypoints"] == serial.to_json()["waypoints"]
        print("ss -ltn after the node loss:\n" + assert_loopback_only())
