"""The built-in vehicle's MAVLink protocols driven in lockstep: messages go through the server's
dispatch table (``VehicleServer.handle``), the vehicle is stepped by hand, and what it sends is
decoded from the bytes it writes. No wall clock is involved, so these are deterministic on any
machine; the client's side over a real socket is in test_flight_client_failures.py."""
from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as M

from flight.sim.params import DEFAULTS
from flight.sim.server import VehicleServer


class _Wire:
    """A vehicle server whose sent bytes are parsed back into messages."""

    def __init__(self) -> None:
        self.srv = VehicleServer(bind=("127.0.0.1", 0), target=("127.0.0.1", 9))
        self.gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.reader = M.MAVLink(None)
        self.sent: list = []
        self.srv._send_raw = self._capture      # the link itself is not under test here

    def _capture(self, buf: bytes) -> None:
        self.sent += self.reader.parse_buffer(bytes(buf)) or []

    def send(self, msg) -> list:
        """Hand ``msg`` to the vehicle as the wire would; the messages it answered with."""
        self.sent = []
        for m in self.srv.mav.parse_buffer(msg.pack(self.gcs)) or []:
            self.srv.handle(m, None)
        return self.sent

    def of_type(self, kind: str) -> list:
        return [m for m in self.sent if m.get_type() == kind]


@pytest.fixture
def wire():
    w = _Wire()
    yield w
    w.srv.link.close()


def test_the_parameter_list_is_every_parameter_once_with_int32_bytewise(wire):
    values = [m for m in wire.send(M.MAVLink_param_request_list_message(1, 1)) if m.get_type() == "PARAM_VALUE"]
    assert [m.param_id for m in values] == list(DEFAULTS)
    assert {m.param_count for m in values} == {len(DEFAULTS)}
    sysid = next(m for m in values if m.param_id == "SYS_AUTOSTART")
    assert sysid.param_type == M.MAV_PARAM_TYPE_INT32 and sysid.param_value != 10040.0   # bytes, not the number
    [answer] = wire.send(M.MAVLink_param_set_message(1, 1, b"NAV_ACC_RAD", 0.75, M.MAV_PARAM_TYPE_REAL32))
    assert answer.param_id == "NAV_ACC_RAD" and answer.param_value == pytest.approx(0.75)
    assert wire.srv.model.params["NAV_ACC_RAD"] == pytest.approx(0.75)


def test_a_mission_uploaded_item_by_item_is_downloaded_unchanged(wire):
    items = [(16, 473977420 + 100 * k, 85455940 + 100 * k, 3.0 + k) for k in range(3)]
    [req] = wire.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    for seq, (cmd, x, y, z) in enumerate(items):
        answer = wire.send(M.MAVLink_mission_item_int_message(1, 1, seq, 6, cmd, 0, 1, 0, 0.5, 0, 0, x, y, z, 0))
    assert [m.type for m in answer if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ACCEPTED]
    [count] = wire.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert count.count == len(items)
    for seq, (cmd, x, y, z) in enumerate(items):
        [it] = wire.send(M.MAVLink_mission_request_int_message(1, 1, seq, 0))
        assert (it.seq, it.command, it.x, it.y, it.z, it.param2) == (seq, cmd, x, y, pytest.approx(z), 0.5)
    [nack] = wire.send(M.MAVLink_mission_request_int_message(1, 1, len(items), 0))
    assert nack.get_type() == "MISSION_ACK" and nack.type == M.MAV_MISSION_INVALID_SEQUENCE


def test_messages_for_another_system_and_unknown_commands(wire):
    assert wire.send(M.MAVLink_param_request_list_message(7, 1)) == []          # not for us: silent
    assert wire.send(M.MAVLink_mission_request_list_message(1, 5, 0)) == []
    [ack] = wire.send(M.MAVLink_command_long_message(1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0))
    assert ack.get_type() == "COMMAND_ACK" and ack.result == M.MAV_RESULT_UNSUPPORTED
    wire.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    # the boot checks (3.6 s) still fail: PX4's reasons, its refusal text, TEMPORARILY_REJECTED
    assert [m.result for m in wire.of_type("COMMAND_ACK")] == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    texts = [m.text for m in wire.of_type("STATUSTEXT")]     # longer than 50 bytes: chunks, as PX4 sends it
    assert texts[0] == "Preflight: estimator still initializing"
    assert "".join(texts[1:]) == "Arming denied: Resolve system health failures first"
    for _ in range(int(4.0 / wire.srv.model.dt)):
        wire.srv.step()
    wire.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    assert [m.result for m in wire.of_type("COMMAND_ACK")] == [M.MAV_RESULT_ACCEPTED]
    assert wire.srv.model.status.armed
