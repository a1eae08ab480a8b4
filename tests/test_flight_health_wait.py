"""The start's health wait against a GPS-denied vehicle whose messages come in the order that
failed CI (2026-12-21): PX4 with external vision sets no GPS, flow or vision bit in SYS_STATUS,
and when a SYS_STATUS is the last message before a HEARTBEAT, MAVSDK's ``is_local_position_ok``
(set by each LOCAL_POSITION_NED, cleared by each such SYS_STATUS, reported at HEARTBEAT) reads
False at every heartbeat though the local position streams at 10 Hz. The vehicle here is a few
lines of pymavlink that send exactly that order on every cycle, so the race is not left to a
machine's timing: the old wait timed out on it every time."""
from __future__ import annotations

import asyncio
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from flight.client import FlightSession, Timeouts
from flight.errors import FlightTimeout
from flight.sim import free_udp_port

pytestmark = pytest.mark.slow  # a few seconds of a real MAVSDK connection each

M = mavlink
HOME_E7 = (473977420, 85455940)
#: what PX4 SIH with GPS off reports present and healthy: no GPS bit (and no vision bit, PX4 sets none)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK)


class GpsDeniedVehicle:
    """Sends to ``port`` once a second: SYS_STATUS then HEARTBEAT back to back, then (when
    ``local_position``) LOCAL_POSITION_NED nine times 0.1 s apart, and HOME_POSITION mid-cycle;
    every command is accepted. A plain socket and pymavlink's encoder of the common dialect:
    ``mavutil.mavlink_connection(dialect=...)`` would switch pymavlink's dialect for the whole
    process (later tlog reads in it then see ``UNKNOWN_436``)."""

    def __init__(self, port: int, *, local_position: bool = True):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.addr = ("127.0.0.1", port)
        self.mav = M.MAVLink(self, srcSystem=1, srcComponent=1)
        self.local_position = local_position
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.t0 = time.monotonic()

    def write(self, buf: bytes) -> None:  # pymavlink's MAVLink sends through its file's write
        self.sock.sendto(buf, self.addr)

    def __enter__(self) -> GpsDeniedVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.sock.close()

    def _boot_ms(self) -> int:
        return int((time.monotonic() - self.t0) * 1000)

    def _run(self) -> None:
        mav = self.mav
        while not self._stop.is_set():
            mav.sys_status_send(SENSORS, SENSORS, SENSORS, 200, 16200, 500, 90, 0, 0, 0, 0, 0, 0)
            mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                               0, M.MAV_STATE_STANDBY)
            for i in range(1, 10):
                self._answer_until(time.monotonic() + 0.1)
                if self._stop.is_set():
                    return
                if self.local_position:
                    mav.local_position_ned_send(self._boot_ms(), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                if i == 5:
                    mav.home_position_send(HOME_E7[0], HOME_E7[1], 0, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                           0.0, 0.0, 0.0)
            self._answer_until(time.monotonic() + 0.1)

    def _answer_until(self, end: float) -> None:
        """Read the client's messages until ``end`` (monotonic): commands (the stream rates the
        start asks for after the wait) are acknowledged."""
        while not self._stop.is_set() and (left := end - time.monotonic()) > 0:
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(4096)
            except (TimeoutError, OSError):
                return
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_LONG":
                    self.mav.command_ack_send(m.command, M.MAV_RESULT_ACCEPTED)


async def _wait_healthy(url: str, health_s: float) -> None:
    s = FlightSession(url, Timeouts(connect=10.0, health=health_s), None, False, None, require_gps=False)
    try:
        await s.connect()
        await s.wait_until_healthy()
    finally:
        await s.close()


def test_a_gps_denied_vehicle_streaming_its_local_position_is_ready_whatever_the_message_order():
    port = free_udp_port()
    with GpsDeniedVehicle(port):
        asyncio.run(_wait_healthy(f"udpin://127.0.0.1:{port}", 15.0))   # the old wait raised FlightTimeout here


def test_a_gps_denied_vehicle_without_a_local_position_is_not_ready_and_the_error_says_so():
    port = free_udp_port()
    with GpsDeniedVehicle(port, local_position=False), \
            pytest.raises(FlightTimeout, match=r"not ready within 3 s: home True, local position none received"):
        asyncio.run(_wait_healthy(f"udpin://127.0.0.1:{port}", 3.0))
