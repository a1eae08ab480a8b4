"""The estimator error of a PX4 SITL flight is read from PX4's own ULog (``flight.truth.UlogTruth``):
there the estimate (``vehicle_local_position``) and SIH's truth (``vehicle_local_position_groundtruth``)
are stamped when PX4 sampled them, while the tlog's truth (``HIL_STATE_QUATERNION``) has no time of
its own and the error at "one instant" mixes in where the vehicle moved meanwhile.

The recording is a real GPS-denied PX4 SIH flight of scene 2 (seed 1, 2026-12-21,
``benchmarks/fly_px4_scenes.py --gps off``); its ULog is cut to the two topics (pyulog's
``write_ulog``), nothing else changed."""
from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from flight.replay import replay_tlog
from flight.truth import ULOG_ESTIMATE, ULOG_TRUTH, read_ulog_truth

pytestmark = pytest.mark.slow  # replays a 3-minute PX4 tlog

FLIGHT = Path(__file__).resolve().parents[1] / "missions" / "flights" / "px4-sih" / "gps-denied" / "scene2-seed1"
AXES = ("east", "north", "up")


@pytest.fixture(scope="module")
def replays():
    with_ulog = replay_tlog(FLIGHT / "flight.tlog.gz", FLIGHT / "path.json", ulog=FLIGHT / "px4-truth.ulg.gz")
    tlog_only = replay_tlog(FLIGHT / "flight.tlog.gz", FLIGHT / "path.json")
    return with_ulog, tlog_only


def test_the_estimator_error_comes_from_the_ulog_when_there_is_one(replays):
    with_ulog, tlog_only = replays
    e, t = with_ulog.report["truth"]["estimator_error"], tlog_only.report["truth"]["estimator_error"]
    assert e["source"].startswith("PX4's ULog") and t["source"].startswith("the tlog")
    assert e["samples"] == t["samples"] > 2000          # the same airborne instants
    # the tlog's untimed truth made east (the flight's main direction) look three times worse
    assert t["east"]["rms_m"] > 2 * e["east"]["rms_m"], (t["east"], e["east"])
    # within the target on this flight (map localisation, 2 cm noise, bias <= 5 cm)
    for ax in AXES:
        assert e[ax]["rms_m"] <= 0.05 and e[ax]["max_m"] <= 0.15, (ax, e[ax])
    # the true track itself (cross-track, clearance) is the tlog's in both
    assert with_ulog.report["truth"]["cross_track"] == tlog_only.report["truth"]["cross_track"]


def test_the_ulog_error_is_estimate_minus_truth_at_the_tracks_instants_in_the_arming_frame(replays):
    """An independent reading of the same ULog: at the 3-D worst instant, the estimate and the truth
    interpolated from the raw topics, each relative to arming, differ by what the report says."""
    with_ulog, _ = replays
    arm_ms = with_ulog.flight.arm_boot_ms
    err = with_ulog.report["truth"]["estimator_error"]
    with gzip.open(FLIGHT / "px4-truth.ulg.gz", "rb") as fh:
        topics = {d.name: d.data for d in ULog(fh, [ULOG_ESTIMATE, ULOG_TRUTH]).data_list}

    def enu_rel(topic: str, t_us: float) -> np.ndarray:
        d = topics[topic]
        at = [np.interp([t_us, arm_ms * 1000.0], d["timestamp"], d[k]) for k in ("y", "x", "z")]
        return np.array([at[0][0] - at[0][1], at[1][0] - at[1][1], -(at[2][0] - at[2][1])])

    t_worst = arm_ms * 1000.0 + err["3d"]["t_s"] * 1e6
    d = enu_rel(ULOG_ESTIMATE, t_worst) - enu_rel(ULOG_TRUTH, t_worst)
    assert float(np.linalg.norm(d)) == pytest.approx(err["3d"]["max_m"], abs=0.002)


def test_no_ulog_or_a_foreign_file_falls_back_to_the_tlog(tmp_path):
    assert read_ulog_truth(None, 1000.0) is None
    assert read_ulog_truth(tmp_path / "missing.ulg", 1000.0) is None
    (tmp_path / "bad.ulg").write_bytes(b"not a ulog at all" * 10)
    assert read_ulog_truth(tmp_path / "bad.ulg", 1000.0) is None
    assert read_ulog_truth(FLIGHT / "px4-truth.ulg.gz", None) is None     # no arming time: no frame
