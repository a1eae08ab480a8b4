"""The ``px4`` group's scene flights on real PX4 SITL SIH, GPS-denied as a corridor UAV flies:
the product boots PX4 with GPS and barometer fusion off and feeds it the simulated LiDAR
localisation (flight.odometry). One full scene flown at the default error model and held to the
flight targets on both the estimated and SIH's true track (cross-track, clearance, estimator
error), PX4's own logs kept beside the report; and a dropout longer than the error model allows,
which must land the vehicle and end the flight saying so. The two flights run at the same time
(two PX4 instances, each flight in a thread of its own, as the service runs its flights), so the
file takes one scene flight's time, about 2.5 minutes.

Why the group's full scene flight is GPS-denied: with GPS and baro, SIH's own estimate is up to
1.2 m off its truth, mostly in height (README, "On real PX4 SITL"): a flight held to a 0.5 m
target on that estimate passes or fails on SIH's GPS noise (a CI run failed at 0.73 m, 0.31 m
horizontal), and its true track is not within the targets at all. PX4 with GPS is flown by
test_px4_sitl.py (starts, a hop with the corridor profile) and test_px4_ctrl_c.py (the stop)."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest
from _px4 import PX4_MARKS

pytestmark = PX4_MARKS

#: a regression bound on the estimator error, above the issue's target (RMS <= 0.05 m, max
#: <= 0.15 m per axis), which the nine-flight table checks (README): read from PX4's ULog the
#: nine GPS-denied flights of 2026-12-21 reached RMS 0.022-0.052 m and max 0.068-0.181 m per axis,
#: scene 1's three at most 0.047 / 0.144 m; one flight is not a sample to hold a 0.15 m maximum to.
MAX_EST_RMS_M, MAX_EST_ERR_M, MAX_TRUE_XTE_M = 0.07, 0.20, 0.5
DROPOUT_START_S, MAX_DROPOUT_S = 14.0, 1.5
LANDED_WITHIN_S = 40.0   # after the fail-safe, on the truth


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """Both flights started at once; each test takes its own's outcome (report or exception)."""
    import argparse

    from cli.fly_cmd import _plan_scene
    from flight.client import Timeouts
    from flight.odometry_model import OdometryErrorModel, TimeWindow
    from flight.profile import Profile
    from flight.run import fly_plan
    from flight.vehicles import VehicleSpec

    plan = _plan_scene("scene1", argparse.Namespace(population=60, iterations=60, waypoints=8, seed=0))
    dirs = {k: tmp_path_factory.mktemp(k) for k in ("map", "dropout")}
    model = OdometryErrorModel(dropouts=[TimeWindow(start_s=DROPOUT_START_S, end_s=600.0)],
                               max_dropout_s=MAX_DROPOUT_S)
    with ThreadPoolExecutor(2, thread_name_prefix="px4-flight") as pool:
        futures = {"map": pool.submit(fly_plan, plan, VehicleSpec("px4-sitl", gps="off"), Profile(), dirs["map"]),
                   "dropout": pool.submit(fly_plan, plan, VehicleSpec("px4-sitl", gps="off", odometry=model), Profile(),
                                          dirs["dropout"], timeouts=Timeouts(flight=300.0, land=30.0))}
        for f in futures.values():
            f.exception()           # wait for both inside the pool
    yield {k: (futures[k], dirs[k]) for k in futures}


def test_gps_denied_scene_flight_meets_the_targets_on_the_estimate_and_the_truth(flights):
    from flight.run import TARGET_MAX_XTE_M, TARGET_RMS_XTE_M

    future, out = flights["map"]
    rep = future.result()
    assert rep["completed"], rep["end"]
    assert rep["inspection_points_reached"], rep["inspection_points_missed"]
    assert rep["flight"]["vehicle"] == "px4-sitl"
    assert rep["cross_track"]["max_m"] <= TARGET_MAX_XTE_M, rep["worst"]
    assert rep["cross_track"]["rms_m"] <= TARGET_RMS_XTE_M
    assert rep["clearance"]["min_m"] > rep["clearance"]["uav_radius_m"], rep["clearance"]
    loc = rep["localisation"]
    assert loc["gps"] == "off" and loc["origin_confirmed"] and loc["failsafe"] is None and loc["dropped"] == 0
    assert 30.0 <= loc["rate_hz"] <= 52.0, loc["rate_hz"]
    err = loc["estimator_error"]
    assert err == rep["truth"]["estimator_error"]       # one definition, read by the localisation section
    assert err["source"].startswith("PX4's ULog"), err["source"]     # estimate and truth on PX4's own clock
    for ax in ("east", "north", "up"):
        assert err[ax]["rms_m"] <= MAX_EST_RMS_M, (ax, err)
        assert err[ax]["max_m"] <= MAX_EST_ERR_M, (ax, err)
    true = loc["true_track"]
    assert true["cross_track"]["max_m"] <= MAX_TRUE_XTE_M, true
    assert true["cross_track"]["rms_m"] <= TARGET_RMS_XTE_M, true
    assert true["clearance"]["min_m"] >= true["clearance"]["uav_radius_m"], true
    # PX4 booted GPS-denied: its console shows the product's estimator parameters and the origin it set
    assert (out / "px4.log").stat().st_size > 1000 and (out / "px4.ulg").stat().st_size > 100_000
    log = (out / "px4.log").read_text()
    assert "Mission finished" in log
    assert "EKF2_GPS_CTRL: curr: 7 -> new: 0" in log and "EKF2_HGT_REF: curr: 1 -> new: 3" in log
    assert "EKF2_ACC_NOISE: curr: 0.3500 -> new: 1.0000" in log
    assert "New NED origin" in log


def test_a_long_dropout_lands_the_vehicle_and_ends_the_flight(flights):
    import numpy as np

    from flight.errors import LocalisationLost
    from flight.track import Track

    future, out = flights["dropout"]
    exc = future.exception()
    assert isinstance(exc, LocalisationLost) and "no localisation for" in str(exc), exc
    rep = exc.report
    assert rep["completed"] is False and rep["end"].startswith("LocalisationLost")
    fs = rep["localisation"]["failsafe"]
    assert fs["action"] == "land" and fs["land_acked"], fs
    assert DROPOUT_START_S + MAX_DROPOUT_S <= fs["t_s"] <= DROPOUT_START_S + MAX_DROPOUT_S + 1.0, fs  # at the limit
    assert rep["localisation"]["dropout_spans"][0][0] == pytest.approx(DROPOUT_START_S, abs=0.1)
    assert not rep["inspection_points_reached"]
    # the vehicle truly came down to the floor and stayed there (SIH's truth; PX4's own estimate,
    # dead-reckoning without aiding, may never see the ground: docs/gps-denied.md). How soon is
    # PX4's: from 4.4 m it took 8-15 s when the height estimate held, 24 s when it drifted 5 m
    # below the truth within 10 s and PX4 hovered until its own "Failsafe: blind land"
    # (fresh-clone px4 run, 2026-12-21); LANDED_WITHIN_S bounds that.
    track = Track.from_csv(out / "track_partial.csv")
    assert track.truth is not None
    known = (track.t > fs["t_s"]) & np.isfinite(track.truth[:, 2])
    t, z = track.t[known], track.truth[known, 2]
    high = np.flatnonzero(z >= 0.3)
    assert len(high) < len(z), f"never down: truth {z[-5:]} m at the end ({t[-1]:.1f} s)"
    down_at = t[high[-1] + 1] if len(high) else t[0]     # from then on below 0.3 m to the end
    assert down_at - fs["t_s"] <= LANDED_WITHIN_S, (down_at, fs)
