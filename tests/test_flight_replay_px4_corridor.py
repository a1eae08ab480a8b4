"""The product's own missions flown on real PX4 SITL SIH (``benchmarks/fly_px4_scenes.py
--record``): each recording replays to the report the flight wrote, its cross-track trace equals
an independent point-to-polyline measurement (no matching jumps), and the replay checks say
what the README's table says."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pool import map_in_processes

from flight.replay import replay_tlog
from flight.report import segment_distances

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

CORRIDOR = Path(__file__).resolve().parents[1] / "missions" / "flights" / "px4-sih" / "corridor"
FLIGHTS = sorted(p.name for p in CORRIDOR.iterdir() if (p / "flight.tlog.gz").is_file())


def test_there_are_three_flights_of_each_scene():
    assert [f.split("-")[0] for f in FLIGHTS] == ["scene1"] * 3 + ["scene2"] * 3 + ["scene3"] * 3


def _replay_figures(name: str) -> dict:
    """Replay one recording; the report and the largest difference between its cross-track
    trace and the plain distance of every sample to the planned polyline."""
    d = CORRIDOR / name
    res = replay_tlog(d / "flight.tlog.gz", d / "path.json")
    track, a = res.flight.track, res.analysis
    pts = res.mission.local_to_map(track.pos[track.mask("takeoff", "mission")], home=track.home)
    plain = segment_distances(pts, a.planned_map[:-1], a.planned_map[1:]).min(axis=1)
    return {"report": res.report, "trace_vs_plain_m": float(np.max(np.abs(plain - a.xte)))}


@pytest.fixture(scope="module")
def replayed():
    """The nine recordings replayed on both cores at once (reading a 3-minute PX4 tlog with
    pymavlink takes several seconds)."""
    return map_in_processes(_replay_figures, FLIGHTS)


@pytest.mark.parametrize("name", FLIGHTS)
def test_recording_replays_to_its_report_without_matching_jumps(name, replayed):
    d = CORRIDOR / name
    saved = json.loads((d / "report.json").read_text())
    rep = replayed[name]["report"]
    assert rep["cross_track"]["max_m"] == pytest.approx(saved["cross_track"]["max_m"], abs=1e-6)
    assert rep["cross_track"]["rms_m"] == pytest.approx(saved["cross_track"]["rms_m"], abs=1e-6)
    assert rep["clearance"]["min_m"] == pytest.approx(saved["clearance"]["min_m"], abs=1e-6)
    assert replayed[name]["trace_vs_plain_m"] <= 0.05
    # PX4 flew the mission to the end on its first accepted start, every point reached
    assert saved["completed"] and saved["inspection_points_reached"]
    assert saved["flight"]["vehicle"] == "px4-sitl" and saved["flight"]["mission_mode_attempts"] >= 1
    assert "Mission finished" in (d / "px4.log").read_text()


def test_scene1_was_anchored_on_its_lowest_floor():
    saved = json.loads((CORRIDOR / "scene1-seed0" / "report.json").read_text())
    assert saved["anchor"]["mode"] == "lowest-floor" and saved["mission"]["takeoff_alt_m"] > 4.0
