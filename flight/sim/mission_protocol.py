"""The built-in vehicle's mission protocol (PX4's ``MavlinkMissionManager``): upload (GCS ->
vehicle, one MISSION_REQUEST_INT per item, re-requested while the GCS is silent), validation of
what was uploaded, download, clear and set-current.

Kept apart from the server so that the transfer's state (the upload in progress, its retries, the
time from which a new upload may be flown) lives in one place; the server hands it the MISSION_*
messages through its dispatch table and calls ``retry_upload`` every step.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from flight.sim.vocabulary import GLOBAL_FRAMES, POSITION_CMDS, SUPPORTED_CMDS

if TYPE_CHECKING:
    from flight.sim.server import VehicleServer

M = mavlink

#: seconds after an accepted upload before mission mode is available (PX4 SITL: ~1.2 s)
MISSION_VALIDATION_S = 1.2
#: wall seconds without the next item before the vehicle asks again, and how often it does
RETRY_AFTER_S = 0.5
MAX_RETRIES = 10
#: the most items an upload may hold (more: MAV_MISSION_NO_SPACE)
MAX_ITEMS = 1000


@dataclass
class _Transfer:
    """A mission upload in progress (GCS -> vehicle)."""

    count: int
    mission_type: int
    peer: Any
    items: list[dict[str, Any]] = field(default_factory=list)
    last_request_wall: float = 0.0
    retries: int = 0


def _mission_type(msg: mavlink.MAVLink_message) -> int:
    """MAVLink 1 messages have no ``mission_type``: they are about the mission."""
    return int(getattr(msg, "mission_type", 0))


def item_dict(msg: mavlink.MAVLink_message, int_frame: bool) -> dict[str, Any]:
    """A MISSION_ITEM(_INT) as the navigator's item: degrees * 1e7 and the _INT frames."""
    x, y = msg.x, msg.y
    if not int_frame:
        x, y = int(round(x * 1e7)), int(round(y * 1e7))
    frame = msg.frame
    if not int_frame and frame in (0, 3):
        frame = {0: 5, 3: 6}[frame]
    return {"seq": msg.seq, "frame": frame, "command": msg.command, "current": msg.current,
            "autocontinue": msg.autocontinue, "param1": msg.param1, "param2": msg.param2, "param3": msg.param3,
            "param4": msg.param4, "x": int(x), "y": int(y), "z": msg.z, "mission_type": _mission_type(msg)}


class MissionProtocol:
    """Mission transfer of one vehicle server ``srv`` (its link, its model, its faults)."""

    def __init__(self, srv: VehicleServer):
        self.srv = srv
        self.upload: _Transfer | None = None
        self._counts_ignored = 0
        self._valid_from_t = 0.0        # vehicle time from which a new upload may be flown

    def mission_mode_available(self, t: float) -> bool:
        """PX4's navigator checks a new upload (feasibility) before commander offers mission mode:
        until ``MISSION_VALIDATION_S`` after the upload's MISSION_ACK a switch to mission is refused."""
        return t >= self._valid_from_t

    # ---- upload ---------------------------------------------------------------------------------
    def _ack(self, mtype: int, result: int) -> None:
        self.srv.send(M.MAVLink_mission_ack_message(*self.srv.gcs, result, mtype))

    def _request(self, seq: int, mtype: int) -> None:
        self.srv.send(M.MAVLink_mission_request_int_message(*self.srv.gcs, seq, mtype))
        if self.upload is not None:
            self.upload.last_request_wall = time.monotonic()

    def on_count(self, msg: mavlink.MAVLink_message) -> None:
        """MISSION_COUNT: start an upload (an empty one clears the mission)."""
        mtype = _mission_type(msg)
        if self._counts_ignored < self.srv.faults.ignore_mission_counts:
            self._counts_ignored += 1
            return
        if msg.count == 0:
            if mtype == M.MAV_MISSION_TYPE_MISSION:
                self.srv.model.set_mission([])
            self._ack(mtype, M.MAV_MISSION_ACCEPTED)
            return
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            self._ack(mtype, M.MAV_MISSION_UNSUPPORTED)
            return
        if msg.count > MAX_ITEMS:
            self._ack(mtype, M.MAV_MISSION_NO_SPACE)
            return
        self.upload = _Transfer(msg.count, mtype, self.srv.peer)
        self._request(0, mtype)

    def retry_upload(self) -> None:
        """Ask again for the item the GCS has not sent (wall time: a lost datagram), give up after
        ``MAX_RETRIES`` with OPERATION_CANCELLED."""
        u = self.upload
        if u is None:
            return
        if time.monotonic() - u.last_request_wall > RETRY_AFTER_S:
            u.retries += 1
            if u.retries > MAX_RETRIES:
                self.upload = None
                self._ack(u.mission_type, M.MAV_MISSION_OPERATION_CANCELLED)
                return
            self._request(len(u.items), u.mission_type)

    def on_item_int(self, msg: mavlink.MAVLink_message) -> None:
        self._on_item(msg, int_frame=True)

    def on_item(self, msg: mavlink.MAVLink_message) -> None:
        """MISSION_ITEM (float degrees, MAVLink 1 ground stations)."""
        self._on_item(msg, int_frame=False)

    def _on_item(self, msg: mavlink.MAVLink_message, int_frame: bool) -> None:
        u = self.upload
        mtype = _mission_type(msg)
        if u is None or mtype != u.mission_type:
            return
        if msg.seq != len(u.items):
            if msg.seq < len(u.items):
                return          # a duplicate: our request crossed it
            self._ack(mtype, M.MAV_MISSION_INVALID_SEQUENCE)
            self.upload = None
            return
        u.items.append(item_dict(msg, int_frame))
        u.retries = 0
        if len(u.items) < u.count:
            self._request(len(u.items), mtype)
            return
        self.upload = None
        self._finish_upload(u.items, mtype)

    def _finish_upload(self, items: list[dict[str, Any]], mtype: int) -> None:
        """Validate the complete upload, hand it to the navigator, acknowledge."""
        srv = self.srv
        result = self._validate(items)
        reject = srv.faults.reject_code
        if result == M.MAV_MISSION_ACCEPTED and reject is not None:
            result = reject
            srv.statustext("Mission rejected (fault injection)", M.MAV_SEVERITY_ERROR)
        if result == M.MAV_MISSION_ACCEPTED:
            srv.model.set_mission(items)
            self._valid_from_t = srv.model.state.t + MISSION_VALIDATION_S
        self._ack(mtype, result)

    def _validate(self, items: list[dict[str, Any]]) -> int:
        """PX4's feasibility checks the vehicle can answer: known commands, global frames, lat/lon
        in range, a finite altitude."""
        for it in items:
            if it["command"] not in SUPPORTED_CMDS:
                self.srv.statustext(f"Mission item {it['seq']}: unsupported command {it['command']}",
                                    M.MAV_SEVERITY_ERROR)
                return int(M.MAV_MISSION_UNSUPPORTED)
            if it["command"] in POSITION_CMDS:
                if it["frame"] not in GLOBAL_FRAMES:
                    return int(M.MAV_MISSION_UNSUPPORTED_FRAME)
                if not -90e7 <= it["x"] <= 90e7:
                    return int(M.MAV_MISSION_INVALID_PARAM5_X)
                if not -180e7 <= it["y"] <= 180e7:
                    return int(M.MAV_MISSION_INVALID_PARAM6_Y)
                if not math.isfinite(it["z"]):
                    return int(M.MAV_MISSION_INVALID_PARAM7)
        return int(M.MAV_MISSION_ACCEPTED)

    # ---- download, clear, set current -------------------------------------------------------------
    def on_request_list(self, msg: mavlink.MAVLink_message) -> None:
        mtype = _mission_type(msg)
        n = len(self.srv.model.items) if mtype == M.MAV_MISSION_TYPE_MISSION else 0
        self.srv.send(M.MAVLink_mission_count_message(*self.srv.gcs, n, mtype))

    def on_request(self, msg: mavlink.MAVLink_message) -> None:
        """MISSION_REQUEST_INT or MISSION_REQUEST: both are answered with MISSION_ITEM_INT, as PX4 does."""
        self._send_item(msg.seq, _mission_type(msg))

    def _send_item(self, seq: int, mtype: int) -> None:
        model = self.srv.model
        items = model.items if mtype == M.MAV_MISSION_TYPE_MISSION else []
        if not 0 <= seq < len(items):
            self._ack(mtype, M.MAV_MISSION_INVALID_SEQUENCE)
            return
        it = items[seq]
        cur = 1 if seq == model.cur_seq else 0
        self.srv.send(M.MAVLink_mission_item_int_message(
            *self.srv.gcs, seq, it["frame"], it["command"], cur, it["autocontinue"], it["param1"], it["param2"],
            it["param3"], it["param4"], it["x"], it["y"], it["z"], mtype))

    def on_clear_all(self, msg: mavlink.MAVLink_message) -> None:
        mtype = _mission_type(msg)
        if mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
            self.srv.model.set_mission([])
        self._ack(mtype, M.MAV_MISSION_ACCEPTED)

    def on_set_current(self, msg: mavlink.MAVLink_message) -> None:
        if self.srv.model.set_current(msg.seq):
            self.srv.send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)
