"""Planned path + anchoring -> PX4-shaped mission items, and back."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from flight.errors import AnchorMismatch, MissionError, ProfileError
from flight.geo import GeoPoint, enu_to_geodetic
from flight.mission import PlannedPath, build_mission, floor_below, mission_from_items
from flight.mission_items import ITEM_KEYS, item_positions, items_equal, normalize_items
from flight.profile import Profile

FLIGHTS = Path(__file__).resolve().parents[1] / "missions" / "flights" / "px4-sih"
HOME = GeoPoint(47.3977434, 8.5455942, 489.378)


@pytest.fixture(scope="module")
def scene1():
    from mapping import load_scene

    return load_scene("scene1")


def scene_plan(sc):
    pts = np.vstack([sc.start, sc.inspection_points, sc.end])
    wps = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:], strict=False):  # a midpoint between fixed points, like a planner would add
        wps += [(a + b) / 2, b]
    return {"format": "corridor-path/1", "scene": sc.name, "frame": "ENU", "waypoints": np.array(wps).tolist(),
            "fixed_index": list(range(0, len(wps), 2)), "uav_radius": sc.uav_radius}


def test_items_are_shaped_like_px4s(scene1):
    plan = scene_plan(scene1)
    prof = Profile(simplify_tolerance_m=None)   # one item per planned waypoint
    m = build_mission(plan, prof, HOME, corridor_map=scene1.map)
    px4 = json.loads((FLIGHTS / "zigzag_1p5" / "mission_items.json").read_text())["items"]
    assert all(list(it) == list(ITEM_KEYS) == list(px4[0]) for it in m.items)
    for it, ref in zip(m.items[:3], px4[:3], strict=True):  # takeoff, speed, first waypoint: same frames/commands/constants
        assert (it["frame"], it["command"], it["autocontinue"], it["mission_type"]) == \
               (ref["frame"], ref["command"], ref["autocontinue"], ref["mission_type"])
    to, speed = m.items[0], m.items[1]
    assert (to["x"], to["y"], to["current"]) == (round(HOME.lat * 1e7), round(HOME.lon * 1e7), 1)
    assert math.isnan(to["param4"])
    assert (speed["param1"], speed["param2"], speed["param3"]) == (1.0, prof.cruise_speed_m_s, -1.0)
    wps = m.items[2:-1]
    assert len(wps) == len(plan["waypoints"]) and [w["seq"] for w in wps] == m.waypoint_seq
    assert all(w["command"] == 16 and w["frame"] == 6 and math.isnan(w["param4"]) for w in wps)
    # acceptance radius: the profile's at the fixed points, smaller where the map says they are tight
    clear = scene1.map.clearance(np.asarray(plan["waypoints"]), method="linear")
    fixed = plan["fixed_index"]
    expected = np.clip(clear[fixed] - scene1.uav_radius, prof.min_acceptance_radius_m, prof.acceptance_radius_m)
    assert [wps[i]["param2"] for i in fixed] == pytest.approx(expected, abs=1e-3)
    assert max(wps[i]["param2"] for i in fixed) == prof.acceptance_radius_m
    assert max(w["param2"] for w in wps) <= prof.pass_radius_m
    flat = build_mission(plan, Profile(min_acceptance_radius_m=None), HOME, corridor_map=scene1.map)
    assert {w["param2"] for w in flat.items[2:-1]} == {prof.acceptance_radius_m}
    holds = [w["param1"] for w in wps]
    assert holds[0] == prof.takeoff_hold_s
    assert all(holds[i] == prof.hold_s for i in plan["fixed_index"][1:])
    assert all(holds[i] == 0.0 for i in range(len(wps)) if i not in plan["fixed_index"])
    assert m.items[-1]["command"] == 21 and (m.items[-1]["x"], m.items[-1]["y"]) == (wps[-1]["x"], wps[-1]["y"])
    # land altitude: the floor under the end point relative to home (scene 1 descends 3 m)
    assert m.items[-1]["z"] == pytest.approx(floor_below(scene1.map, scene1.end) - floor_below(scene1.map, scene1.start))
    assert m.items[-1]["z"] == pytest.approx(-3.0, abs=0.11)
    assert [it["seq"] for it in m.items] == list(range(len(m.items)))


def test_home_is_the_floor_under_the_start(scene1):
    plan = scene_plan(scene1)
    floor = floor_below(scene1.map, scene1.start)
    # scene floors are a slab whose top is at z 0.0-0.1 in the scene files
    assert -0.05 <= floor <= 0.15
    m = build_mission(plan, Profile(simplify_tolerance_m=None), HOME, corridor_map=scene1.map)
    assert m.takeoff_alt == pytest.approx(scene1.start[2] - floor)
    assert m.items[0]["z"] == pytest.approx(m.takeoff_alt)
    rel = [w["z"] for w in m.items[2:-1]]
    assert np.allclose(rel, np.array(plan["waypoints"])[:, 2] - floor)
    # inverse: items -> local -> map gives the plan back (1e-7 deg rounding only)
    back = m.local_to_map(m.planned_local())
    assert np.abs(back - np.array(plan["waypoints"])).max() < 0.01


def test_profile_takeoff_altitude_and_loiter(scene1):
    plan = scene_plan(scene1)
    m = build_mission(plan, Profile(takeoff_alt_m=1.0, final_action="loiter"), HOME, corridor_map=scene1.map)
    assert m.items[0]["z"] == 1.0
    assert m.items[-1]["command"] == 17 and m.items[-1]["z"] == pytest.approx(m.items[-2]["z"])


def test_fixed_georeference_accepts_home_at_start_and_rejects_elsewhere(scene1):
    plan = scene_plan(scene1)
    origin = GeoPoint(47.0, 8.0, 400.0)
    floor = floor_below(scene1.map, scene1.start)
    lat, lon, alt = enu_to_geodetic(origin, [scene1.start[0], scene1.start[1], floor])
    good_home = GeoPoint(float(lat), float(lon), float(alt))
    m = build_mission(plan, Profile(simplify_tolerance_m=None), good_home, corridor_map=scene1.map, georeference=origin)
    wp_lat, wp_lon, _ = enu_to_geodetic(origin, np.array(plan["waypoints"]))
    assert [w["x"] for w in m.items[2:-1]] == list(np.rint(wp_lat * 1e7).astype(int))
    assert np.abs(m.local_to_map(m.planned_local()) - np.array(plan["waypoints"])).max() < 0.01
    lat2, lon2, _ = enu_to_geodetic(origin, [scene1.start[0] + 5.0, scene1.start[1], floor])
    with pytest.raises(AnchorMismatch, match=r"5\.00 m horizontally"):
        build_mission(plan, Profile(), GeoPoint(float(lat2), float(lon2), float(alt)), corridor_map=scene1.map, georeference=origin)
    with pytest.raises(AnchorMismatch, match="vertically"):
        build_mission(plan, Profile(), GeoPoint(float(lat), float(lon), float(alt) + 3.0), corridor_map=scene1.map, georeference=origin)


def test_rebuilds_px4s_uploaded_mission_from_its_definition():
    """The recorded zigzag definition, built by us, gives PX4's uploaded waypoint items."""
    mj = json.loads((FLIGHTS / "zigzag_1p5" / "mission.json").read_text())
    px4 = normalize_items(json.loads((FLIGHTS / "zigzag_1p5" / "mission_items.json").read_text()))
    home = GeoPoint.from_dict(mj["home"])
    plan = {"waypoints": [[0, 0, mj["takeoff_alt_m"]]] + [[w["east_m"], w["north_m"], w["up_m"]] for w in mj["waypoints"]],
            "fixed_index": [0]}
    prof = Profile(cruise_speed_m_s=1.5, acceptance_radius_m=0.3, takeoff_hold_s=0.0, hold_s=0.0)
    m = build_mission(plan, prof, home, ground_z=0.0)
    assert items_equal(m.items[:2], px4[:2]) == []
    assert items_equal([dict(it, seq=it["seq"] - 1) for it in m.items[3:-1]], px4[2:]) == []


def test_items_to_local_points_for_recorded_missions():
    for folder in sorted(p for p in FLIGHTS.iterdir() if (p / "mission.json").is_file()):
        mj = json.loads((folder / "mission.json").read_text())
        items = json.loads((folder / "mission_items.json").read_text())
        m = mission_from_items(items, mj["home"], name=folder.name)
        local = m.planned_local()
        want = np.array([[0, 0, mj["takeoff_alt_m"]]] + [[w["east_m"], w["north_m"], w["up_m"]] for w in mj["waypoints"]])
        assert np.abs(local - want).max() < 0.01, folder.name
        assert m.profile.cruise_speed_m_s == mj["cruise_speed_m_s"]


@pytest.mark.parametrize("plan, msg", [
    ({"waypoints": [[0, 0, 1]]}, "at least 2"),
    ({"waypoints": [[0, 0, 1], [1, float("nan"), 1]]}, "waypoint 1 is not finite"),
    ({"waypoints": [[0, 0, 1], [1, 0, 1]], "fixed_index": [0, 5]}, "outside 0..1"),
    ({"waypoints": [[0, 0, 1], [1, 0, 1]], "fixed_index": [1, 0]}, "strictly increasing"),
    ({"waypoints": "abc"}, "not numbers|at least 2"),
    ({"path": []}, "no 'waypoints'"),
    ({"waypoints": [[0, 0, 1], [1, 0, 1]], "frame": "NED"}, "not ENU"),
])
def test_bad_plans_are_clear_errors(plan, msg):
    with pytest.raises(MissionError, match=msg):
        build_mission(plan, Profile(takeoff_alt_m=1.0), HOME)


def test_anchoring_errors(scene1):
    plan = scene_plan(scene1)
    with pytest.raises(MissionError, match="no home position"):
        build_mission(plan, Profile(), None, corridor_map=scene1.map)
    with pytest.raises(MissionError, match="floor"):
        build_mission(plan, Profile(), HOME)
    inside = dict(plan, waypoints=[[-30.0, 1.0, 1.0]] + plan["waypoints"][1:])
    with pytest.raises(MissionError, match="outside the map"):
        build_mission(inside, Profile(), HOME, corridor_map=scene1.map)
    low = dict(plan, waypoints=[[2.0, 1.5, 0.2]] + plan["waypoints"][1:])
    with pytest.raises(MissionError, match="above the floor"):
        build_mission(low, Profile(), HOME, corridor_map=scene1.map)


def test_profile_validation_and_px4_params():
    p = Profile()
    params = p.px4_params()
    assert params["NAV_MC_ALT_RAD"] < 0.8  # tighter than PX4's stock: risers are flown, takeoff not cut short
    assert params["MPC_XY_CRUISE"] == p.cruise_speed_m_s and params["NAV_ACC_RAD"] == p.acceptance_radius_m
    assert p.acceptance_radius_m > 0.33  # the recorded miss of a 0.3 m circle happened at 0.32 m
    assert Profile.from_json(p.to_json()) == p
    with pytest.raises(ProfileError, match="cruise_speed_m_s"):
        Profile.create(cruise_speed_m_s=0)
    with pytest.raises(ProfileError, match="acceptance_radius_m"):
        Profile.create(acceptance_radius_m=0.01)
    with pytest.raises(ProfileError, match="final_action"):
        Profile.create(final_action="crash")
    with pytest.raises(ProfileError, match="NAV_MC_ALT_RAD=0.0 is outside"):
        Profile.create(extra_params={"NAV_MC_ALT_RAD": 0.0})
    with pytest.raises(ProfileError, match="not a parameter a flight profile may set"):
        Profile.create(extra_params={"bad name": 1})
    # no profile can switch off a failsafe or change the airframe
    for name, value in (("NAV_DLL_ACT", 0), ("COM_RC_LOSS_T", 100), ("SYS_AUTOSTART", 4001), ("GF_ACTION", 0)):
        with pytest.raises(ProfileError, match=f"{name}.*not a parameter a flight profile may set"):
            Profile.create(extra_params={name: value})
    with pytest.raises(ProfileError, match="outside"):
        Profile.create(extra_params={"MPC_XY_P": float("nan")})
    with pytest.raises(ProfileError, match="unknown_field|Extra inputs"):
        Profile.create(unknown_field=1)


def test_item_positions_rejects_local_frames():
    items = [{"seq": 0, "frame": 1, "command": 16, "current": 0, "autocontinue": 1, "param1": 0, "param2": 0, "param3": 0, "param4": 0,
                  "x": 0, "y": 0, "z": 0, "mission_type": 0}]
    with pytest.raises(MissionError, match="frame 1"):
        item_positions(normalize_items(items), HOME)
    with pytest.raises(MissionError, match="numbered"):
        normalize_items([dict(items[0], seq=3)])


@pytest.mark.slow
def test_acceptance_radius_keeps_the_cut_corner_off_the_walls():
    """Intermediate waypoints: the largest radius (<= pass_radius_m) whose chord through the
    circle keeps the UAV off obstacles and within max_corner_cut_m of the path; fixed points:
    the profile's radius (less when tight, not below min_acceptance_radius_m)."""
    from flight.mission import acceptance_radii
    from mapping import Map

    m = Map.from_boxes([{"min": [0, 0, 0], "max": [20, 20, 0.5]}], [[0, 0, 0], [20, 20, 6]], 0.1)  # a floor
    # along x at 3 m, a 90 degree corner at (10, 5), then along y; all 2.5 m above the floor
    w = [[2, 5, 3], [4, 5, 3], [6, 5, 3], [8, 5, 3], [10, 5, 3], [10, 7, 3], [10, 9, 3]]
    plan = {"format": "corridor-path/1", "frame": "ENU", "waypoints": w, "fixed_index": [0, 3, 6], "uav_radius": 0.25}
    path = PlannedPath.from_json(plan)
    prof = Profile(pass_radius_m=1.5, max_corner_cut_m=0.2)
    r = acceptance_radii(path, prof, m)
    assert r[[0, 3, 6]].tolist() == [0.5, 0.5, 0.5]     # fixed points: the profile's radius
    assert r[[1, 2, 5]].tolist() == [1.5, 1.5, 1.5]     # straight through: the pass radius
    # the 90 degree corner: the chord from R before to R after strays R / 2 from the path
    assert r[4] <= 2 * 0.2 and r[4] == pytest.approx(0.3)
    assert acceptance_radii(path, Profile(pass_radius_m=1.5, max_corner_cut_m=0.5), m)[4] > 0.8
    # 0.4 m above the floor: the fixed points are tight (room 0.15 m), the floor radius applies
    low = Map.from_boxes([{"min": [0, 0, 0], "max": [20, 20, 2.6]}], [[0, 0, 0], [20, 20, 6]], 0.1)
    r = acceptance_radii(path, prof, low)
    assert r[0] == pytest.approx(0.3) and r[1] == pytest.approx(1.5)
    # a pillar inside the corner: cutting it would hit the pillar, so the radius shrinks
    pillar = Map.from_boxes([{"min": [0, 0, 0], "max": [20, 20, 0.5]}, {"min": [9.2, 5.3, 0], "max": [9.7, 5.8, 6]}],
                            [[0, 0, 0], [20, 20, 6]], 0.1)
    r_wide = acceptance_radii(path, Profile(pass_radius_m=1.5, max_corner_cut_m=5.0), m)[4]
    r_pillar = acceptance_radii(path, Profile(pass_radius_m=1.5, max_corner_cut_m=5.0), pillar)[4]
    assert r_wide == pytest.approx(1.5) and r_pillar < r_wide
    assert set(acceptance_radii(path, Profile(min_acceptance_radius_m=None), low)) == {0.5}
    assert set(acceptance_radii(path, prof, None)) == {0.5}
