"""Each step of a plan once, through a real ``corridor serve`` (issue 17, item 4): the request is
stored as a typed spec and read back as one, the job's result carries its lower bound, clearance
and reference paths itself, and ``GET /plans/{id}/reference`` serves what the job stored, also
after the service restarted on the same data folder."""
from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest

from service.schemas import PlanSpec
from service.testing import ServerProcess

pytestmark = pytest.mark.slow

PLAN = {"map_id": "scene1", "population": 16, "iterations": 8, "waypoints": 6, "seed": 3}


def _stored_row(data_dir, plan_id: str) -> tuple[dict, dict]:
    """(request, result) as the store holds them on disk."""
    with sqlite3.connect(data_dir / "corridor.db") as db:
        req, res = db.execute("SELECT request, result FROM plans WHERE id = ?", (plan_id,)).fetchone()
    return json.loads(req), json.loads(res)


def test_reference_is_the_stored_one_before_and_after_a_restart(tmp_path):
    data = tmp_path / "data"
    with ServerProcess(data, workers=1, env={"CORRIDOR_SCENES": '["scene1"]'}) as srv, srv.client() as c:
        r = c.post("/plans", json=PLAN)
        assert r.status_code == 202, r.text
        pid = r.json()["id"]
        done = srv.wait_plan(pid, timeout=300)
        assert done["status"] == "done", done
        ref = c.get(f"/plans/{pid}/reference")
        assert ref.status_code == 200, ref.text
        ref = ref.json()
    request, result = _stored_row(data, pid)

    # the request is stored as the spec the job ran, every default decided; GET returns the same
    spec = PlanSpec.model_validate(request)
    assert spec.map_id == "scene1" and spec.scene == "scene1" and len(spec.fixed_points) >= 2
    assert spec.required_clearance == pytest.approx(spec.uav_radius + 0.25)
    assert PlanSpec.model_validate(done["request"]) == spec
    # the stored result carries what the job computed: lower bound (= the references' lengths),
    # clearance, and the reference paths /reference serves
    legs = result["reference"]
    assert len(legs) == len(spec.fixed_points) - 1
    assert result["lower_bound"] == pytest.approx(sum(lg["length"] for lg in legs))
    assert result["min_clearance"] == result["breakdown"]["min_clearance"] > spec.uav_radius
    for served, stored in zip(ref["legs"], legs, strict=True):
        assert np.allclose(served["path"], stored["path"], atol=6e-4) and served["length"] == stored["length"]
    assert ref["length"] == pytest.approx(result["lower_bound"])

    # mark the stored reference (the server is stopped): a service that searched the paths again
    # would not serve the mark
    result["reference"][0]["path"][1] = [v + 0.5 for v in result["reference"][0]["path"][1]]
    result["reference"][0]["note"] = "marked by the test"
    with sqlite3.connect(data / "corridor.db") as db:
        db.execute("UPDATE plans SET result = ? WHERE id = ?", (json.dumps(result), pid))

    with ServerProcess(data, workers=1, env={"CORRIDOR_SCENES": '["scene1"]'}) as srv, srv.client() as c:
        after = c.get(f"/plans/{pid}/reference")
        assert after.status_code == 200, after.text
        after = after.json()
        again = c.get(f"/plans/{pid}").json()
    assert after["legs"][0]["note"] == "marked by the test"
    assert np.allclose(after["legs"][0]["path"][1], result["reference"][0]["path"][1], atol=6e-4)
    assert [lg["path"] for lg in after["legs"][1:]] == [lg["path"] for lg in ref["legs"][1:]]
    assert PlanSpec.model_validate(again["request"]) == spec
    assert again["result"]["lower_bound"] == result["lower_bound"]
