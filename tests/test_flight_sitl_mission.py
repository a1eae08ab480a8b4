"""The SITL mission test of the default run: plan scene 1 (small planner budget), fly it on the
built-in vehicle through MAVSDK with speed-up and the default corridor profile, noise off, and
check the issue's targets on the tracking report and the files ``fly_plan`` writes."""
from __future__ import annotations

import json

import numpy as np
import pytest

from flight.profile import Profile
from flight.run import TARGET_MAX_XTE_M, TARGET_RMS_XTE_M, fly_plan
from flight.track import Track
from flight.vehicles import VehicleSpec

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights


@pytest.fixture(scope="module")
def scene1_flight(tmp_path_factory):
    from mapping import load_scene
    from planner import RouteProblem, plan_route

    sc = load_scene("scene1")
    problem = RouteProblem(sc.map, sc.fixed_points, n_waypoints=8, safety_distance=sc.safety_distance,
                           uav_radius=sc.uav_radius, name=sc.name, scene=sc.name)
    plan = plan_route(problem, population=30, iterations=30, seed=0, lower_bound=False).to_json()
    out = tmp_path_factory.mktemp("fly_scene1")
    rep = fly_plan(plan, VehicleSpec(speedup=20.0), Profile(), out, corridor_map=sc.map)
    return plan, rep, out, sc


@pytest.mark.slow
def test_scene1_meets_the_targets(scene1_flight):
    plan, rep, out, sc = scene1_flight
    assert rep["inspection_points_reached"], rep["inspection_points_missed"]
    assert rep["cross_track"]["max_m"] <= TARGET_MAX_XTE_M and rep["cross_track"]["rms_m"] <= TARGET_RMS_XTE_M
    # the built-in vehicle's ground is flat at home altitude like SIH's: scene 1 descends 3 m below
    # its start, so home is anchored on the lowest floor and the takeoff climbs to the start
    assert rep["anchor"]["mode"] == "lowest-floor" and rep["anchor"]["home_z"] < rep["anchor"]["start_floor_z"] - 2.5
    assert rep["completed"] and rep["end"] == "mission complete"
    cl = rep["clearance"]
    assert cl["uav_radius_m"] == pytest.approx(sc.uav_radius)
    assert cl["min_m"] > sc.uav_radius
    assert rep["targets"]["all_met"]
    # every fixed point of the plan (start, inspection points, end) was within its acceptance radius
    fixed = [w for w in rep["waypoints"] if w["kind"] in ("start", "inspection", "end")]
    assert len(fixed) == len(sc.fixed_points)
    assert all(w["within_acceptance"] for w in fixed)


def test_scene1_files_are_written_and_consistent(scene1_flight):
    from pymavlink import mavutil

    plan, rep, out, sc = scene1_flight
    for name in ("report.json", "track.csv", "flight.tlog", "mission.plan", "report.png", "mission_items.json"):
        assert (out / name).stat().st_size > 100, name
    saved = json.loads((out / "report.json").read_text())
    assert saved["cross_track"]["max_m"] == pytest.approx(rep["cross_track"]["max_m"])
    tr = Track.from_csv(out / "track.csv")
    air = tr.airborne()
    assert np.median(np.diff(tr.t[air])) <= 0.1
    assert tr.phase[-1] == "disarmed"
    # the vehicle flew the whole corridor: it ended near the plan's end point (map frame)
    assert rep["flown_length_m"] > 0.9 * rep["planned_length_m"]
    # the tlog holds the same flight: pymavlink sees the mission items reached
    m = mavutil.mavlink_connection(str(out / "flight.tlog"))
    seqs = set()
    while True:
        msg = m.recv_match(type="MISSION_ITEM_REACHED")
        if msg is None:
            break
        seqs.add(msg.seq)
    assert max(seqs) == len(json.loads((out / "mission_items.json").read_text())["items"]) - 1
    # the PX4 parameters of the profile were set on the vehicle and read back
    assert rep["flight"]["params_set"]["NAV_MC_ALT_RAD"] == pytest.approx(Profile().altitude_acceptance_m)
