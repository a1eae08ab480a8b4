"""PX4's projection and the ENU/NED swap: what we upload must land where PX4 puts it."""
import json
from pathlib import Path

import numpy as np
import pytest

from flight.errors import MissionError
from flight.geo import (
    EARTH_RADIUS_M,
    GeoPoint,
    MapProjection,
    deg_to_e7,
    e7_to_deg,
    enu_to_geodetic,
    enu_to_ned,
    geodetic_to_enu,
    ned_to_enu,
)

FLIGHTS = Path(__file__).resolve().parents[1] / "missions" / "flights" / "px4-sih"
HOME = GeoPoint(47.397742, 8.545594, 489.4)


def test_local_path_round_trips_under_1cm_through_int_encoding():
    rng = np.random.default_rng(0)
    enu = rng.uniform(-2000, 2000, (500, 3))
    lat, lon, alt = enu_to_geodetic(HOME, enu)
    back = geodetic_to_enu(HOME, e7_to_deg(deg_to_e7(lat)), e7_to_deg(deg_to_e7(lon)), alt)
    err = np.linalg.norm(back - enu, axis=1)
    assert err.max() < 0.01  # 1e-7 deg rounding is at most ~6 mm
    exact = geodetic_to_enu(HOME, lat, lon, alt)
    assert np.abs(exact - enu).max() < 1e-6


def test_reproject_matches_px4_uploaded_items():
    """mission.json local waypoints + PX4 home -> exactly the MISSION_ITEM_INT x/y PX4 received."""
    for folder in sorted(FLIGHTS.iterdir()):
        if not (folder / "mission.json").is_file():
            continue
        mj = json.loads((folder / "mission.json").read_text())
        items = json.loads((folder / "mission_items.json").read_text())["items"]
        home = GeoPoint.from_dict(mj["home"])
        for w in mj["waypoints"]:
            lat, lon, _ = enu_to_geodetic(home, [w["east_m"], w["north_m"], w["up_m"]])
            it = items[w["mission_seq"]]
            assert (deg_to_e7(lat), deg_to_e7(lon)) == (it["x"], it["y"]), folder.name


def test_projection_is_azimuthal_equidistant_on_px4_sphere():
    proj = MapProjection(HOME.lat, HOME.lon)
    # 1 km due north is 1 km / R radians of latitude
    lat, lon = proj.reproject(1000.0, 0.0)
    assert lat == pytest.approx(HOME.lat + np.degrees(1000.0 / EARTH_RADIUS_M), abs=1e-12)
    assert lon == pytest.approx(HOME.lon, abs=1e-12)
    n, e = proj.project(HOME.lat, HOME.lon)
    assert (float(n), float(e)) == (0.0, 0.0)


def test_enu_ned_swap():
    p = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, -6.0]])
    assert enu_to_ned(p).tolist() == [[2.0, 1.0, -3.0], [5.0, -4.0, 6.0]]
    assert np.array_equal(ned_to_enu(enu_to_ned(p)), p)


@pytest.mark.parametrize("bad", [{"lat": 91, "lon": 0}, {"lat": 0, "lon": 181}, {"lat": float("nan"), "lon": 0}])
def test_bad_geopoint_is_a_clear_error(bad):
    with pytest.raises(MissionError, match="latitude|longitude|finite"):
        GeoPoint(**bad)
    with pytest.raises(MissionError, match="lat, lon"):
        GeoPoint.from_dict({"latitude": 1})
