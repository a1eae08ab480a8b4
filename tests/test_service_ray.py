"""The same plan job through the Ray backend (a local Ray started by ``corridor serve
--backend ray``): it runs to the end with the same result as the local pool gives, and a
cancelled Ray plan stops. Runs in a loopback-only network namespace (``loopback_netns``: Ray
binds the interface address it detects), where ``ss -ltn`` is printed and checked."""
from __future__ import annotations

import pytest
from loopback_netns import assert_loopback_only, loopback_only

from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

pytest.importorskip("ray")

SMALL = {"map_id": "scene2", "population": 16, "iterations": 10, "waypoints": 8, "seed": 5}


@pytest.mark.slow
@loopback_only
def test_plan_through_ray(tmp_path):
    with ServerProcess(tmp_path / "data", workers=2, backend="ray",
                       env={"RAY_USAGE_STATS_ENABLED": "0", "CORRIDOR_MAX_BUDGET": "50000000"}) as s, \
            s.client(headers=s.auth) as c:
        h = c.get("/health").json()
        assert h["backend"] == "ray" and h["workers"] == 2 and h["status"] == "ok", h
        print("ss -ltn with the server and its local Ray up:\n" + assert_loopback_only())
        d = s.wait_plan(c.post("/plans", json=SMALL).json()["id"], timeout=180)
        assert d["status"] == "done", d
        res = d["result"]
        assert res["lower_bound"] is not None and res["lower_bound"] > 0  # computed as a Ray task too
        assert res["evaluations"] == (len(res["fixed_index"]) - 1) * 16 * 10
        # Ray legs are seeded like local ones: the plan equals the serial planner's, bit for bit
        from mapping import Map
        from planner import plan_route
        from service.plan_runner import build_problem
        from service.schemas import PlanSpec

        spec = PlanSpec.model_validate(d["request"])
        serial = plan_route(build_problem(spec, Map.load(tmp_path / "data" / "maps" / "scene2.npz")),
                            algorithm=spec.algorithm, population=16, iterations=10, seed=5, lower_bound=False)
        assert res["waypoints"] == serial.to_json()["waypoints"]
        assert d["workers"] and all(len(w.split("/")) == 2 for w in d["workers"]), d["workers"]  # node id/worker id
        # cancelling a running Ray plan stops it
        pid = c.post("/plans", json={**SMALL, "population": 100, "iterations": 5000, "waypoints": 20}).json()["id"]
        s.wait_plan(pid, until=("running",), timeout=60)
        assert c.delete(f"/plans/{pid}").status_code == 200
        assert s.wait_plan(pid, timeout=60)["status"] == "cancelled"
