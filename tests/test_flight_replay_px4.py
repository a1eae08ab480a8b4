"""Replay of the real PX4 SITL recordings: the tlog reader against PX4's own track.csv, the
report against summary.json (within 5 cm), and `corridor replay` thresholds."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from flight.geo import GeoPoint
from flight.mission import mission_from_items
from flight.replay import Thresholds, replay_tlog
from flight.report import analyse, summary_figures
from flight.tlog import read_tlog

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

FLIGHTS = Path(__file__).resolve().parents[1] / "missions" / "flights" / "px4-sih"
NAMES = ["zigzag_1p5", "stairs_1p0", "dense_curve_2p0", "corner_5p0_stock", "zigzag_1p5_repeat"]


@pytest.fixture(scope="module")
def flights():
    out = {}
    for n in NAMES:
        d = FLIGHTS / n
        items = json.loads((d / "mission_items.json").read_text())["items"]
        home = GeoPoint.from_dict(json.loads((d / "mission.json").read_text())["home"])
        fl = read_tlog(d / "flight.tlog", items=items)
        out[n] = (fl, mission_from_items(items, home, name=n), json.loads((d / "summary.json").read_text()))
    return out


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.slow
def test_tlog_reader_agrees_with_px4_track_csv(flights, name):
    fl, _, _ = flights[name]
    rows = list(csv.DictReader((FLIGHTS / name / "track.csv").open()))
    tr = fl.track
    assert len(tr) == len(rows)
    t_ref = np.array([float(r["t_s"]) for r in rows])
    assert np.abs(tr.t - t_ref).max() < 0.03  # same boot-time clock, arming within one 20 ms sample
    ned = np.array([[float(r["north_m"]), float(r["east_m"]), float(r["down_m"])] for r in rows])
    enu_from_origin = np.stack([ned[:, 1], ned[:, 0], -ned[:, 2]], axis=1)
    assert np.abs(tr.pos + tr.home_offset - enu_from_origin).max() < 1e-3
    mismatched = sum(a != r["phase"] for a, r in zip(tr.phase, rows, strict=True))
    assert mismatched <= 6  # only at the phase boundaries (one or two samples each)
    seq_ref = np.array([int(r["mission_seq"]) if r["mission_seq"] else -1 for r in rows])
    assert np.mean(tr.mission_seq == seq_ref) > 0.99


@pytest.mark.parametrize("name", NAMES)
def test_report_matches_summary_within_5cm(flights, name):
    fl, mission, summary = flights[name]
    got = summary_figures(fl.track, mission)
    ref = summary["deviation_from_planned_path"]["mission_window"]
    for k in ("horizontal_max_m", "horizontal_rms_m", "horizontal_mean_m", "3d_max_m", "3d_rms_m",
              "altitude_error_max_abs_m", "altitude_error_rms_m"):
        assert abs(got[k] - ref[k]) <= 0.05, (k, got[k], ref[k])
    assert abs(got["samples"] - ref["samples"]) <= 3


@pytest.mark.parametrize("name", NAMES)
def test_waypoint_figures_match_summary(flights, name):
    fl, mission, summary = flights[name]
    rep = analyse(fl.track, mission).report
    wps = rep["waypoints"][1:]  # index 0 is the takeoff point
    assert len(wps) == len(summary["waypoints"])
    for got, ref in zip(wps, summary["waypoints"], strict=True):
        assert got["seq"] == ref["seq"]
        assert abs(got["closest_3d_m"] - ref["closest_approach_3d_m"]) <= 0.05
        assert abs(got["closest_horizontal_m"] - ref["closest_approach_horizontal_m"]) <= 0.05
        if ref["reached_reported_by_own_message"]:
            # untimed messages take the boot time of the latest timed one before them; UDP
            # batching makes that up to a few 50 Hz samples off from the recorder's mapping
            assert abs(got["reported_reached_t_s"] - ref["reached_t_s"]) <= 0.25
    assert abs(rep["flight_time_s"] - summary["events_t_s"]["disarmed_heartbeat"]) < 0.1


def test_progress_aware_report_of_the_excursion(flights):
    fl, mission, summary = flights["zigzag_1p5_repeat"]
    rep = analyse(fl.track, mission).report
    # the vehicle missed WP5 (seq 6) and flew west while still flying towards it: the sample is
    # attributed to the leg into WP5, and its distance is to the nearest segment around the
    # active item, which here is the recording's own point-to-polyline figure (no matching jump)
    assert rep["worst"]["leg_name"] == "WP4 -> WP5" and rep["worst"]["mission_seq"] == 6
    assert rep["cross_track"]["max_m"] == pytest.approx(
        summary["deviation_from_planned_path"]["mission_window"]["3d_max_m"], abs=0.05)
    assert rep["flown_length_mission_m"] > 1.8 * rep["planned_length_m"]


@pytest.mark.slow
def test_replay_of_the_excursion_fails_and_says_where():
    d = FLIGHTS / "zigzag_1p5_repeat"
    res = replay_tlog(d / "flight.tlog", d / "mission_items.json", thresholds=Thresholds(max_xte=1.0))
    assert not res.passed and len(res.failures) == 1
    msg = res.failures[0]
    assert "exceeds 1.0 m" in msg and "WP4 -> WP5" in msg and "t=57" in msg and "position (" in msg


@pytest.mark.parametrize("name", [n for n in NAMES if n != "zigzag_1p5_repeat"])
@pytest.mark.slow
def test_other_recordings_pass_reasonable_thresholds(name, tmp_path):
    d = FLIGHTS / name
    res = replay_tlog(d / "flight.tlog", d / "mission.json", thresholds=Thresholds(max_xte=1.6, max_xte_rms=0.5), out_dir=tmp_path)
    assert res.passed, res.failures
    saved = json.loads((tmp_path / "report.json").read_text())
    assert saved["passed"] and saved["cross_track"]["max_m"] == pytest.approx(res.report["cross_track"]["max_m"])
    assert (tmp_path / "report.png").stat().st_size > 10_000 and (tmp_path / "track.csv").is_file()


@pytest.mark.slow
def test_cli_replay_exit_codes(capsys):
    from cli.main import main

    d = FLIGHTS / "zigzag_1p5_repeat"
    assert main(["replay", str(d / "flight.tlog"), "--plan", str(d / "mission_items.json"), "--max-xte", "1.0"]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "WP4 -> WP5" in out
    d = FLIGHTS / "corner_5p0_stock"
    assert main(["replay", str(d / "flight.tlog"), "--plan", str(d / "mission_items.json"), "--max-xte", "1.6",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["passed"] and rep["mode"] == "progress"
    assert main(["replay", str(d / "missing.tlog"), "--plan", str(d / "mission_items.json")]) == 2
    assert "no such tlog" in capsys.readouterr().err
