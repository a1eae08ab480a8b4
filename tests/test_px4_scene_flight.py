"""The ``px4`` group: one full scene flight on a real PX4 SITL SIH in real time, held to the
flight targets (cross-track maximum and RMS, clearance), with PX4's own logs kept beside the
report. Skips without ``CORRIDOR_PX4_SITL``."""
from __future__ import annotations

import pytest
from _px4 import PX4_MARKS, plan_scene2

from flight.profile import Profile
from flight.run import TARGET_MAX_XTE_M, TARGET_RMS_XTE_M, fly_plan

pytestmark = PX4_MARKS


@pytest.fixture(scope="module")
def scene_plan():
    return plan_scene2()


def test_scene_flight_meets_the_targets_on_px4(scene_plan, tmp_path):
    rep = fly_plan(scene_plan, "px4-sitl", Profile(), tmp_path)
    assert rep["completed"], rep["end"]
    assert rep["inspection_points_reached"], rep["inspection_points_missed"]
    assert rep["cross_track"]["max_m"] <= TARGET_MAX_XTE_M, rep["worst"]
    assert rep["cross_track"]["rms_m"] <= TARGET_RMS_XTE_M
    assert rep["clearance"]["min_m"] > rep["clearance"]["uav_radius_m"], rep["clearance"]
    assert rep["flight"]["vehicle"] == "px4-sitl"
    # PX4's own logs of the flight are kept beside the report
    assert (tmp_path / "px4.log").stat().st_size > 1000 and (tmp_path / "px4.ulg").stat().st_size > 100_000
    assert "Mission finished" in (tmp_path / "px4.log").read_text()
