"""GPS-denied flights on real PX4 SITL SIH: the product boots PX4 with GPS and barometer fusion
off and feeds it the simulated LiDAR localisation (flight.odometry). One scene flown at the
default error model with its estimator-error and true-track figures checked, and a dropout
longer than the error model allows, which must land the vehicle and end the flight saying so.
About 4 minutes together."""
from __future__ import annotations

import pytest

from flight.px4_sitl import PX4_SITL_ENV, px4_sitl_dir

pytestmark = [
    pytest.mark.px4,
    pytest.mark.skipif(px4_sitl_dir() is None,
                       reason=f"needs a PX4 SITL build: set {PX4_SITL_ENV} to a folder with bin/px4 and etc/"),
]

#: what the product's GPS-denied PX4 reaches today on map-based localisation, as a regression
#: bound: estimator error RMS 0.035 / 0.062 / 0.045 m, max 0.14 / 0.17 / 0.13 m (x / y / z,
#: 2026-12-20, idle machine). The issue's target (RMS <= 0.05 m, max <= 0.15 m per axis) is not
#: met yet on y: issue 16 stays open until it is, and this bound then tightens to it.
MAX_EST_RMS_M, MAX_EST_ERR_M, MAX_TRUE_XTE_M = 0.10, 0.25, 0.5


@pytest.fixture(scope="module")
def scene1_plan():
    import argparse

    from cli.fly_cmd import _plan_scene

    return _plan_scene("scene1", argparse.Namespace(population=60, iterations=60, waypoints=8, seed=0))


def test_gps_denied_scene_flight_on_map_localisation(scene1_plan, tmp_path):
    from flight.profile import Profile
    from flight.run import fly_plan

    rep = fly_plan(scene1_plan, "px4-sitl", Profile(), tmp_path, gps="off")
    assert rep["completed"], rep["end"]
    assert rep["inspection_points_reached"], rep["inspection_points_missed"]
    loc = rep["localisation"]
    assert loc["gps"] == "off" and loc["origin_confirmed"] and loc["failsafe"] is None and loc["dropped"] == 0
    assert 30.0 <= loc["rate_hz"] <= 52.0, loc["rate_hz"]
    err = loc["estimator_error"]
    assert err == rep["truth"]["estimator_error"]       # one definition, read by the localisation section
    for ax in ("east", "north", "up"):
        assert err[ax]["rms_m"] <= MAX_EST_RMS_M, (ax, err)
        assert err[ax]["max_m"] <= MAX_EST_ERR_M, (ax, err)
    true = loc["true_track"]
    assert true["cross_track"]["max_m"] <= MAX_TRUE_XTE_M, true
    assert true["clearance"]["min_m"] >= true["clearance"]["uav_radius_m"], true
    # PX4 booted GPS-denied: its console shows the product's estimator parameters and the origin it set
    log = (tmp_path / "px4.log").read_text()
    assert "EKF2_GPS_CTRL: curr: 7 -> new: 0" in log and "EKF2_HGT_REF: curr: 1 -> new: 3" in log
    assert "New NED origin" in log


def test_a_long_dropout_lands_the_vehicle_and_ends_the_flight(scene1_plan, tmp_path):
    import numpy as np

    from flight.client import Timeouts
    from flight.errors import LocalisationLost
    from flight.odometry_model import OdometryErrorModel, TimeWindow
    from flight.profile import Profile
    from flight.run import fly_plan
    from flight.track import Track

    model = OdometryErrorModel(dropouts=[TimeWindow(start_s=14.0, end_s=600.0)], max_dropout_s=1.5)
    with pytest.raises(LocalisationLost, match="no localisation for") as exc:
        fly_plan(scene1_plan, "px4-sitl", Profile(), tmp_path, gps="off", odometry=model,
                 timeouts=Timeouts(flight=300.0, land=30.0))
    rep = exc.value.report
    assert rep["completed"] is False and rep["end"].startswith("LocalisationLost")
    fs = rep["localisation"]["failsafe"]
    assert fs["action"] == "land" and fs["land_acked"], fs
    assert 14.0 + 1.5 <= fs["t_s"] <= 14.0 + 1.5 + 1.0, fs       # at the limit, not later
    assert rep["localisation"]["dropout_spans"][0][0] == pytest.approx(14.0, abs=0.1)
    assert not rep["inspection_points_reached"]
    # the vehicle truly came down to the floor within 15 s of the fail-safe (SIH's truth; PX4's
    # own estimate, dead-reckoning without aiding, may never see the ground: docs/gps-denied.md)
    track = Track.from_csv(tmp_path / "track_partial.csv")
    assert track.truth is not None
    after = (track.t > fs["t_s"] + 15.0) & np.isfinite(track.truth[:, 2])
    assert after.any() and np.all(track.truth[after, 2] < 0.3), track.truth[after, 2][:5]
