"""What real PX4 SITL SIH does that broke flights, reproduced on the built-in vehicle so CI
without PX4 still catches it: mission mode refused while PX4 validates a new upload, a flat
ground at home altitude (scene 1 descends below its start), MIS_TAKEOFF_ALT; and the product's
answers: the start waits for mission mode, missions anchored on the lowest floor, stall
detection, a stop request that lands and reports, fewer waypoints where the path is straight."""
from __future__ import annotations

import asyncio
import threading

import numpy as np
import pytest
from test_flight_client_failures import HOME, short_mission

from flight.client import FlightSession, Timeouts
from flight.errors import FlightStalled, MissionError, MissionStartRefused
from flight.mission import MIN_HEIGHT_ABOVE_FLAT_GROUND_M, build_mission, floor_below
from flight.profile import Profile
from flight.run import fly_plan
from flight.sim import launch_vehicle
from flight.simplify import simplify_waypoints
from flight.vehicles import VehicleSpec

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights


def _plan(sc, seed=0):
    from planner import RouteProblem, plan_route

    problem = RouteProblem(sc.map, sc.fixed_points, n_waypoints=8, safety_distance=sc.safety_distance,
                           uav_radius=sc.uav_radius, name=sc.name, scene=sc.name)
    return plan_route(problem, population=30, iterations=30, seed=seed, lower_bound=False).to_json()


@pytest.fixture(scope="module")
def scene1():
    from mapping import load_scene

    sc = load_scene("scene1")
    return sc, _plan(sc)


async def _start_right_after_upload(url: str) -> None:
    s = FlightSession(url, Timeouts(connect=10.0), None, False, None)
    try:
        await s.connect()
        await s.wait_until_healthy()
        await s.read_home()
        s.use_items(short_mission())
        await s.upload_mission(short_mission())
        await s.start_mission(budget_s=0.0)      # one attempt, at once: what the old client did
    finally:
        await s.close()


@pytest.mark.slow
def test_mission_mode_right_after_an_upload_is_refused_with_the_vehicles_reason():
    with launch_vehicle(speedup=1.0, home=HOME) as v:
        with pytest.raises(MissionStartRefused, match="Switching to Mission is currently not available"):
            asyncio.run(_start_right_after_upload(v.url))


@pytest.mark.slow
def test_the_client_waits_for_mission_mode_then_flies():
    from flight.client import fly_mission

    with launch_vehicle(speedup=2.0, home=HOME) as v:
        res = fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0))
    assert res.meta["events"]["mission_mode_attempts"] >= 2      # refused at first, then accepted
    assert {2, 3} <= set(res.reached) and not res.aborted
    assert any("not available" in s for _, _, s in res.statustexts)


@pytest.mark.slow
def test_the_takeoff_altitude_is_sent_as_mis_takeoff_alt(scene1, tmp_path):
    sc, plan = scene1
    rep = fly_plan(plan, VehicleSpec(speedup=40.0), Profile(), tmp_path, corridor_map=sc.map)
    assert rep["completed"] and rep["inspection_points_reached"]
    assert rep["flight"]["params_set"]["MIS_TAKEOFF_ALT"] == pytest.approx(rep["mission"]["takeoff_alt_m"], abs=1e-3)


@pytest.mark.slow
def test_scene1_anchored_on_the_start_floor_stalls_on_a_flat_ground_and_says_so(scene1, tmp_path):
    """What PX4 SIH did with the old anchoring: the vehicle sat on its ground at home altitude
    below the lower corridor and never reached the item; now the stall ends the flight."""
    sc, plan = scene1
    prof = Profile(stall_s=10.0)
    with pytest.raises(FlightStalled, match="no progress towards mission item") as err:
        fly_plan(plan, VehicleSpec(speedup=20.0, flat_ground=False), prof, tmp_path, corridor_map=sc.map)
    rep = err.value.report
    assert not rep["completed"] and rep["end"].startswith("FlightStalled")
    assert not rep["inspection_points_reached"] and rep["flown_length_m"] > 20.0
    assert (tmp_path / "report.json").exists() and (tmp_path / "track_partial.csv").exists()


@pytest.mark.slow
def test_a_url_vehicle_that_is_px4_sih_is_anchored_like_the_px4_sitl_vehicle(scene1, tmp_path):
    """A simulator started by hand and flown by URL, no --flat-ground: its parameters say PX4
    SIH (SYS_AUTOSTART 10040, SIH_VEHICLE_TYPE), so home goes on the lowest floor under scene
    1's descending route and the flight completes (on the start's floor it stalled, above)."""
    sc, plan = scene1
    with launch_vehicle(speedup=40.0, home=HOME) as v:
        rep = fly_plan(plan, VehicleSpec(v.url), Profile(stall_s=10.0), tmp_path, corridor_map=sc.map)
    assert rep["flight"]["vehicle"] == "url" and rep["completed"], rep["end"]
    assert rep["anchor"]["mode"] == "lowest-floor"
    assert rep["anchor"]["ground"]["flat_ground"] is True
    assert "PX4 SIH (SYS_AUTOSTART 10040, SIH_VEHICLE_TYPE 0)" in rep["anchor"]["ground"]["why"]


async def _identify(url: str):
    s = FlightSession(url, Timeouts(connect=10.0), None, False, None)
    try:
        await s.connect()
        return await s.identify()
    finally:
        await s.close()


@pytest.mark.slow
def test_a_url_vehicle_with_another_airframe_keeps_the_real_floor():
    """The same simulator set up as a generic quadrotor (airframe 4001) is taken for a real
    vehicle: it stands on the floor under the start, as before."""
    from flight.run import ground_of
    from flight.vehicles import Vehicle

    with launch_vehicle(speedup=5.0, home=HOME, params={"SYS_AUTOSTART": 4001}) as v:
        ident = asyncio.run(_identify(v.url))
    assert not ident.px4_sih and ident.sys_autostart == 4001
    flat, why = ground_of(Vehicle("url", v.url, None, "by hand"), ident)
    assert flat is False and "not PX4 SIH (SYS_AUTOSTART 4001, SIH_VEHICLE_TYPE 0)" in why
    assert ground_of(Vehicle("url", v.url, True, "by hand"), ident)[0] is True     # --flat-ground still wins


def test_px4_sih_needs_its_airframe_and_its_parameter_group():
    from flight.identity import VehicleIdentity

    assert VehicleIdentity(10040, 0).px4_sih and VehicleIdentity(1100, 0).px4_sih   # SITL, SIH on a board
    assert not VehicleIdentity(10040, None).px4_sih      # an airframe number alone
    assert not VehicleIdentity(4001, 0).px4_sih          # a real board's build carries the SIH group too
    assert not VehicleIdentity(None, None).px4_sih       # not a PX4 at all


@pytest.mark.slow
def test_flat_ground_anchoring_puts_home_on_the_lowest_floor(scene1):
    sc, plan = scene1
    start_floor = floor_below(sc.map, plan["waypoints"][0])
    real = build_mission(plan, Profile(), HOME_GEO, corridor_map=sc.map)
    sim = build_mission(plan, Profile(), HOME_GEO, corridor_map=sc.map, flat_ground=True)
    assert real.anchor["mode"] == "start-floor" and real.home_map[2] == pytest.approx(start_floor)
    assert sim.anchor["mode"] == "lowest-floor" and sim.home_map[2] == pytest.approx(start_floor - 3.0, abs=0.15)
    assert sim.takeoff_alt == pytest.approx(plan["waypoints"][0][2] - sim.home_map[2])
    heights = [it["z"] for it in sim.items if it["command"] == 16]
    assert min(heights) >= MIN_HEIGHT_ABOVE_FLAT_GROUND_M          # nothing below the simulator's ground
    assert min(it["z"] for it in real.items if it["command"] == 16) < -1.5   # the lower corridor is below home there


def test_flat_ground_refuses_a_route_below_the_vehicles_ground():
    plan = {"waypoints": [[0, 0, 2.0], [5, 0, 1.0], [10, 0, 0.1]], "fixed_index": [0, 2]}
    with pytest.raises(MissionError, match="flat ground"):
        build_mission(plan, Profile(takeoff_alt_m=2.0), HOME_GEO, flat_ground=True)


@pytest.mark.slow
def test_a_stop_request_lands_where_the_vehicle_is_and_reports_the_partial_flight(scene1, tmp_path):
    sc, plan = scene1
    stop = threading.Event()

    def progress(ev):
        if ev.get("event") == "reached" and ev["seq"] >= 5:
            stop.set()

    rep = fly_plan(plan, VehicleSpec(speedup=20.0), Profile(), tmp_path, corridor_map=sc.map, progress=progress, stop_event=stop)
    assert rep["aborted"] and not rep["completed"] and rep["end"].startswith("stopped by request")
    assert not rep["inspection_points_reached"]
    assert 5.0 < rep["flown_length_m"] < 0.8 * rep["planned_length_m"]
    assert rep["flight_time_s"] > 0 and (tmp_path / "track_partial.csv").exists() is False


def test_simplification_keeps_fixed_points_tolerance_and_clearance(scene1):
    sc, plan = scene1
    from planner import RouteProblem, plan_route

    problem = RouteProblem(sc.map, sc.fixed_points, n_waypoints=25, safety_distance=sc.safety_distance,
                           uav_radius=sc.uav_radius, name=sc.name, scene=sc.name)
    w = np.asarray(plan_route(problem, population=30, iterations=30, seed=1, lower_bound=False).to_json()["waypoints"])
    fixed = list(range(0, len(w), 26))
    kept_w, kept_fixed, kept = simplify_waypoints(w, fixed, 0.1, corridor_map=sc.map, safety_distance=sc.safety_distance)
    assert len(kept_w) < 0.5 * len(w)
    assert [kept[i] for i in kept_fixed] == fixed                 # every fixed point stays, in order
    from flight.polyline import polyline_samples
    from flight.report import segment_distances

    assert segment_distances(w, kept_w[:-1], kept_w[1:]).min(axis=1).max() <= 0.1 + 1e-9
    before = sc.map.clearance(polyline_samples(w), method="linear").min()
    after = sc.map.clearance(polyline_samples(kept_w), method="linear").min()
    assert after >= min(before, sc.safety_distance) - 2e-3


from flight.geo import GeoPoint  # noqa: E402

HOME_GEO = GeoPoint(*HOME)
