"""The odometry feed's MAVLink side against a stand-in for PX4's SIH link on loopback UDP: what
it asks PX4 for, the origin it sets, the ODOMETRY it sends (position = truth + error, delayed by
the latency, with its covariance), and the landing it commands when its fixes stop in flight.
The flight behaviour itself is tested on real PX4 (tests/test_px4_gps_denied.py)."""
from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flight.odometry import ORIGIN_ALT_M, OdometryFeed
from flight.odometry_model import OdometryErrorModel

LAT, LON, ALT = 47.3977432, 8.5455942, 489.4


class FakePx4:
    """Sends heartbeats and SIH truth like PX4's SIH link; collects what the feed sends."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.0)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
        self.rx = mavlink.MAVLink(None)
        self.got: list[tuple[float, object]] = []
        self.feed_addr = None

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.feed_addr)

    def heartbeat(self, armed: bool) -> None:
        mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, mode, 0, 3))

    def truth(self, north: float) -> None:
        lat = LAT + math.degrees(north / 6371000.0)
        # moving north at 1 m/s (vx in cm/s), as run_for moves it
        self.send(self.mav.hil_state_quaternion_encode(0, [1, 0, 0, 0], 0, 0, 0, int(lat * 1e7), int(LON * 1e7),
                                                       int(ALT * 1000), 100, 0, 0, 0, 0, 0, 0, 0))

    def origin_reply(self, alt_mm: int) -> None:
        self.send(self.mav.gps_global_origin_encode(int(LAT * 1e7), int(LON * 1e7), alt_mm, 0))

    def drain(self) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (TimeoutError, BlockingIOError):
                return
            for m in self.rx.parse_buffer(data) or []:
                self.got.append((time.monotonic(), m))

    def of(self, kind: str) -> list:
        return [(t, m) for t, m in self.got if m.get_type() == kind]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_for(px4: FakePx4, seconds: float, north0: float, armed: bool, truth: bool = True) -> float:
    """Heartbeat at 2 Hz, truth at 50 Hz moving north at 1 m/s; returns the last north."""
    t0 = time.monotonic()
    north, k = north0, 0
    while time.monotonic() - t0 < seconds:
        if k % 25 == 0:
            px4.heartbeat(armed)
        if truth:
            px4.truth(north)
            north += 0.02
        px4.drain()
        k += 1
        time.sleep(0.02)
    px4.drain()
    return north


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_feed_sets_the_origin_sends_delayed_noisy_odometry_and_lands_when_it_stops():
    model = OdometryErrorModel(noise_m=0.01, bias_sigma_m=0.0, latency_s=0.1, latency_jitter_s=0.0,
                               max_dropout_s=0.6, seed=4)
    px4 = FakePx4()
    feed = OdometryFeed(0, model, ports=(px4.port, free_port()))
    px4.feed_addr = feed.bind_addr
    feed.start()
    try:
        run_for(px4, 1.2, 0.0, armed=False, truth=False)     # heartbeats only: the feed asks for the streams
        north = run_for(px4, 1.5, 0.0, armed=False)
        # it asked for the truth and the estimate at its rates and set the origin at the first truth, altitude 0
        intervals = {(int(m.param1), m.param2) for _, m in px4.of("COMMAND_LONG")
                     if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL}
        assert (115, 1e6 / model.rate_hz) in intervals and (32, 20000.0) in intervals
        assert all(m.target_system == 3 for _, m in px4.of("COMMAND_LONG"))
        origins = [m for _, m in px4.of("SET_GPS_GLOBAL_ORIGIN")]
        assert origins and origins[0].latitude == int(LAT * 1e7) and origins[0].altitude == int(ORIGIN_ALT_M)
        px4.origin_reply(int(ORIGIN_ALT_M))
        north = run_for(px4, 1.5, north, armed=True)
        odo = [m for _, m in px4.of("ODOMETRY")]
        assert len(odo) > 80
        x = np.array([m.x for m in odo])
        # north = truth + noise, 0.1 s (5 truth samples) behind the truth sent last
        assert abs(x[-1] - (north - 0.02 * 6)) < 0.06
        steps = np.diff(x)
        assert 0.003 < np.std(steps - 0.02) / math.sqrt(2) < 0.02     # 1 cm white noise
        m = odo[-1]
        assert m.frame_id == mavlink.MAV_FRAME_LOCAL_NED and m.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_VISION
        assert m.pose_covariance[0] == np.float32(model.position_std()[0] ** 2)
        # the velocity too (NED, the truth's 1 m/s north plus the model's noise), with its variance
        assert m.child_frame_id == mavlink.MAV_FRAME_LOCAL_NED
        vx = np.array([o.vx for o in odo])
        assert abs(vx.mean() - 1.0) < 0.03 and 0.02 < vx.std() < 0.08 and abs(m.vy) < 0.3
        assert m.velocity_covariance[0] == np.float32(model.velocity_noise_m_s ** 2)
        assert feed.origin_confirmed
        # armed, and the truth stops: after max_dropout_s the feed commands a landing
        t_stop = time.monotonic()
        run_for(px4, 1.5, north, armed=True, truth=False)
        lands = [t for t, m in px4.of("COMMAND_LONG") if m.command == mavlink.MAV_CMD_NAV_LAND]
        assert lands and 0.6 <= lands[0] - t_stop <= 1.2, [round(t - t_stop, 2) for t in lands]
        assert feed.failsafe is not None and feed.failsafe["action"] == "land"
    finally:
        feed.stop()
        px4.sock.close()


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_no_landing_before_arming_and_no_odometry_in_record_only_mode():
    px4 = FakePx4()
    feed = OdometryFeed(0, OdometryErrorModel(max_dropout_s=0.3), send=False, ports=(px4.port, free_port()))
    px4.feed_addr = feed.bind_addr
    feed.start()
    try:
        run_for(px4, 1.0, 0.0, armed=False)
        px4.origin_reply(int(ALT * 1000))
        run_for(px4, 1.0, 0.0, armed=False, truth=False)
        assert not px4.of("ODOMETRY") and not px4.of("SET_GPS_GLOBAL_ORIGIN")
        assert not [m for _, m in px4.of("COMMAND_LONG") if m.command == mavlink.MAV_CMD_NAV_LAND]
        assert feed.origin == (LAT, LON, ALT) and feed.failsafe is None
    finally:
        feed.stop()
        px4.sock.close()
