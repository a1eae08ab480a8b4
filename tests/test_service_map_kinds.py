"""Every map kind end to end through the REST service (a real ``corridor serve`` process): plan ->
the mission as .plan and WPL -> POST /flights on the built-in vehicle -> the tracking report with
the flown clearance -> POST /replays of the flight's tlog -> the stored reference paths.

The kinds: a dense scene (``scene1``), a sparse scene (an L-shaped corridor of 150 m and 110 m
whose bounding box is too large for a dense grid, so ``mapping.scenes`` stores it as a
``SparseMap``, like ``corridor1km``) and an uploaded scan (a PLY point cloud). Every scene in
``CORRIDOR_SCENES_DIR`` is offered without ``CORRIDOR_SCENES`` being set."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from service.testing import ServerProcess
from tests.test_map_kinds_end_to_end import END, POINT, START, corridor_cloud, write_ply

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent

LBEND = """name: lbend_sparse
description: an L-shaped corridor, 150 m east and 110 m north, 3 m wide, 3.5 m high (a sparse map)
resolution: 0.1
safety_distance: 0.5
uav_radius: 0.25
start: [2.0, 1.5, 1.5]
inspection_points:
  - [140.0, 1.5, 1.5]
  - [148.5, 20.0, 1.5]
end: [148.5, 100.0, 1.5]
geometry:
  seed: 4
  point_spacing: 0.05
  noise_std: 0.01
  rooms:
    - {min: [0.0, 0.0, 0.0], max: [150.0, 3.0, 3.5]}
    - {min: [147.0, 0.0, 0.0], max: [150.0, 110.0, 3.5]}
  obstacles:
    - {type: box, min: [60.0, 2.55, 0.0], max: [60.1, 3.0, 3.5]}
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    scenes = tmp_path_factory.mktemp("scenes")
    shutil.copytree(ROOT / "missions" / "scenes" / "scene1", scenes / "scene1")
    (scenes / "lbend_sparse").mkdir()
    (scenes / "lbend_sparse" / "scene.yaml").write_text(LBEND)
    with ServerProcess(tmp_path_factory.mktemp("serve-kinds"), workers=2,
                       env={"CORRIDOR_SIM_SPEEDUP": "20", "CORRIDOR_SCENES_DIR": str(scenes),
                            "CORRIDOR_SCENES": None}) as s:  # the product's default: every scene
        yield s


def plan_request(kind: str, server, tmp_path: Path) -> dict:
    base = {"population": 20, "iterations": 20, "waypoints": 8, "seed": 1}
    if kind == "dense":
        return {"map_id": "scene1", **base}
    if kind == "sparse":
        return {"map_id": "lbend_sparse", **base}
    ply = write_ply(tmp_path / "tunnel.ply", corridor_cloud())
    with server.client(headers=server.auth) as c:
        r = c.post("/maps", files={"file": ("tunnel.ply", ply.read_bytes())}, data={"resolution": "0.1"})
        assert r.status_code == 201, r.text
        return {"map_id": r.json()["id"], "start": START, "inspection_points": [POINT], "end": END, **base}


@pytest.mark.parametrize("kind", ["dense", "sparse", "uploaded"])
def test_plan_mission_fly_report_replay_through_the_api(kind, server, tmp_path):
    with server.client(headers=server.auth) as c:
        maps = {m["id"] for m in c.get("/maps").json()["maps"]}
        assert {"scene1", "lbend_sparse"} <= maps  # every scene offered by default
        r = c.post("/plans", json=plan_request(kind, server, tmp_path))
        assert r.status_code == 202, r.text
        plan = server.wait_plan(r.json()["id"], timeout=600)
        assert plan["status"] == "done", plan
        res = plan["result"]
        assert res["breakdown"]["feasible"] and all(leg["feasible"] for leg in res["legs"]), res["legs"]
        assert res["lower_bound"] is not None and res["min_clearance"] >= res["uav_radius"]

        ref = c.get(f"/plans/{plan['id']}/reference")
        assert ref.status_code == 200, ref.text
        assert [lg["length"] for lg in ref.json()["legs"]] == [r["length"] for r in res["reference"]]
        assert ref.json()["length"] == pytest.approx(res["lower_bound"])

        qgc = c.get(f"/plans/{plan['id']}/mission", params={"format": "plan"})
        assert qgc.status_code == 200, qgc.text
        assert qgc.json()["fileType"] == "Plan"
        wpl = c.get(f"/plans/{plan['id']}/mission", params={"format": "wpl"})
        assert wpl.status_code == 200 and wpl.text.startswith("QGC WPL 110"), wpl.text[:200]

        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"})
        assert r.status_code == 202, r.text
        f = server.wait_flight(r.json()["id"], timeout=600)
        assert f["status"] == "done", {k: f.get(k) for k in ("status", "error", "detail")} | {
            "end": (f.get("report") or {}).get("end")}
        rep = f["report"]
        assert rep["completed"] and rep["inspection_points_reached"], rep.get("end")
        assert rep["clearance"] is not None and rep["clearance"]["min_m"] >= res["uav_radius"], rep["clearance"]

        tlog = c.get(f"/flights/{f['id']}/tlog")
        assert tlog.status_code == 200
        rp = c.post("/replays", files={"tlog": ("flight.tlog", tlog.content)}, data={"plan_id": plan["id"]})
        assert rp.status_code == 201, rp.text
        again = rp.json()["report"]
        assert again["clearance"]["min_m"] == pytest.approx(rep["clearance"]["min_m"], abs=0.05)
