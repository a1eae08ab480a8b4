"""A GPS-denied flight on drifting odometry is refused where its drift could take it into an
obstacle (issue 16's drift option against issue 15's refusal): scene 1 flown on 1 %-per-100 m
odometry met every target on its estimate and touched a wall in truth. The clearance gate adds
the drift's 95 % horizontal radius at the end of the path to UAV radius + tracking margin; map
localisation (no drift) and GPS add nothing. Through fly_plan (before any vehicle) and POST
/flights (409 with the margin)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from flight.clearance_gate import HORIZONTAL_95_SIGMAS, LowClearanceRefused, localisation_margin
from flight.mission import PlannedPath
from flight.odometry_model import OdometryErrorModel
from flight.plan_map import plan_map
from flight.profile import Profile
from flight.run import clearance_check, fly_plan
from flight.vehicles import VehicleSpec
from service.testing import ServerProcess

ROOT = Path(__file__).resolve().parents[1]
# scene 1 as `corridor fly` planned it for PX4 (UAV radius + tracking margin kept everywhere)
SCENE1 = ROOT / "missions/flights/px4-sih/corridor/scene1-seed0/path.json"


@pytest.fixture(scope="module")
def scene1():
    plan = json.loads(SCENE1.read_text())
    return plan, plan_map(None, plan)


def test_the_margin_is_the_drifts_95_percent_radius_after_the_path():
    line = [[0.0, 0.0, 1.0], [60.0, 0.0, 1.0], [60.0, 40.0, 1.0]]      # 100 m
    drift = OdometryErrorModel.preset("odometry")                         # 1 % per 100 m
    assert localisation_margin(drift, line) == pytest.approx(HORIZONTAL_95_SIGMAS * 0.01 * math.sqrt(100 * 100 / 3), abs=1e-3)
    assert 1.3 < localisation_margin(drift, line) < 1.5
    assert localisation_margin(OdometryErrorModel(), line) == 0.0       # map localisation: bounded, no drift
    assert localisation_margin(None, line) == 0.0                        # GPS
    # four times the path, twice the drift radius (a random walk)
    long = [[0.0, 0.0, 1.0], [400.0, 0.0, 1.0]]
    assert localisation_margin(drift, long) == pytest.approx(2 * localisation_margin(drift, line), abs=2e-3)


def test_scene1_passes_on_map_localisation_and_is_refused_on_drifting_odometry(scene1, tmp_path):
    plan, m = scene1
    path = PlannedPath.from_json(plan)
    on_map = clearance_check(path, plan, m, Profile(), (), OdometryErrorModel())
    assert on_map.refused == [] and on_map.localisation_margin_m == 0.0
    drifting = clearance_check(path, plan, m, Profile(), (), OdometryErrorModel.preset("odometry"))
    assert drifting.localisation_margin_m > 1.0
    assert drifting.required_m == pytest.approx(on_map.required_m + drifting.localisation_margin_m)
    assert drifting.refused and all(p.clearance_m < drifting.required_m for p in drifting.refused)
    # fly_plan refuses before it opens a vehicle (no PX4 build is needed to be refused)
    with pytest.raises(LowClearanceRefused, match="drift over the path") as exc:
        fly_plan(plan, VehicleSpec("px4-sitl", gps="off", odometry=OdometryErrorModel.preset("odometry"),
                                 px4_sitl=str(tmp_path / "no-px4-here")), Profile(), tmp_path, corridor_map=m)
    assert exc.value.check.as_dict()["localisation_margin_m"] == drifting.localisation_margin_m
    assert not (tmp_path / "flight.tlog").exists()


@pytest.mark.slow
def test_post_flights_answers_409_with_the_drift_margin(tmp_path):
    drift = {"drift_pct": 1.0, "bias_sigma_m": 0.0, "bias_max_m": 0.0}
    # a px4-sitl vehicle is offered (the setting names a folder); the refusal comes before any PX4 starts
    with ServerProcess(tmp_path / "data", workers=1, env={"CORRIDOR_PX4_SITL": str(tmp_path / "px4")}) as srv, \
            srv.client(headers=srv.auth) as c:
        r = c.post("/plans", json={"map_id": "scene1", "population": 10, "iterations": 5, "seed": 0})
        plan = srv.wait_plan(r.json()["id"], timeout=180)
        assert plan["status"] == "done", plan
        r = c.post("/flights", json={"plan_id": plan["id"], "vehicle": "px4-sitl", "gps": "off", "odometry": drift})
        assert r.status_code == 409, r.text
        body = r.json()
        assert body["localisation_margin_m"] > 1.0 and body["places"], body
        assert "drift over the path" in body["detail"] and body["required_m"] > 1.5, body
        assert c.get("/flights", params={"plan_id": plan["id"]}).json()["flights"] == []
