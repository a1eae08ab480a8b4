"""The built-in vehicle's MAVLink commands (COMMAND_LONG / COMMAND_INT, PX4's commander side of
``MavlinkReceiver``): ``on_command_long`` / ``on_command_int`` unpack the message into the seven
params and ``run_command`` answers it; one small handler per command,
``COMMAND_HANDLERS[cmd](server, cmd, params)``, each answering with a COMMAND_ACK the way PX4 does
(its result codes for a refused arm, mode switch or takeoff)."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from flight.sim.arming_checks import ARM_DENIED_TEXT
from flight.sim.telemetry import STREAMABLE
from flight.sim.vocabulary import FORCE_DISARM_MAGIC, MODE_AUTO, SUB_MISSION

if TYPE_CHECKING:
    from flight.sim.server import VehicleServer

M = mavlink


def ack(srv: VehicleServer, cmd: int, ok: bool, refused: int = M.MAV_RESULT_TEMPORARILY_REJECTED) -> None:
    srv.command_ack(cmd, M.MAV_RESULT_ACCEPTED if ok else refused)


def arm_disarm(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    m = srv.model
    if p[0] >= 0.5:
        if srv.faults.no_home:
            srv.statustext("Arming denied: no GPS fix / home position", M.MAV_SEVERITY_CRITICAL)
            srv.command_ack(cmd, M.MAV_RESULT_DENIED)
            return
        failing = [] if m.status.armed else srv.arming_failures()
        if failing:          # PX4's commander: the failing checks as events, then the refusal
            report_checks(srv, failing)
            srv.statustext(ARM_DENIED_TEXT, M.MAV_SEVERITY_CRITICAL)
            srv.command_ack(cmd, M.MAV_RESULT_TEMPORARILY_REJECTED)
            return
        ok, why = m.arm()
    else:
        ok, why = m.disarm(force=abs(p[1] - FORCE_DISARM_MAGIC) < 0.5)
    if not ok:
        srv.statustext(why, M.MAV_SEVERITY_CRITICAL)
    srv.flush_events()
    ack(srv, cmd, ok)


def report_checks(srv: VehicleServer, failing: list[str]) -> None:
    """The failing arming checks, one warning each (PX4 sends them as events)."""
    for why in failing:
        srv.statustext(why, M.MAV_SEVERITY_WARNING)


def run_prearm_checks(srv: VehicleServer, cmd: int, _p: list[float]) -> None:
    """PX4 runs its checks and reports every failing one (commander ``update(true)``)."""
    srv.command_ack(cmd, M.MAV_RESULT_ACCEPTED)
    report_checks(srv, srv.arming_failures())


def set_mode(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    ok = srv.model.set_mode(int(p[1]), int(p[2])) if int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else False
    srv.flush_events()
    ack(srv, cmd, ok, M.MAV_RESULT_DENIED)


def mission_start(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    ok = srv.model.start_mission(int(p[0]) if p[0] and p[0] > 0 else None)
    srv.flush_events()
    ack(srv, cmd, ok, M.MAV_RESULT_DENIED)


def takeoff(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    m = srv.model
    ack(srv, cmd, m.takeoff(p[6] - m.home.alt if math.isfinite(p[6]) else None))


def land(srv: VehicleServer, cmd: int, _p: list[float]) -> None:
    ok = srv.model.land()
    srv.flush_events()
    ack(srv, cmd, ok)


def rtl(srv: VehicleServer, cmd: int, _p: list[float]) -> None:
    ack(srv, cmd, srv.model.rtl())


def change_speed(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    if p[1] > 0:
        srv.model.cruise = float(p[1])
    srv.command_ack(cmd, M.MAV_RESULT_ACCEPTED)


def message_interval(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    mid, us = int(p[0]), p[1]
    if mid not in STREAMABLE:
        srv.command_ack(cmd, M.MAV_RESULT_UNSUPPORTED if mid not in (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,) else M.MAV_RESULT_ACCEPTED)
        return
    srv.streams.set_interval(mid, us, srv.model.state.t)
    srv.command_ack(cmd, M.MAV_RESULT_ACCEPTED)


def request_message(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    mid = int(p[0]) if cmd == M.MAV_CMD_REQUEST_MESSAGE else M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    ack(srv, cmd, mid in STREAMABLE or mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAV_RESULT_UNSUPPORTED)
    srv.send_message(mid)


def set_home(srv: VehicleServer, cmd: int, _p: list[float]) -> None:
    srv.command_ack(cmd, M.MAV_RESULT_DENIED)


#: MAV_CMD -> handler(server, cmd, params); anything else is answered UNSUPPORTED
COMMAND_HANDLERS = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm,
    M.MAV_CMD_DO_SET_MODE: set_mode,
    M.MAV_CMD_MISSION_START: mission_start,
    M.MAV_CMD_NAV_TAKEOFF: takeoff,
    M.MAV_CMD_NAV_LAND: land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: rtl,
    M.MAV_CMD_DO_CHANGE_SPEED: change_speed,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: request_message,
    M.MAV_CMD_DO_SET_HOME: set_home,
    M.MAV_CMD_RUN_PREARM_CHECKS: run_prearm_checks,
}


def on_command_long(srv: VehicleServer, msg: mavlink.MAVLink_message) -> None:
    run_command(srv, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7])


def on_command_int(srv: VehicleServer, msg: mavlink.MAVLink_message) -> None:
    """COMMAND_INT: x / y are degrees * 1e7, given to the handlers as degrees as in COMMAND_LONG."""
    run_command(srv, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z])


def _mission_not_validated(srv: VehicleServer, cmd: int, p: list[float]) -> bool:
    """PX4's navigator checks a new upload (feasibility) before commander offers mission mode:
    about 1.2 s after the upload's MISSION_ACK a switch to mission is refused with
    TEMPORARILY_REJECTED ("Switching to Mission is currently not available"). A client that
    arms and starts at once hit this in 7 of 14 PX4 starts; so does it here."""
    to_mission = cmd == M.MAV_CMD_MISSION_START or (int(p[1]) == MODE_AUTO and int(p[2]) == SUB_MISSION)
    return to_mission and not srv.mission.mission_mode_available(srv.model.state.t)


def run_command(srv: VehicleServer, cmd: int, p: list[float]) -> None:
    """Answer command ``cmd`` with params ``p`` (UNSUPPORTED: not one of ``COMMAND_HANDLERS``)."""
    if cmd in (M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START) and _mission_not_validated(srv, cmd, p):
        srv.statustext("Switching to Mission is currently not available", M.MAV_SEVERITY_CRITICAL)
        srv.command_ack(cmd, M.MAV_RESULT_TEMPORARILY_REJECTED)
        return
    handler = COMMAND_HANDLERS.get(cmd)
    if handler is None:
        srv.command_ack(cmd, M.MAV_RESULT_UNSUPPORTED)
        return
    handler(srv, cmd, p)
