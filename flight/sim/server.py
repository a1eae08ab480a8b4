"""The built-in vehicle's MAVLink 2 endpoint: a UDP socket that speaks to a ground station the
way PX4 SITL does (system 1, component 1, PX4 autopilot, PX4 custom modes; it sends from its
own port to the GCS port, 14540 by default, and answers whoever talks to it), serving the
mission, parameter and command protocols and streaming telemetry in *simulated* time.

As PX4's mavlink module, each protocol is its own module: ``flight.sim.mission_protocol``
(transfer, validation), ``flight.sim.param_protocol``, ``flight.sim.commands`` and
``flight.sim.telemetry`` (message builders and the stream scheduler). The server keeps the link,
the step loop and the one table that routes every incoming message type to its handler. With
``link`` it speaks over TCP instead (``tcpin://HOST:PORT``: it listens for the ground station,
as ArduPilot SITL does on 5760) or a serial port (``serial:///dev/DEVICE:BAUD``), through the
same ``flight.links`` the tlog relay uses.

pymavlink does the encoding (it is the reference MAVLink implementation in Python and lets the
vehicle send exactly PX4's messages: MAVSDK's server plugins would make MAVSDK the vehicle and
hide the wire behaviour a real PX4 shows, e.g. byte-wise INT32 parameters or MISSION_ITEM_REACHED
of the last item of a batch).

The physics runs in fixed ``dt`` steps; ``speedup`` simulated seconds pass per wall second (if
the CPU cannot keep up, simulated time slows down rather than the step growing, so a flight is
the same flight at any load). Every ``time_boot_ms`` is simulated time.

Arming checks as PX4's (``flight.sim.arming_checks``): refused for a while after boot and right
after a switch to mission mode, with the health report (HEARTBEAT state, SYS_STATUS pre-arm
bit) saying so.

Fault injection (for the client's failure tests): ``flight.sim.faults.Faults``.
"""
from __future__ import annotations

import select
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from flight.errors import FlightError
from flight.geo import PX4_SITL_HOME, GeoPoint
from flight.links import Link, UdpLink, link_filenos, open_link, parse_link_url
from flight.sim.arming_checks import ArmingChecks
from flight.sim.commands import on_command_int, on_command_long
from flight.sim.faults import DENY_ARMING_TEXT, Faults
from flight.sim.mission_protocol import MissionProtocol
from flight.sim.model import Multicopter, Noise
from flight.sim.param_protocol import ParamProtocol
from flight.sim.params import ParamStore
from flight.sim.telemetry import MESSAGE_BUILDERS, StreamScheduler

M = mavlink

Handler = Callable[[Any], None]


class _Sock:
    """File-like object pymavlink writes packets to; we send them to the current peer."""

    def __init__(self, server: VehicleServer):
        self.server = server

    def write(self, buf: bytes) -> None:
        self.server._send_raw(buf)


class VehicleServer:
    def __init__(self, bind: tuple[str, int] = ("127.0.0.1", 0), target: tuple[str, int] = ("127.0.0.1", 14540),
                 home: GeoPoint = PX4_SITL_HOME, speedup: float = 1.0, noise: float = 0.0, seed: int = 0,
                 dt: float = 0.02, params: dict[str, float] | None = None, faults: Faults | None = None, log: object = None,
                 link: str | None = None, arming_checks: ArmingChecks | None = None):
        self.checks = arming_checks or ArmingChecks()
        self.model = Multicopter(home, ParamStore(params), dt=dt, noise=Noise(level=noise, seed=seed))
        self.speedup = float(speedup)
        if not self.speedup > 0:
            raise ValueError("speedup must be > 0")
        self.faults = faults or Faults()
        self.link = self._open_link(link, bind, target)
        self.mav = M.MAVLink(_Sock(self), srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.streams = StreamScheduler()
        self.mission = MissionProtocol(self)
        self.param_protocol = ParamProtocol(self, self.model.params)
        self.handlers = self._dispatch_table()
        self.stats = {"rx": 0, "tx": 0}
        self.running = False
        self._silent = False
        self._failsafe = False  # the failsafe_land_after_s fault has fired
        self._armed_t: float | None = None
        self.log = log
        self.uid = 0x1234_5678_9ABC
        self.gcs = (255, 190)
        self._text_id = 0

    def _dispatch_table(self) -> dict[str, Handler]:
        """MAVLink message type -> handler: every message the vehicle answers or acts on (the
        rest are read and dropped, as PX4 drops what it does not handle)."""
        mission, params = self.mission, self.param_protocol
        return {
            "HEARTBEAT": _ignore,
            "TIMESYNC": self._on_timesync,
            "PARAM_REQUEST_LIST": params.on_request_list,
            "PARAM_REQUEST_READ": params.on_request_read,
            "PARAM_SET": params.on_set,
            "MISSION_COUNT": mission.on_count,
            "MISSION_ITEM_INT": mission.on_item_int,
            "MISSION_ITEM": mission.on_item,
            "MISSION_REQUEST_LIST": mission.on_request_list,
            "MISSION_REQUEST_INT": mission.on_request,
            "MISSION_REQUEST": mission.on_request,
            "MISSION_ACK": _ignore,
            "MISSION_CLEAR_ALL": mission.on_clear_all,
            "MISSION_SET_CURRENT": mission.on_set_current,
            "COMMAND_LONG": lambda msg: on_command_long(self, msg),
            "COMMAND_INT": lambda msg: on_command_int(self, msg),
        }

    @staticmethod
    def _open_link(link: str | None, bind: tuple[str, int], target: tuple[str, int]) -> Link:
        """UDP to ``target`` (answering whoever talks) by default; ``link`` a ``tcpin://`` or
        ``serial://`` URL (ValueError for another form: the vehicle does not dial out)."""
        if link is None:
            return UdpLink(bind, target, follow_sender=True)
        try:
            spec = parse_link_url(link, any_port=True)
            if spec.kind not in ("tcpin", "serial"):
                raise FlightError(f"vehicle link {link!r}: the built-in vehicle listens (tcpin://HOST:PORT) or "
                                  "uses a serial port (serial:///dev/DEVICE[:BAUD]); UDP is the default")
            return open_link(spec)
        except FlightError as exc:
            raise ValueError(str(exc)) from None

    @property
    def port(self) -> int:
        """The vehicle's own UDP port, or the TCP port it listens on (0 on a serial link)."""
        return int(getattr(self.link, "local_port", 0))

    @property
    def peer(self) -> tuple[str, int] | None:
        peer: tuple[str, int] | None = getattr(self.link, "peer", None)  # a UDP link's; a stream has none
        return peer

    # ---- I/O --------------------------------------------------------------------------------
    def _send_raw(self, buf: bytes) -> None:
        if self._silent or not self.link.connected:
            return
        self.link.write(buf)
        self.stats["tx"] += 1

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.mav.send(msg)

    @property
    def boot_ms(self) -> int:
        return int(round(self.model.state.t * 1000.0))

    def _poll(self, timeout: float) -> None:
        fds = link_filenos(self.link)
        if not fds:                      # a serial port that went away: nothing to wait on
            time.sleep(max(timeout, 0.0))
            return
        r, _, _ = select.select(fds, [], [], max(timeout, 0.0))
        if not r:
            return
        while True:
            data = self.link.read()
            if not data:
                return
            if self._silent:
                continue
            addr = self.peer
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # a malformed datagram must not stop the vehicle
                continue
            for msg in msgs:
                self.stats["rx"] += 1
                if msg.get_type() == "BAD_DATA":
                    continue
                try:
                    self.handle(msg, addr)
                except Exception as exc:  # keep flying; report what went wrong
                    self.statustext(f"internal error handling {msg.get_type()}: {exc}", M.MAV_SEVERITY_ERROR)

    # ---- main loop --------------------------------------------------------------------------
    def run(self, duration_s: float | None = None, stop: Callable[[], bool] | None = None) -> None:
        """Step the simulation until ``stop()`` is true or ``duration_s`` simulated seconds pass."""
        self.running = True
        dt = self.model.dt
        wall_dt = dt / self.speedup
        next_wall = time.monotonic()
        t_end = None if duration_s is None else self.model.state.t + duration_s
        while self.running:
            if stop is not None and stop():
                break
            now = time.monotonic()
            if now < next_wall:
                self._poll(next_wall - now)
                continue
            self._poll(0.0)
            self.step()
            next_wall += wall_dt
            if time.monotonic() - next_wall > 0.5:
                next_wall = time.monotonic()   # fell behind: slow simulated time, never skip steps
            if t_end is not None and self.model.state.t >= t_end:
                break

    def step(self) -> None:
        m = self.model
        m.step()
        self.mission.retry_upload()
        self.flush_events()
        if self.faults.link_loss_after_s is not None and self._armed_t is not None and not self._silent:
            if m.state.t - self._armed_t >= self.faults.link_loss_after_s:
                self._silent = True
        if self.faults.failsafe_land_after_s is not None and self._armed_t is not None and not self._failsafe:
            if m.state.t - self._armed_t >= self.faults.failsafe_land_after_s:
                self._failsafe = True
                self.statustext("Failsafe activated: switching to Land", M.MAV_SEVERITY_WARNING)
                m.land()
        self._streams()

    # ---- telemetry ----------------------------------------------------------------------------
    def _streams(self) -> None:
        for mid in self.streams.due(self.model.state.t):
            self.send_message(mid)

    def send_message(self, mid: int) -> bool:
        """Send message ``mid`` now (False: not one this vehicle sends, or nothing to say yet)."""
        build = MESSAGE_BUILDERS.get(mid)
        msg = build(self) if build is not None else None
        if msg is None:
            return False
        self.send(msg)
        return True

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """A text longer than one STATUSTEXT goes as chunks with one ``id``, as PX4 sends them."""
        raw = text.encode()
        if len(raw) <= 50:
            self.send(M.MAVLink_statustext_message(severity, raw))
            return
        self._text_id = self._text_id % 65535 + 1
        for k in range(0, len(raw) // 50 + 1):
            self.send(M.MAVLink_statustext_message(severity, raw[50 * k:50 * (k + 1)], self._text_id, k))

    def flush_events(self) -> None:
        m = self.model
        reached = None
        for ev in m.events:
            if ev.kind == "statustext":
                self.statustext(str(ev.value), ev.severity)
            elif ev.kind == "reached":
                reached = int(ev.value)      # PX4 reports the last item reached in a cycle
            elif ev.kind == "current":
                self.send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)
            elif ev.kind == "armed":
                self._armed_t = m.state.t if ev.value else None
                self.send_message(M.MAVLINK_MSG_ID_HEARTBEAT)
            elif ev.kind == "mode":
                # PX4 shows a new mode in its next 1 Hz HEARTBEAT, not at once: a ground station
                # (MAVSDK's arm, which switches a PX4 in mission mode to Hold first) may still
                # believe the old one
                self.checks.on_mode(m.state.t, m.status.in_mission_mode)
            elif ev.kind == "landed_state":
                self.send_message(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
            elif ev.kind == "home":
                self.send_message(M.MAVLINK_MSG_ID_HOME_POSITION)
        m.events.clear()
        if reached is not None:
            self.send(M.MAVLink_mission_item_reached_message(reached))

    def arming_failures(self) -> list[str]:
        """The failing arming checks' reasons now (empty: the vehicle may arm): the PX4-like
        checks, and the ``deny_arming`` fault as a check that never passes, so that HEARTBEAT,
        SYS_STATUS, an arm command and a pre-arm check request all say the same, as PX4's do."""
        failing = self.checks.failures(self.model.state.t)
        return failing + [DENY_ARMING_TEXT] if self.faults.deny_arming else failing

    def can_arm(self) -> bool:
        """Whether the arming checks pass now (what HEARTBEAT and SYS_STATUS report)."""
        return not self.arming_failures()

    # ---- incoming messages ------------------------------------------------------------------
    def _for_us(self, msg: mavlink.MAVLink_message) -> bool:
        ts = getattr(msg, "target_system", 1)
        tc = getattr(msg, "target_component", 1)
        return ts in (0, 1) and tc in (0, 1)

    def handle(self, msg: mavlink.MAVLink_message, addr: tuple[str, int] | None) -> None:  # noqa: ARG002 (the link's callback signature)
        """Route ``msg`` through the dispatch table; the last sender (not our own heartbeat echo)
        is the ground station answers go to."""
        t = msg.get_type()
        if t != "HEARTBEAT" or msg.get_srcSystem() != 1:
            self.gcs = (msg.get_srcSystem(), msg.get_srcComponent())
        handler = self.handlers.get(t)
        if handler is None:
            return
        if hasattr(msg, "target_system") and not self._for_us(msg):
            return
        handler(msg)

    def _on_timesync(self, msg: mavlink.MAVLink_message) -> None:
        if msg.tc1 == 0:
            self.send(M.MAVLink_timesync_message(int(self.model.state.t * 1e9), msg.ts1))

    def command_ack(self, cmd: int, result: int) -> None:
        self.send(M.MAVLink_command_ack_message(cmd, result, 0, 0, *self.gcs))


def _ignore(_msg: mavlink.MAVLink_message) -> None:
    """A message the vehicle reads and has nothing to answer (HEARTBEAT, MISSION_ACK)."""
