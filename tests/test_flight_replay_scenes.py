"""Replay the recorded flights of the benchmark scenes (flown with `corridor fly` on the built-in
vehicle, noise off, default corridor profile): the issue's targets must hold in the replay, and
the replay must agree with the report `corridor fly` wrote at the time."""
import json
from pathlib import Path

import pytest

from flight.replay import Thresholds, replay_tlog

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

FLIGHTS = Path(__file__).resolve().parents[1] / "missions" / "flights"
SCENE_FLIGHTS = sorted(p for p in FLIGHTS.glob("scene*") if (p / "flight.tlog").is_file())


def test_scene_flights_are_committed():
    assert [p.name for p in SCENE_FLIGHTS] == ["scene1", "scene2", "scene3"]


@pytest.mark.parametrize("folder", SCENE_FLIGHTS, ids=lambda p: p.name)
@pytest.mark.slow
def test_replay_meets_the_targets(folder, tmp_path):
    plan = json.loads((folder / "path.json").read_text())
    res = replay_tlog(folder / "flight.tlog", folder / "path.json", thresholds=Thresholds(max_xte=0.5), out_dir=tmp_path)
    rep = res.report
    assert res.passed, res.failures
    assert rep["inspection_points_reached"]
    assert rep["clearance"]["min_m"] > plan["uav_radius"]
    assert "items from the tlog's mission upload" in res.notes
    flown = json.loads((folder / "report.json").read_text())
    assert flown["inspection_points_reached"] == rep["inspection_points_reached"]
    assert abs(flown["flight_time_s"] - rep["flight_time_s"]) < 0.5
    assert abs(flown["cross_track"]["max_m"] - rep["cross_track"]["max_m"]) < 0.1
    assert abs(flown["clearance"]["min_m"] - rep["clearance"]["min_m"]) < 0.1
    assert (tmp_path / "report.png").stat().st_size > 20_000
