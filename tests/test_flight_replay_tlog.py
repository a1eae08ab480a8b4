"""The tlog reader and replay on tlogs written here message by message: a flight of a scene's
path.json with the mission upload in the log, and broken logs that must give clear errors."""
import json
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from flight.errors import MissionError, TlogError
from flight.geo import GeoPoint
from flight.mission import build_mission
from flight.profile import Profile
from flight.replay import Thresholds, replay_tlog
from flight.tlog import read_tlog

HOME = GeoPoint(47.3977434, 8.5455942, 489.4)
AUTO_MISSION = (4 << 16) | (4 << 24)
AUTO_LAND = (4 << 16) | (6 << 24)


class TlogWriter:
    def __init__(self, path):
        self.fh = open(path, "wb")
        self.vehicle = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.gcs = mav.MAVLink(None, srcSystem=245, srcComponent=190)
        self.t0 = 1_800_000_000.0

    def put(self, boot_ms, msg, gcs=False):
        buf = msg.pack(self.gcs if gcs else self.vehicle)
        self.fh.write(struct.pack(">Q", int((self.t0 + boot_ms / 1000.0) * 1e6)) + buf)

    def close(self):
        self.fh.close()


def write_flight(path, mission, offset=0.1, upload=True, rate_hz=20):
    """A flight of ``mission``: a track along its planned polyline, ``offset`` m to the side."""
    w = TlogWriter(path)
    wps = mission.planned_local()
    verts = [np.array([wps[0][0], wps[0][1], 0.0]), np.array([wps[0][0], wps[0][1], mission.takeoff_alt])] + list(wps)
    hb = lambda ms, armed, mode: w.put(ms, mav.MAVLink_heartbeat_message(  # noqa: E731
        2, 12, (128 if armed else 0) | 1, mode, 4 if armed else 3, 3))
    home = mav.MAVLink_home_position_message(int(HOME.lat * 1e7), int(HOME.lon * 1e7), int(HOME.alt * 1000), 0, 0, 0,
                                             [1, 0, 0, 0], 0, 0, 0, 500_000)
    for ms in range(0, 2000, 100):
        if ms % 1000 == 0:
            hb(ms, False, AUTO_MISSION)
            w.put(ms, mav.MAVLink_gps_global_origin_message(int(HOME.lat * 1e7), int(HOME.lon * 1e7), int(HOME.alt * 1000), 0))
            w.put(ms, home)
        w.put(ms, mav.MAVLink_local_position_ned_message(ms, 0, 0, 0, 0, 0, 0))
    if upload:
        w.put(1500, mav.MAVLink_mission_count_message(1, 1, len(mission.items), 0), gcs=True)
        for it in mission.items:
            w.put(1500, mav.MAVLink_mission_item_int_message(1, 1, it["seq"], it["frame"], it["command"], it["current"],
                                                             it["autocontinue"], it["param1"], it["param2"], it["param3"],
                                                             it["param4"], it["x"], it["y"], it["z"], 0), gcs=True)
    arm = 2000
    hb(arm, True, AUTO_MISSION)
    ms = arm
    seq_cur = 0
    w.put(ms, mav.MAVLink_mission_current_message(0, len(mission.items), 0, 0))
    vertex_seq = [0, 0] + list(mission.waypoint_seq)
    step = 1.0 / rate_hz
    for k, (a, b) in enumerate(zip(verts[:-1], verts[1:], strict=False)):
        d = b - a
        L = np.linalg.norm(d)
        n = max(int(L / step), 1)
        side = np.array([-d[1], d[0], 0.0]) / (np.hypot(d[0], d[1]) or 1.0)
        for u in np.arange(n) / n:
            p = a + u * d + side * offset * np.sin(np.pi * u)
            ms += int(1000 * step)
            w.put(ms, mav.MAVLink_local_position_ned_message(ms, p[1], p[0], -p[2], 0, 0, 0))
            if ms % 1000 < 50:
                hb(ms, True, AUTO_MISSION)
        target = vertex_seq[k + 1]
        if k >= 1:
            w.put(ms, mav.MAVLink_mission_item_reached_message(target if k > 1 else 1))
            seq_cur = vertex_seq[k + 2] if k + 2 < len(vertex_seq) else mission.items[-1]["seq"]
            w.put(ms, mav.MAVLink_mission_current_message(seq_cur, len(mission.items), 0, 0))
    hb(ms + 100, True, AUTO_LAND)
    w.put(ms + 100, mav.MAVLink_extended_sys_state_message(0, 4))
    end = verts[-1]
    for j in range(20):
        ms += 100
        w.put(ms, mav.MAVLink_local_position_ned_message(ms, end[1], end[0], -end[2] * (1 - j / 20), 0, 0, 0))
    hb(ms + 100, False, AUTO_LAND)
    w.close()
    return (arm, ms)


@pytest.fixture(scope="module")
def scene():
    from mapping import load_scene

    sc = load_scene("scene1")
    pts = np.vstack([sc.start, sc.inspection_points, sc.end])
    wps = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:], strict=False):
        wps += [(a + b) / 2, b]
    plan = {"format": "corridor-path/1", "scene": "scene1", "frame": "ENU", "waypoints": np.array(wps).tolist(),
            "fixed_index": list(range(0, len(wps), 2)), "uav_radius": sc.uav_radius}
    return sc, plan


@pytest.mark.slow
def test_replay_of_a_path_json_flight_with_the_upload_in_the_log(scene, tmp_path):
    sc, plan = scene
    mission = build_mission(plan, Profile(), HOME, corridor_map=sc.map)
    write_flight(tmp_path / "f.tlog", mission, offset=0.1)
    (tmp_path / "path.json").write_text(json.dumps(plan))
    fl = read_tlog(tmp_path / "f.tlog")
    assert fl.items is not None and [i["x"] for i in fl.items] == [i["x"] for i in mission.items]
    assert fl.home_before_arming == HOME
    res = replay_tlog(tmp_path / "f.tlog", tmp_path / "path.json", thresholds=Thresholds(max_xte=0.3), out_dir=tmp_path / "out")
    rep = res.report
    assert res.passed, res.failures
    assert "items from the tlog's mission upload" in res.notes
    assert rep["cross_track"]["max_m"] == pytest.approx(0.1, abs=0.01)
    assert rep["inspection_points_reached"]
    assert rep["clearance"]["uav_radius_m"] == sc.uav_radius and rep["clearance"]["ok"]
    # the flown track in the map frame follows the plan's map coordinates
    assert rep["waypoints"][-1]["planned_map"] == pytest.approx(plan["waypoints"][-1], abs=0.01)
    assert (tmp_path / "out" / "report.png").stat().st_size > 20_000
    # a threshold below the 0.1 m offset fails
    res = replay_tlog(tmp_path / "f.tlog", tmp_path / "path.json", thresholds=Thresholds(max_xte=0.05))
    assert not res.passed and "exceeds 0.05 m" in res.failures[0]


def test_replay_refuses_a_plan_that_was_not_flown(scene, tmp_path):
    sc, plan = scene
    mission = build_mission(plan, Profile(), HOME, corridor_map=sc.map)
    write_flight(tmp_path / "f.tlog", mission)
    other = dict(plan, waypoints=[list(plan["waypoints"][0])] + [[x, y + 0.8, z] for x, y, z in plan["waypoints"][1:]])
    (tmp_path / "other.json").write_text(json.dumps(other))
    with pytest.raises(MissionError, match="not where the plan puts it|is this the plan that was flown"):
        replay_tlog(tmp_path / "f.tlog", tmp_path / "other.json")


def test_replay_without_upload_in_log_uses_the_plan(scene, tmp_path):
    sc, plan = scene
    mission = build_mission(plan, Profile(), HOME, corridor_map=sc.map)
    write_flight(tmp_path / "f.tlog", mission, offset=0.2, upload=False)
    (tmp_path / "path.json").write_text(json.dumps(plan))
    res = replay_tlog(tmp_path / "f.tlog", tmp_path / "path.json", thresholds=Thresholds(max_xte=0.5))
    assert res.passed and res.report["cross_track"]["max_m"] == pytest.approx(0.2, abs=0.01)
    assert res.report["window"]["last_waypoint_reached"]


def test_broken_tlogs_are_clear_errors(tmp_path):
    (tmp_path / "empty.tlog").write_bytes(b"")
    with pytest.raises(TlogError, match="empty"):
        read_tlog(tmp_path / "empty.tlog")
    (tmp_path / "noise.tlog").write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(TlogError, match="LOCAL_POSITION_NED"):
        read_tlog(tmp_path / "noise.tlog")
    with pytest.raises(TlogError, match="no such"):
        read_tlog(tmp_path / "missing.tlog")
    w = TlogWriter(tmp_path / "ground.tlog")
    for ms in range(0, 3000, 100):
        if ms % 1000 == 0:
            w.put(ms, mav.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3))
        w.put(ms, mav.MAVLink_local_position_ned_message(ms, 0, 0, 0, 0, 0, 0))
    w.close()
    with pytest.raises(TlogError, match="never armed"):
        read_tlog(tmp_path / "ground.tlog")


def test_replay_takes_the_flown_items_from_the_flight_folder(scene, tmp_path):
    """No upload in the log, but `corridor fly` left mission_items.json next to path.json: the
    report then uses the radii that were flown, not the default profile's."""
    from flight.files import export_items_json

    sc, plan = scene
    flown = build_mission(plan, Profile(acceptance_radius_m=0.8, pass_radius_m=None), HOME, corridor_map=sc.map)
    write_flight(tmp_path / "flight.tlog", flown, upload=False)
    (tmp_path / "path.json").write_text(json.dumps(plan))
    export_items_json(flown, tmp_path / "mission_items.json")
    res = replay_tlog(tmp_path / "flight.tlog", tmp_path / "path.json")
    assert "items from mission_items.json" in res.notes
    flown_radii = [it["param2"] for it in flown.items if it["command"] == 16]
    assert [w["acceptance_radius_m"] for w in res.report["waypoints"]] == flown_radii
    assert max(flown_radii) == 0.8  # not the default profile's 0.5


def test_global_position_only_tlog(tmp_path):
    """A GCS log without LOCAL_POSITION_NED: GLOBAL_POSITION_INT projected around home."""
    from flight.geo import enu_to_geodetic

    w = TlogWriter(tmp_path / "gpi.tlog")
    home = mav.MAVLink_home_position_message(int(HOME.lat * 1e7), int(HOME.lon * 1e7), int(HOME.alt * 1000), 0, 0, 0,
                                             [1, 0, 0, 0], 0, 0, 0, 0)
    for ms in range(0, 12000, 200):
        armed = 2000 <= ms < 11000
        if ms % 1000 == 0:
            w.put(ms, mav.MAVLink_heartbeat_message(2, 12, (128 if armed else 0) | 1, 0, 4, 3))
            w.put(ms, home)
        east = max(0.0, (ms - 2000) / 1000.0)
        lat, lon, _ = enu_to_geodetic(HOME, [east, 0.0, 2.0])
        w.put(ms, mav.MAVLink_global_position_int_message(ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                                           int(HOME.alt * 1000 + 2000), 2000, 0, 100, 0, 0))
    w.close()
    fl = read_tlog(tmp_path / "gpi.tlog")
    tr = fl.track
    # the arming heartbeat has no boot time: it gets the latest timed message's (one sample early at most)
    assert 1800 <= fl.arm_boot_ms <= 2000
    armed = tr.airborne()
    boot_s = tr.t + fl.arm_boot_ms / 1000.0
    assert np.allclose(tr.pos[:, 0], np.maximum(boot_s - 2.0, 0.0), atol=0.01)  # 1e-7 deg rounding only
    assert np.allclose(tr.pos[:, 2], 2.0)
    assert np.allclose(tr.vel[armed][:, 0], 1.0) and tr.home_offset is None
