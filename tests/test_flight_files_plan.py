"""Mission files: the exported .plan imports in MAVSDK's own importer with the same items, the WPL
loads in pymavlink's MAVWPLoader with the same items, and both round-trip through our readers."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from flight.errors import FlightFileError
from flight.files import (
    MissionFile,
    export_items_json,
    export_plan,
    export_wpl,
    import_plan,
    import_plan_with_mavsdk,
    import_wpl,
)
from flight.geo import GeoPoint
from flight.mission import build_mission, mission_from_items
from flight.mission_items import items_equal, normalize_items
from flight.profile import Profile

FLIGHTS = Path(__file__).resolve().parents[1] / "missions" / "flights" / "px4-sih"
HOME = GeoPoint(47.3977434, 8.5455942, 489.378)
FILE_FRAME = {6: 3, 5: 0}


@pytest.fixture(scope="module")
def mission():
    from mapping import load_scene

    sc = load_scene("scene1")
    pts = np.vstack([sc.start, sc.inspection_points, sc.end])
    plan = {"waypoints": pts.tolist(), "fixed_index": list(range(len(pts)))}
    return build_mission(plan, Profile(), HOME, corridor_map=sc.map)


def same_as_mavsdk(ours: list[dict], theirs: list[dict]) -> list[str]:
    """Differences, allowing MAVSDK's non-INT frame numbers and float32 params/z."""
    out = []
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs, strict=True):
        for k in a:
            va, vb = a[k], b[k]
            if k == "frame":
                va = FILE_FRAME.get(va, va)
            if isinstance(va, float):
                if (math.isnan(va) and math.isnan(vb)) or abs(va - vb) <= 1e-6 * max(1.0, abs(va)):
                    continue
            elif va == vb:
                continue
            out.append(f"seq {a['seq']} {k}: {va!r} vs {vb!r}")
    return out


def test_exported_plan_imports_in_mavsdk_with_the_same_items(mission, tmp_path):
    doc = export_plan(mission, tmp_path / "mission.plan")
    assert doc["fileType"] == "Plan" and doc["mission"]["version"] == 2
    assert doc["mission"]["plannedHomePosition"] == [HOME.lat, HOME.lon, HOME.alt]
    assert all(it["type"] == "SimpleItem" for it in doc["mission"]["items"])
    theirs = import_plan_with_mavsdk(tmp_path / "mission.plan")
    assert same_as_mavsdk(mission.items, theirs) == []


def test_px4_recorded_mission_through_plan_file(tmp_path):
    items = normalize_items(json.loads((FLIGHTS / "stairs_1p0" / "mission_items.json").read_text()))
    home = GeoPoint.from_dict(json.loads((FLIGHTS / "stairs_1p0" / "mission.json").read_text())["home"])
    text = json.dumps(export_plan(items, home=home))
    assert same_as_mavsdk(items, import_plan_with_mavsdk(text)) == []
    back = import_plan(text)
    assert items_equal(back.items, items) == [] and back.home == home


def test_plan_round_trip(mission, tmp_path):
    export_plan(mission, tmp_path / "m.plan")
    mf = import_plan(tmp_path / "m.plan")
    assert isinstance(mf, MissionFile) and mf.home == HOME
    assert items_equal(mf.items, mission.items) == []


def test_wpl_loads_in_pymavlink_with_the_same_items(mission, tmp_path):
    from pymavlink import mavwp

    path = tmp_path / "mission.waypoints"
    export_wpl(mission, path)
    assert path.read_text().startswith("QGC WPL 110\n")
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    assert n == len(mission.items) + 1  # line 0 is home
    h = loader.wp(0)
    assert (h.x, h.y, h.z) == pytest.approx((HOME.lat, HOME.lon, HOME.alt))
    for it in mission.items:
        w = loader.wp(it["seq"] + 1)
        assert (w.command, w.frame, w.autocontinue) == (it["command"], FILE_FRAME.get(it["frame"], it["frame"]), it["autocontinue"])
        for k in ("param1", "param2", "param3", "param4", "z"):
            a, b = it[k], getattr(w, k)
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-6), (it["seq"], k)
        if it["frame"] == 6:
            assert (round(w.x * 1e7), round(w.y * 1e7)) == (it["x"], it["y"])
    mf = import_wpl(path)
    assert items_equal(mf.items, mission.items) == [] and mf.home == HOME


def test_items_json_matches_recordings_format(mission, tmp_path):
    doc = export_items_json(mission, tmp_path / "mission_items.json")
    assert doc["items"][0]["param4"] is None  # NaN written as null, as PX4's recordings
    again = mission_from_items(json.loads((tmp_path / "mission_items.json").read_text()), HOME)
    assert items_equal(again.items, mission.items) == []


@pytest.mark.parametrize("text, msg", [
    ("{not json", "not JSON"),
    ('{"fileType": "Mission"}', "not a QGroundControl plan"),
    ('{"fileType": "Plan"}', "no 'mission'"),
    ('{"fileType": "Plan", "mission": {"version": 1, "items": []}}', "version 1"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": []}}', "no items"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": [{"type": "ComplexItem"}]}}', "ComplexItem"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": [{"type": "SimpleItem", "command": 16, "frame": 3, '
     '"params": [0, 0, 0, 0, 95, 8, 2]}]}}', "out of range"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": [{"type": "SimpleItem", "command": 16, "frame": 3, '
     '"params": [0, 0]}]}}', "2 params"),
])
def test_bad_plan_files_are_clear_errors(text, msg):
    with pytest.raises(FlightFileError, match=msg):
        import_plan(text)


@pytest.mark.parametrize("text, msg", [
    ("QGC WPL 120\n", "version '120'"),
    ("hello\n0\t1\n", "not a QGC WPL"),
    ("QGC WPL 110\n0\t1\t0\t16\n", "4 fields"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t400\t1\n", "only a home"),
    ("QGC WPL 110\n1\t0\t3\t16\t0\t0\t0\t0\tx\t8\t4\t1\n", "line 2"),
])
def test_bad_wpl_files_are_clear_errors(text, msg):
    with pytest.raises(FlightFileError, match=msg):
        import_wpl(text)


def test_missing_file_and_missing_home(mission, tmp_path):
    with pytest.raises(FlightFileError, match="cannot read"):
        import_plan(tmp_path / "nope.plan")
    with pytest.raises(FlightFileError, match="home"):
        export_plan(mission.items)
    with pytest.raises(FlightFileError, match="home"):
        export_wpl(mission.items)


def test_garbage_plan_file_on_disk(tmp_path):
    p = tmp_path / "garbage.plan"
    p.write_bytes(b"\x00\xff\x10binary")
    with pytest.raises(FlightFileError, match="garbage.plan"):
        import_plan(p)
