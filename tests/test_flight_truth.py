"""The simulator's ground truth beside the estimate (``flight.truth``): recorded from
HIL_STATE_QUATERNION into the tlog and the track, reported as the true track's cross-track and
clearance and the estimator error; a recording without truth says it has none."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_flight_client_failures import HOME, short_mission

from flight.client import Timeouts, fly_mission
from flight.mission import mission_from_items
from flight.report import analyse
from flight.sim import launch_vehicle
from flight.tlog import read_tlog
from flight.track import Track
from flight.truth import truth_track

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_built_in_vehicles_truth_is_recorded_and_reported(tmp_path):
    tlog = tmp_path / "f.tlog"
    with launch_vehicle(speedup=4.0, home=HOME, noise=1.0) as v:
        res = fly_mission(short_mission(), v.url, params={"MPC_XY_CRUISE": 2.0}, tlog_path=tlog,
                          timeouts=Timeouts(connect=10.0))
    assert res.track.truth is not None                   # the live track has it
    flight = read_tlog(tlog)                             # and so does the tlog: a replay sees it
    tr = flight.track
    air = tr.airborne()
    assert tr.truth is not None and np.isfinite(tr.truth[air]).all()
    # the built-in vehicle has no estimator: its truth is its estimate, to the 1e-7 degree grid
    # and the 50 ms pairing of the untimed truth messages
    err = np.linalg.norm(tr.pos[air] - tr.truth[air], axis=1)
    assert err.max() < 0.05 and tr.pos[air][:, 2].max() > 1.5
    rep = analyse(tr, mission_from_items(flight.items, tr.home)).report
    t = rep["truth"]
    assert t["available"] and t["samples"] == int(air.sum())
    assert abs(t["cross_track"]["max_m"] - rep["cross_track"]["max_m"]) < 0.05
    assert t["estimator_error"]["3d"]["max_m"] < 0.05 and set(t["estimator_error"]) >= {"east", "north", "up"}
    g = rep["frames"]["global"]
    assert g["available"] and abs(g["cross_track"]["max_m"] - rep["cross_track"]["max_m"]) < 0.05
    # the CSV keeps both series
    back = Track.from_csv(tr.to_csv())
    assert np.allclose(back.truth[air], tr.truth[air], atol=1e-3, equal_nan=True)
    assert back.global_pos is not None


def test_truth_is_relative_to_where_the_vehicle_really_stood_at_arming():
    """An estimator 2 m off at arming still flies the corridor from where it stands: the truth is
    measured from the true start, so only the error that grows after arming counts."""
    lat0, lon0 = 47.397742, 8.545594
    dlat = 1.0 / 111_195.0                       # ~1 m north
    boot = np.arange(0, 10_000, 50.0)
    north = np.where(boot < 5_000, 0.0, (boot - 5_000) / 1000.0)   # armed at 5 s, then 1 m/s north
    samples = [(b, lat0 + n * dlat, lon0, 490.0 + 0.1 * (b >= 5_000)) for b, n in zip(boot, north, strict=True)]
    at = np.array([4_000.0, 5_000.0, 7_500.0, 20_000.0])
    tr = truth_track(samples, at, arm_boot_ms=5_000.0)
    assert tr[1] == pytest.approx([0.0, 0.0, 0.0], abs=0.01)       # the truth at arming is the origin
    assert tr[0] == pytest.approx([0.0, 0.0, -0.1], abs=0.01)      # before arming it stood 0.1 m lower
    assert tr[2, 1] == pytest.approx(2.5, abs=0.02)
    assert np.isnan(tr[3]).all()                                   # no truth near that time


def _without_truth(src: Path, dst: Path) -> Path:
    """``src`` (a gzipped tlog) without its HIL_STATE_QUATERNION packets: what a GCS records from
    a real vehicle, which has no simulated truth to send."""
    import gzip
    import struct

    from pymavlink import mavutil

    raw = dst.with_suffix(".in.tlog")
    raw.write_bytes(gzip.decompress(src.read_bytes()))
    m = mavutil.mavlink_connection(str(raw))
    kept = dropped = 0
    with open(dst, "wb") as out:
        while (msg := m.recv_match(blocking=False)) is not None:
            if msg.get_type() == "HIL_STATE_QUATERNION":
                dropped += 1
                continue
            out.write(struct.pack(">Q", int(round(msg._timestamp * 1e6))) + msg.get_msgbuf())
            kept += 1
    assert dropped > 0 and kept > 0  # the recording had truth, and the rest is kept
    return dst


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_a_recording_without_truth_reports_it_as_absent(tmp_path):
    from flight.replay import replay_tlog

    d = ROOT / "missions" / "flights" / "px4-sih" / "corridor" / "scene1-seed0"
    res = replay_tlog(_without_truth(d / "flight.tlog.gz", tmp_path / "flight.tlog"), d / "path.json")
    assert res.flight.track.truth is None
    assert res.report["truth"]["available"] is False and "no ground truth" in res.report["truth"]["why"]
    assert res.report["frames"]["global"]["available"]      # the GCS view is in every PX4 tlog
