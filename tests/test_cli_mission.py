"""``corridor mission export``: the files load in MAVSDK's own .plan importer and pymavlink's
MAVWPLoader with the mission the flight code builds; the home comes from --home, else the
map's georeference, else PX4 SITL's default; bad input is a one-line error (exit 2). And
``corridor --version``."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cli.main import main
from flight.files import import_plan_with_mavsdk
from flight.geo import GeoPoint, enu_to_geodetic, geodetic_to_enu
from flight.mission import build_mission, floor_below
from flight.profile import Profile
from flight.tlog import read_tlog
from tests.test_flight_files_plan import same_as_mavsdk

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def scene_path(tmp_path_factory):
    from mapping import load_scene

    sc = load_scene("scene1")
    pts = np.vstack([sc.start, sc.inspection_points, sc.end])
    doc = {"format": "corridor-path/1", "scene": "scene1", "waypoints": pts.tolist(), "fixed_index": list(range(len(pts)))}
    p = tmp_path_factory.mktemp("mission") / "path.json"
    p.write_text(json.dumps(doc))
    return p, doc, sc.map


def test_plan_export_loads_in_mavsdk_with_the_flight_codes_items(scene_path, tmp_path, capsys):
    path, doc, m = scene_path
    out = tmp_path / "m.plan"
    assert main(["mission", "export", str(path), "--format", "plan", "--home", "47.1,8.2,500", "-o", str(out)]) == 0
    assert "from --home" in capsys.readouterr().out
    expected = build_mission(doc, Profile(), GeoPoint(47.1, 8.2, 500.0), corridor_map=m)
    assert json.loads(out.read_text())["mission"]["plannedHomePosition"] == [47.1, 8.2, 500.0]
    assert same_as_mavsdk(expected.items, import_plan_with_mavsdk(out)) == []


def test_wpl_export_loads_in_pymavlink(scene_path, tmp_path):
    from pymavlink import mavwp

    path, doc, m = scene_path
    assert main(["mission", "export", str(path), "--format", "wpl", "--home", "47.1,8.2,500", "-o",
                 str(tmp_path / "m.waypoints")]) == 0
    expected = build_mission(doc, Profile(), GeoPoint(47.1, 8.2, 500.0), corridor_map=m)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "m.waypoints")) == len(expected.items) + 1  # line 0 is home
    h = loader.wp(0)
    assert (h.x, h.y, h.z) == pytest.approx((47.1, 8.2, 500.0))
    for it in expected.items:
        w = loader.wp(it["seq"] + 1)
        assert w.command == it["command"]
        if it["command"] == 16:
            lat, lon = (it["x"] / 1e7, it["y"] / 1e7) if isinstance(it["x"], int) else (it["x"], it["y"])
            assert (w.x, w.y) == pytest.approx((lat, lon), abs=2e-7)


def test_default_home_is_px4_sitls_without_a_georeference(scene_path, tmp_path, capsys):
    """The home a mission gets without a georeference is where PX4 SITL SIH stands before arming,
    as its own recordings say (HOME_POSITION: EKF2's estimate, 0.16 m and 2-6 cm from SIH's spawn
    point, where the built-in vehicle spawns too). 488.0 m, Gazebo's, was 1.4 m below it."""
    path, _, _ = scene_path
    assert main(["mission", "export", str(path), "-o", str(tmp_path / "d.plan"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert "default home" in s["home_source"]
    home = GeoPoint.from_dict(s["home"])
    recordings = sorted((ROOT / "missions" / "flights" / "px4-sih").glob("*/flight.tlog"))
    assert len(recordings) >= 3
    for rec in recordings:
        px4_home = read_tlog(rec).home_before_arming
        assert px4_home is not None, rec
        east, north, up = geodetic_to_enu(px4_home, home.lat, home.lon, home.alt)
        assert math.hypot(east, north) < 0.5 and abs(up) < 0.2, (rec.parent.name, px4_home, home)


def test_the_maps_georeference_is_the_home(tmp_path, capsys):
    from mapping import Map

    base = Map.from_boxes([{"min": [0, 0, 0], "max": [10, 4, 0.2]}, {"min": [4.8, 0.0, 0.0], "max": [5.2, 1.0, 3.0]}], [[0, 0, 0], [10, 4, 3]], 0.1)
    m = Map(base.grid, name="geo", georef=(46.5, 7.25, 600.0))
    m.save(tmp_path / "geo.npz")
    m = Map.load(tmp_path / "geo.npz")
    assert m.georef == (46.5, 7.25, 600.0)
    doc = {"format": "corridor-path/1", "map": "geo", "waypoints": [[1, 2, 1.5], [5, 2.5, 1.5], [9, 2, 1.5]],
           "fixed_index": [0, 2]}
    (tmp_path / "p.json").write_text(json.dumps(doc))
    assert main(["mission", "export", str(tmp_path / "p.json"), "--map", str(tmp_path / "geo.npz"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["home_source"] == "the map's georeference"
    lat, lon, alt = enu_to_geodetic(GeoPoint(46.5, 7.25, 600.0), [1.0, 2.0, floor_below(m, [1, 2, 1.5])])
    assert (s["home"]["lat"], s["home"]["lon"], s["home"]["alt"]) == pytest.approx((float(lat), float(lon), float(alt)))
    plan = json.loads((tmp_path / "p.plan").read_text())
    wp = [it for it in plan["mission"]["items"] if it["command"] == 16]
    # the middle waypoint sits where the map's own projection puts (5, 2.5)
    lat2, lon2, _ = enu_to_geodetic(GeoPoint(46.5, 7.25, 600.0), [5.0, 2.5, 1.5])
    assert any(math.isclose(w["params"][4], float(lat2), abs_tol=1e-7) and math.isclose(w["params"][5], float(lon2), abs_tol=1e-7)
               for w in wp)


@pytest.mark.parametrize("args, message", [
    (["--home", "47,8,x"], "expected LAT,LON,ALT"),
    (["--home", "95,8,1"], "latitude must be in"),
])
def test_bad_input_is_one_line_error(scene_path, tmp_path, capsys, args, message):
    path, _, _ = scene_path
    assert main(["mission", "export", str(path), *args, "-o", str(tmp_path / "x.plan")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_not_a_path_file(tmp_path, capsys):
    (tmp_path / "x.json").write_text("[1, 2]")
    assert main(["mission", "export", str(tmp_path / "x.json")]) == 2
    assert "not a planned path" in capsys.readouterr().err


def test_version(capsys):
    from service import __version__

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"corridor {__version__}"
