"""The built-in vehicle's parameter protocol (PX4's ``MavlinkParametersManager``) over its
``ParamStore``: the whole list, one read by name or index, a set answered with the value now held.
INT32 values travel byte-wise in PARAM_VALUE's float (``ParamStore.encode``), as PX4 sends them."""
from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

if TYPE_CHECKING:
    from flight.sim.params import ParamStore
    from flight.sim.server import VehicleServer

M = mavlink


def _param_id(msg: mavlink.MAVLink_message) -> str:
    """PARAM_*'s ``param_id``: pymavlink gives str or bytes, NUL-padded to 16."""
    raw: str | bytes = msg.param_id
    return raw.rstrip("\x00") if isinstance(raw, str) else raw.decode().rstrip("\x00")


class ParamProtocol:
    """Parameter transfer of one vehicle server ``srv`` over ``params``."""

    def __init__(self, srv: VehicleServer, params: ParamStore):
        self.srv = srv
        self.params = params

    def _send_value(self, name: str) -> None:
        p = self.params
        self.srv.send(M.MAVLink_param_value_message(name.encode(), p.encode(name), p.type_of(name), len(p.names),
                                                    p.names.index(name)))

    def on_request_list(self, _msg: mavlink.MAVLink_message) -> None:
        for name in self.params.names:
            self._send_value(name)

    def on_request_read(self, msg: mavlink.MAVLink_message) -> None:
        """By index when ``param_index`` >= 0 (an index out of range: no answer), else by name."""
        p = self.params
        name = _param_id(msg)
        if msg.param_index >= 0:
            if msg.param_index < len(p.names):
                self._send_value(p.names[msg.param_index])
            return
        if name in p:
            self._send_value(name)

    def on_set(self, msg: mavlink.MAVLink_message) -> None:
        """An unknown name is refused with a warning; a non-finite value leaves the parameter as it
        was; either way the answer is the value the vehicle now holds."""
        p = self.params
        name = _param_id(msg)
        if name not in p:
            self.srv.statustext(f"unknown parameter {name}", M.MAV_SEVERITY_WARNING)
            return
        try:
            p.set(name, p.decode(name, msg.param_value, msg.param_type))
        except ValueError:
            pass
        self._send_value(name)
