"""Issue #15 item 0, the flight side: on a scan-like tunnel (a curved round section, noise, holes,
dust, a duct hanging on the inside of the bend that the shortest path brushes), a plan made for
flight keeps UAV radius + tracking margin; a plan that keeps less is refused (CLI exit 3, HTTP
409 with the places) unless the operator accepts those places, and then flies with the
accepted places in its report. The figures the refusal and the warning print are the plan's."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from flight.clearance_gate import LowClearanceRefused
from flight.profile import Profile
from flight.run import fly_plan
from flight.vehicles import VehicleSpec
from mapping import Map
from mapping.scan_corridors import make_scan_corridor
from planner import RouteProblem, plan_route
from planner.safety import low_clearance_places, min_clearance
from service.testing import ServerProcess

pytestmark = pytest.mark.slow  # plans on a 0.7 M-voxel scan, flights, a server

R = 0.25
REQUIRED = R + Profile().tracking_margin_m


@pytest.fixture(scope="module")
def tunnel(tmp_path_factory):
    d = tmp_path_factory.mktemp("gate")
    c = make_scan_corridor("bent-round", seed=21)
    ply = c.save_ply(d / "bent.ply")
    m = Map.from_file(ply)

    def plan(l, required):
        pr = RouteProblem(m, c.fixed_points, n_waypoints=8, safety_distance=l, uav_radius=R,
                          required_clearance=required, name="bent")
        return pr.map, plan_route(pr, "gspsode", population=20, iterations=30, seed=1)

    mission_map, brushing = plan(R, None)  # the plan: only the UAV radius is hard
    _, for_flight = plan(0.5, REQUIRED)
    path = d / "path.json"
    path.write_text(json.dumps(brushing.to_json()))
    return {"dir": d, "corridor": c, "ply": ply, "map": m, "mission_map": mission_map, "brushing": brushing,
            "for_flight": for_flight, "path": path}


def _fly_cli(tunnel, *extra):
    return subprocess.run([sys.executable, "-m", "cli.main", "fly", str(tunnel["path"]), "--map", str(tunnel["ply"]),
                           "--speedup", "40", "--json", "--out", str(tunnel["dir"] / "fly"), *extra],
                          capture_output=True, text=True, timeout=600)


def test_a_plan_for_flight_keeps_radius_plus_margin_the_brushing_one_does_not(tunnel):
    mm = tunnel["mission_map"]
    assert min_clearance(mm, tunnel["for_flight"].path) >= REQUIRED - 1e-6
    assert low_clearance_places(mm, tunnel["for_flight"].path, REQUIRED) == []
    brushing = low_clearance_places(mm, tunnel["brushing"].path, REQUIRED)
    assert brushing and min(p.clearance_m for p in brushing) < REQUIRED
    assert not any(p.narrow for p in brushing)  # the tunnel had the room


def test_cli_refuses_with_exit_3_and_the_places(tunnel):
    r = _fly_cli(tunnel)
    assert r.returncode == 3, r.stderr
    out = json.loads(r.stdout)
    expected = low_clearance_places(tunnel["mission_map"], tunnel["brushing"].path, REQUIRED,
                                    fixed_points=tunnel["corridor"].fixed_points)
    assert [p["segment"] for p in out["refused_places"]] == [p.segment for p in expected]
    assert out["required_m"] == pytest.approx(REQUIRED)
    # the refusal's figure is the plan's reported clearance (one definition)
    assert out["min_clearance_m"] == pytest.approx(tunnel["brushing"].breakdown["min_clearance"], abs=1e-6)
    assert not (tunnel["dir"] / "fly" / "flight.tlog").exists()  # nothing was flown
    # accepting some places is not accepting all
    first = out["refused_places"][0]["segment"]
    r = _fly_cli(tunnel, "--accept-places", str(first))
    assert r.returncode == 3
    assert first not in [p["segment"] for p in json.loads(r.stdout)["refused_places"]]


def test_cli_flies_the_accepted_places_and_reports_them(tunnel):
    r = _fly_cli(tunnel, "--accept-places", "all")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    chk = rep["clearance_check"]
    assert chk["refused_places"] == [] and len(chk["accepted_places"]) == len(chk["places"]) > 0
    assert rep["completed"]
    # the warning quotes the plan's own lowest clearance
    plan_min = tunnel["brushing"].breakdown["min_clearance"]
    assert f"plan's lowest clearance {plan_min:.2f} m" in rep["warnings"][0]


def test_a_plan_that_keeps_the_margin_flies_without_acceptance(tunnel):
    rep = fly_plan(tunnel["for_flight"].to_json(), VehicleSpec(speedup=40), Profile(), tunnel["dir"] / "ok", corridor_map=tunnel["map"])
    assert rep["completed"] and rep["clearance_check"]["places"] == [] and rep["warnings"] == []


def test_a_profile_cannot_lower_the_margin():
    from flight.profile import ProfileError

    with pytest.raises(ProfileError):
        Profile.from_json({"tracking_margin_m": 0.0})


def test_fly_plan_refuses_before_any_vehicle(tunnel):
    with pytest.raises(LowClearanceRefused) as exc:
        fly_plan(tunnel["brushing"].to_json(), VehicleSpec("udpin://127.0.0.1:1"), Profile(), tunnel["dir"] / "no", corridor_map=tunnel["map"])
    assert "accept_places" in str(exc.value)


def test_http_409_with_the_places_then_flies_when_accepted(tunnel):
    c = tunnel["corridor"]
    # the built-in vehicle at the CLI tests' speed-up: what is asserted is the refusal and the
    # accepted places in the report, not real-time flying (at speed-up 1 the flight was 40 s)
    with ServerProcess(tunnel["dir"] / "srv", workers=1, env={"CORRIDOR_SIM_SPEEDUP": "40"}) as s, \
            s.client(timeout=300) as http:
        r = http.post("/maps", files={"file": ("bent.ply", tunnel["ply"].read_bytes())}, data={"resolution": "0.1"})
        assert r.status_code == 201, r.text
        assert r.json()["dust_points_removed"] >= 0.9 * len(c.dust)
        body = {"map_id": r.json()["id"], "start": c.start.tolist(), "inspection_points": c.inspection_points.tolist(),
                "end": c.end.tolist(), "population": 20, "iterations": 30, "waypoints": 8, "seed": 1,
                "safety_distance": R, "uav_radius": R}
        # the service's default plan is made for flight: it keeps UAV radius + tracking margin
        # where the tunnel has room, so flying it needs no acceptance
        r = http.post("/plans", json=body)
        assert r.status_code in (200, 201, 202), r.text
        kept = s.wait_plan(r.json()["id"], timeout=600)
        assert kept["status"] == "done", kept
        assert kept["result"]["required_clearance"] == pytest.approx(REQUIRED)
        assert kept["result"]["breakdown"]["min_clearance"] >= REQUIRED - 1e-6 and not kept["result"]["low_clearance"]
        # the paper's cost alone (what the operator got) plans onto the UAV radius
        r = http.post("/plans", json={**body, "required_clearance": "none"})
        assert r.status_code in (200, 201, 202), r.text
        plan = s.wait_plan(r.json()["id"], timeout=600)
        assert plan["status"] == "done", plan
        r = http.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim"})
        assert r.status_code == 409, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        p = r.json()
        assert p["places"] and "accept_places" in p["detail"]
        assert set(p["places"][0]) == {"segment", "start", "end", "clearance_m", "required_m", "narrow"}
        assert all(q["clearance_m"] < q["required_m"] == pytest.approx(REQUIRED) for q in p["places"])
        segs = [q["segment"] for q in p["places"]]
        r = http.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim", "accept_places": segs[:-1]})
        assert r.status_code == 409 and [q["segment"] for q in r.json()["places"]] == segs[-1:]
        r = http.post("/flights", json={"plan_id": plan["id"], "vehicle": "sim", "accept_places": segs})
        assert r.status_code == 202, r.text
        f = s.wait_flight(r.json()["id"], timeout=600)
        assert f["status"] == "done", f.get("error")
        accepted = [q["segment"] for q in f["report"]["clearance_check"]["accepted_places"]]
        assert accepted == segs
        assert np.isclose(f["report"]["clearance_check"]["min_clearance_m"], min(q["clearance_m"] for q in p["places"]))
