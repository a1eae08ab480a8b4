"""The MAVSDK client against the built-in vehicle: every failure gives its clear FlightError, and
a normal flight records a usable track, a verified upload and a tlog pymavlink reads."""
from __future__ import annotations

import time

import numpy as np
import pytest

from flight.client import Timeouts, fly_mission
from flight.errors import ArmingDenied, LandedEarly, LinkLost, NoVehicle, UploadRejected
from flight.geo import deg_to_e7
from flight.mission_items import make_item
from flight.sim import free_udp_port, launch_vehicle
from flight.sim.faults import Faults

HOME = (47.397742, 8.545594, 489.4)


def short_mission() -> list[dict]:
    """Takeoff to 2 m, speed 2 m/s, two waypoints 3 m apart (north, then east)."""
    from flight.geo import MapProjection

    proj = MapProjection(HOME[0], HOME[1])
    pts = [(3.0, 0.0, 2.0), (3.0, 3.0, 2.0)]   # north, east, up
    items = [make_item(0, 22, 6, deg_to_e7(HOME[0]), deg_to_e7(HOME[1]), 2.0, param4=float("nan"), current=1),
             make_item(1, 178, 2, param1=1.0, param2=2.0, param3=-1.0)]
    for n, e, u in pts:
        lat, lon = proj.reproject(n, e)
        items.append(make_item(len(items), 16, 6, deg_to_e7(float(lat)), deg_to_e7(float(lon)), u, param2=0.5,
                               param4=float("nan")))
    return items


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_no_vehicle_is_a_clear_error_within_the_timeout():
    port = free_udp_port()
    t0 = time.monotonic()
    with pytest.raises(NoVehicle, match=rf"no MAVLink vehicle answered on udpin://127\.0\.0\.1:{port} within 2 s"):
        fly_mission(short_mission(), f"udpin://127.0.0.1:{port}", timeouts=Timeouts(connect=2.0))
    assert time.monotonic() - t0 < 10.0


@pytest.mark.slow
def test_rejected_upload_reports_the_mavlink_result_code():
    with launch_vehicle(speedup=5.0, home=HOME, faults=Faults(reject_upload="MAV_MISSION_NO_SPACE")) as v:
        with pytest.raises(UploadRejected, match="MAV_MISSION_NO_SPACE") as ei:
            fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0))
    assert ei.value.result == 4   # MAV_MISSION_NO_SPACE


@pytest.mark.slow
def test_an_upload_that_times_out_unanswered_is_sent_again():
    """MAVSDK sends MISSION_COUNT five times before its transfer times out; a vehicle silent to the
    first six (a starved machine) gets the mission on the client's second upload, and a vehicle
    that never answers ends the flight after UPLOAD_ATTEMPTS with MAVSDK's TIMEOUT, not a refusal."""
    with launch_vehicle(speedup=10.0, home=HOME, faults=Faults(ignore_mission_counts=6)) as v:
        res = fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0))
    assert res.meta["events"]["upload_attempts"] == 2
    assert res.track.reached                                 # flown after the repeat
    with launch_vehicle(speedup=10.0, home=HOME, faults=Faults(ignore_mission_counts=10_000)) as v:
        with pytest.raises(UploadRejected, match="no MISSION_ACK seen, MAVSDK result TIMEOUT"):
            fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0))


@pytest.mark.slow
def test_unsupported_command_is_rejected_by_the_vehicle_itself():
    items = short_mission()
    items[2]["command"] = 31000   # not a command the vehicle knows
    with launch_vehicle(speedup=5.0, home=HOME) as v:
        with pytest.raises(UploadRejected, match="MAV_MISSION_UNSUPPORTED"):
            fly_mission(items, v.url, timeouts=Timeouts(connect=10.0))


@pytest.mark.slow
def test_arming_denied():
    """A vehicle whose pre-arm check never passes says so as PX4 does, in every report at once
    (HEARTBEAT MAV_STATE_UNINIT, SYS_STATUS without the pre-arm bit, the check's words when asked):
    the client never sends an arm and ends the start with the vehicle's own reason. The arming
    budget is short (as in test_flight_start_sequence's never-armable vehicle): the default 30 s
    is a wait for checks that pass later, and this vehicle's never do."""
    with launch_vehicle(speedup=5.0, home=HOME, faults=Faults(deny_arming=True)) as v:
        with pytest.raises(ArmingDenied, match=r"not ready to arm .*its health report says MAV_STATE_UNINIT, pre-arm "
                                               r"check failing; vehicle says: Preflight Fail: arming denied by fault "
                                               r"injection") as ei:
            fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0, arming=3.0))
    assert ei.value.result == "NOT_READY"


@pytest.mark.slow
def test_link_lost_mid_flight_keeps_the_partial_track():
    with launch_vehicle(speedup=5.0, home=HOME, faults=Faults(link_loss_after_s=9.0)) as v:
        with pytest.raises(LinkLost, match="telemetry stopped") as ei:
            fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0, link=2.0))
    tr = ei.value.track
    assert tr is not None and len(tr) > 50
    t_air = tr.t[tr.airborne()]
    # the track runs from before arming to the moment the vehicle went silent (9 s after arming)
    assert t_air.min() <= 0.5 and 8.0 <= t_air.max() <= 9.5
    assert tr.pos[tr.airborne()][:, 2].max() > 1.0      # it was climbing / flying when the link went


@pytest.mark.slow
def test_a_vehicle_that_lands_by_itself_mid_mission_is_not_a_completed_flight():
    """PX4 SIH once lost its simulated baro and compass after take-off, failsafe-landed and
    disarmed; the client ended as after a finished mission and the report said "completed"."""
    with launch_vehicle(speedup=5.0, home=HOME, faults=Faults(failsafe_land_after_s=4.0)) as v:
        with pytest.raises(LandedEarly, match="landed and disarmed by itself at mission item .*Failsafe activated") as ei:
            fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0))
    tr = ei.value.track
    assert tr is not None and tr.pos[:, 2].max() > 0.05  # the flight until the landing is kept (it had lifted off)


@pytest.mark.slow
def test_normal_flight_records_track_and_tlog(tmp_path):
    from pymavlink import mavutil

    tlog = tmp_path / "f.tlog"
    with launch_vehicle(speedup=8.0, home=HOME) as v:
        res = fly_mission(short_mission(), v.url, params={"MPC_XY_CRUISE": 2.0, "NAV_MC_ALT_RAD": 0.3, "MPC_YAW_MODE": 0},
                          tlog_path=tlog, timeouts=Timeouts(connect=10.0))
    tr = res.track
    assert res.params_set == {"MPC_XY_CRUISE": 2.0, "NAV_MC_ALT_RAD": pytest.approx(0.3), "MPC_YAW_MODE": 0.0}
    assert {2, 3} <= set(res.reached)                    # both waypoints (seq 2, 3) reported reached
    air = tr.airborne()
    t = tr.t[air]
    assert np.median(np.diff(t)) <= 0.1                    # >= 10 Hz in vehicle time
    # the track passes the two waypoints (ENU relative to home) within their 0.5 m radius
    for wp in ([0.0, 3.0, 2.0], [3.0, 3.0, 2.0]):
        assert np.min(np.linalg.norm(tr.pos[air][:, :2] - np.array(wp[:2]), axis=1)) < 0.5
    assert set(tr.phase) >= {"pre_arm", "takeoff", "mission", "land"}
    assert tr.phase[-1] == "disarmed"
    assert tr.meta["events"]["disarm"] > tr.meta["events"]["land_command"] > tr.meta["events"]["last_waypoint_reached"]
    # the tlog is standard: pymavlink reads it without BAD_DATA and sees the vehicle's stream
    m = mavutil.mavlink_connection(str(tlog))
    types = {}
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        types[msg.get_type()] = types.get(msg.get_type(), 0) + 1
    assert "BAD_DATA" not in types
    assert types.get("LOCAL_POSITION_NED", 0) > 100 and types.get("MISSION_ITEM_REACHED", 0) >= 2
    assert types.get("HEARTBEAT", 0) > 5
