"""The built-in vehicle's MAVLink 2 endpoint: a UDP socket that speaks to a ground station the
way PX4 SITL does (system 1, component 1, PX4 autopilot, PX4 custom modes; it sends from its
own port to the GCS port, 14540 by default, and answers whoever talks to it), serving the
mission, parameter and command protocols and streaming telemetry in *simulated* time. With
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

import math
import select
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from flight.errors import FlightError
from flight.geo import GeoPoint
from flight.links import UdpLink, link_filenos, open_link, parse_link_url
from flight.sim.arming_checks import ArmingChecks
from flight.sim.commands import COMMAND_HANDLERS
from flight.sim.faults import Faults
from flight.sim.model import Multicopter, Noise
from flight.sim.params import ParamStore
from flight.sim.telemetry import DEFAULT_STREAMS, MESSAGE_BUILDERS
from flight.sim.vocabulary import GLOBAL_FRAMES, MODE_AUTO, POSITION_CMDS, SUB_MISSION, SUPPORTED_CMDS

#: seconds after an accepted upload before mission mode is available (PX4 SITL: ~1.2 s)
MISSION_VALIDATION_S = 1.2

M = mavlink
DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 489.4)   # PX4 SITL's default spawn point (Zurich)



@dataclass
class _Transfer:
    """A mission upload in progress (GCS -> vehicle)."""

    count: int
    mission_type: int
    peer: tuple
    items: list = field(default_factory=list)
    last_request_wall: float = 0.0
    retries: int = 0


class _Sock:
    """File-like object pymavlink writes packets to; we send them to the current peer."""

    def __init__(self, server: VehicleServer):
        self.server = server

    def write(self, buf: bytes) -> None:
        self.server._send_raw(buf)


class VehicleServer:
    def __init__(self, bind: tuple[str, int] = ("127.0.0.1", 0), target: tuple[str, int] = ("127.0.0.1", 14540),
                 home: GeoPoint = DEFAULT_HOME, speedup: float = 1.0, noise: float = 0.0, seed: int = 0,
                 dt: float = 0.02, params: dict | None = None, faults: Faults | None = None, log=None,
                 link: str | None = None, arming_checks: ArmingChecks | None = None):
        self.checks = arming_checks or ArmingChecks()
        self.model = Multicopter(home, ParamStore(params), dt=dt, noise=Noise(level=noise, seed=seed))
        self.speedup = float(speedup)
        if not self.speedup > 0:
            raise ValueError("speedup must be > 0")
        self.faults = faults or Faults()
        self._counts_ignored = 0
        self.link = self._open_link(link, bind, target)
        self.mav = M.MAVLink(_Sock(self), srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.intervals = dict(DEFAULT_STREAMS)
        self.next_due = dict.fromkeys(self.intervals, 0.0)
        self.upload: _Transfer | None = None
        self.stats = {"rx": 0, "tx": 0}
        self.running = False
        self._silent = False
        self._armed_t = None
        self.log = log
        self.uid = 0x1234_5678_9ABC
        self.gcs = (255, 190)
        self._text_id = 0
        self._mission_valid_t = 0.0   # vehicle time from which a new upload may be flown

    @staticmethod
    def _open_link(link: str | None, bind: tuple[str, int], target: tuple[str, int]):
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
    def peer(self):
        return getattr(self.link, "peer", None)

    # ---- I/O --------------------------------------------------------------------------------
    def _send_raw(self, buf: bytes) -> None:
        if self._silent or not self.link.connected:
            return
        self.link.write(buf)
        self.stats["tx"] += 1

    def send(self, msg) -> None:
        self.mav.send(msg)

    @property
    def boot_ms(self) -> int:
        return int(round(self.model.s.t * 1000.0))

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
    def run(self, duration_s: float | None = None, stop=None) -> None:
        """Step the simulation until ``stop()`` is true or ``duration_s`` simulated seconds pass."""
        self.running = True
        dt = self.model.dt
        wall_dt = dt / self.speedup
        next_wall = time.monotonic()
        t_end = None if duration_s is None else self.model.s.t + duration_s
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
            if t_end is not None and self.model.s.t >= t_end:
                break

    def step(self) -> None:
        m = self.model
        m.step()
        self._retry_upload()
        self.flush_events()
        if self.faults.link_loss_after_s is not None and self._armed_t is not None and not self._silent:
            if m.s.t - self._armed_t >= self.faults.link_loss_after_s:
                self._silent = True
        self._streams()

    # ---- telemetry ----------------------------------------------------------------------------
    def _streams(self) -> None:
        t = self.model.s.t
        for mid, interval in self.intervals.items():
            if interval is None or interval <= 0:
                continue
            if t + 1e-9 >= self.next_due.get(mid, 0.0):
                self.next_due[mid] = max(self.next_due.get(mid, 0.0) + interval, t + interval * 0.5)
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
                self._armed_t = m.s.t if ev.value else None
                self.send_message(M.MAVLINK_MSG_ID_HEARTBEAT)
            elif ev.kind == "mode":
                # PX4 shows a new mode in its next 1 Hz HEARTBEAT, not at once: a ground station
                # (MAVSDK's arm, which switches a PX4 in mission mode to Hold first) may still
                # believe the old one
                self.checks.on_mode(m.s.t, m.main_mode == MODE_AUTO and m.sub_mode == SUB_MISSION)
            elif ev.kind == "landed_state":
                self.send_message(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
            elif ev.kind == "home":
                self.send_message(M.MAVLINK_MSG_ID_HOME_POSITION)
        m.events.clear()
        if reached is not None:
            self.send(M.MAVLink_mission_item_reached_message(reached))

    def can_arm(self) -> bool:
        """Whether the arming checks pass now (what HEARTBEAT and SYS_STATUS report)."""
        return self.checks.can_arm(self.model.s.t)

    # ---- protocol handlers --------------------------------------------------------------------
    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 1)
        tc = getattr(msg, "target_component", 1)
        return ts in (0, 1) and tc in (0, 1)

    def handle(self, msg, addr) -> None:  # noqa: ARG002 (the link's callback signature)
        t = msg.get_type()
        if t != "HEARTBEAT" or msg.get_srcSystem() != 1:
            self.gcs = (msg.get_srcSystem(), msg.get_srcComponent())
        h = getattr(self, "_on_" + t.lower(), None)
        if h is not None:
            if hasattr(msg, "target_system") and not self._for_us(msg):
                return
            h(msg)

    def _on_heartbeat(self, msg) -> None:
        pass

    def _on_timesync(self, msg) -> None:
        if msg.tc1 == 0:
            self.send(M.MAVLink_timesync_message(int(self.model.s.t * 1e9), msg.ts1))

    # params
    def _param_value(self, name: str) -> None:
        p = self.model.params
        self.send(M.MAVLink_param_value_message(name.encode(), p.encode(name), p.type_of(name), len(p.names),
                                                p.names.index(name)))

    def _on_param_request_list(self, msg) -> None:  # noqa: ARG002 (the _on_<type> dispatch signature)
        for name in self.model.params.names:
            self._param_value(name)

    def _on_param_request_read(self, msg) -> None:
        p = self.model.params
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
        if msg.param_index >= 0:
            if msg.param_index < len(p.names):
                self._param_value(p.names[msg.param_index])
            return
        if name in p:
            self._param_value(name)

    def _on_param_set(self, msg) -> None:
        p = self.model.params
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
        if name not in p:
            self.statustext(f"unknown parameter {name}", M.MAV_SEVERITY_WARNING)
            return
        try:
            p.set(name, p.decode(name, msg.param_value, msg.param_type))
        except ValueError:
            pass
        self._param_value(name)

    # mission protocol
    def _ack(self, mtype: int, result: int) -> None:
        self.send(M.MAVLink_mission_ack_message(*self.gcs, result, mtype))

    def _request(self, seq: int, mtype: int) -> None:
        self.send(M.MAVLink_mission_request_int_message(*self.gcs, seq, mtype))
        if self.upload is not None:
            self.upload.last_request_wall = time.monotonic()

    def _on_mission_count(self, msg) -> None:
        mtype = getattr(msg, "mission_type", 0)
        if self._counts_ignored < self.faults.ignore_mission_counts:
            self._counts_ignored += 1
            return
        if msg.count == 0:
            if mtype == M.MAV_MISSION_TYPE_MISSION:
                self.model.set_mission([])
            self._ack(mtype, M.MAV_MISSION_ACCEPTED)
            return
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            self._ack(mtype, M.MAV_MISSION_UNSUPPORTED)
            return
        if msg.count > 1000:
            self._ack(mtype, M.MAV_MISSION_NO_SPACE)
            return
        self.upload = _Transfer(msg.count, mtype, self.peer)
        self._request(0, mtype)

    def _retry_upload(self) -> None:
        u = self.upload
        if u is None:
            return
        if time.monotonic() - u.last_request_wall > 0.5:
            u.retries += 1
            if u.retries > 10:
                self.upload = None
                self._ack(u.mission_type, M.MAV_MISSION_OPERATION_CANCELLED)
                return
            self._request(len(u.items), u.mission_type)

    def _item_dict(self, msg, int_frame: bool) -> dict:
        x, y = msg.x, msg.y
        if not int_frame:
            x, y = int(round(x * 1e7)), int(round(y * 1e7))
        frame = msg.frame
        if not int_frame and frame in (0, 3):
            frame = {0: 5, 3: 6}[frame]
        return {"seq": msg.seq, "frame": frame, "command": msg.command, "current": msg.current,
                "autocontinue": msg.autocontinue, "param1": msg.param1, "param2": msg.param2, "param3": msg.param3,
                "param4": msg.param4, "x": int(x), "y": int(y), "z": msg.z,
                "mission_type": getattr(msg, "mission_type", 0)}

    def _on_mission_item_int(self, msg, int_frame: bool = True) -> None:
        u = self.upload
        mtype = getattr(msg, "mission_type", 0)
        if u is None or mtype != u.mission_type:
            return
        if msg.seq != len(u.items):
            if msg.seq < len(u.items):
                return          # a duplicate: our request crossed it
            self._ack(mtype, M.MAV_MISSION_INVALID_SEQUENCE)
            self.upload = None
            return
        u.items.append(self._item_dict(msg, int_frame))
        u.retries = 0
        if len(u.items) < u.count:
            self._request(len(u.items), mtype)
            return
        self.upload = None
        result = self._validate(u.items)
        if result == M.MAV_MISSION_ACCEPTED and self.faults.reject_code is not None:
            result = self.faults.reject_code
            self.statustext("Mission rejected (fault injection)", M.MAV_SEVERITY_ERROR)
        if result == M.MAV_MISSION_ACCEPTED:
            self.model.set_mission(u.items)
            self._mission_valid_t = self.model.s.t + MISSION_VALIDATION_S
        self._ack(mtype, result)

    def _on_mission_item(self, msg) -> None:
        self._on_mission_item_int(msg, int_frame=False)

    def _validate(self, items: list[dict]) -> int:
        for it in items:
            if it["command"] not in SUPPORTED_CMDS:
                self.statustext(f"Mission item {it['seq']}: unsupported command {it['command']}", M.MAV_SEVERITY_ERROR)
                return M.MAV_MISSION_UNSUPPORTED
            if it["command"] in POSITION_CMDS:
                if it["frame"] not in GLOBAL_FRAMES:
                    return M.MAV_MISSION_UNSUPPORTED_FRAME
                if not -90e7 <= it["x"] <= 90e7:
                    return M.MAV_MISSION_INVALID_PARAM5_X
                if not -180e7 <= it["y"] <= 180e7:
                    return M.MAV_MISSION_INVALID_PARAM6_Y
                if not math.isfinite(it["z"]):
                    return M.MAV_MISSION_INVALID_PARAM7
        return M.MAV_MISSION_ACCEPTED

    def _on_mission_request_list(self, msg) -> None:
        mtype = getattr(msg, "mission_type", 0)
        n = len(self.model.items) if mtype == M.MAV_MISSION_TYPE_MISSION else 0
        self.send(M.MAVLink_mission_count_message(*self.gcs, n, mtype))

    def _send_item(self, seq: int, mtype: int) -> None:
        items = self.model.items if mtype == M.MAV_MISSION_TYPE_MISSION else []
        if not 0 <= seq < len(items):
            self._ack(mtype, M.MAV_MISSION_INVALID_SEQUENCE)
            return
        it = items[seq]
        cur = 1 if seq == self.model.cur_seq else 0
        self.send(M.MAVLink_mission_item_int_message(*self.gcs, seq, it["frame"], it["command"], cur, it["autocontinue"],
                                                     it["param1"], it["param2"], it["param3"], it["param4"],
                                                     it["x"], it["y"], it["z"], mtype))

    def _on_mission_request_int(self, msg) -> None:
        self._send_item(msg.seq, getattr(msg, "mission_type", 0))

    def _on_mission_request(self, msg) -> None:
        self._send_item(msg.seq, getattr(msg, "mission_type", 0))

    def _on_mission_ack(self, msg) -> None:
        pass

    def _on_mission_clear_all(self, msg) -> None:
        mtype = getattr(msg, "mission_type", 0)
        if mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
            self.model.set_mission([])
        self._ack(mtype, M.MAV_MISSION_ACCEPTED)

    def _on_mission_set_current(self, msg) -> None:
        if self.model.set_current(msg.seq):
            self.send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)

    # commands
    def command_ack(self, cmd: int, result: int) -> None:
        self.send(M.MAVLink_command_ack_message(cmd, result, 0, 0, *self.gcs))

    def _on_command_long(self, msg) -> None:
        self._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7],
                      confirmation=msg.confirmation)

    def _on_command_int(self, msg) -> None:
        self._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z])

    def _mission_not_validated(self, cmd: int, p: list) -> bool:
        """PX4's navigator checks a new upload (feasibility) before commander offers mission mode:
        about 1.2 s after the upload's MISSION_ACK a switch to mission is refused with
        TEMPORARILY_REJECTED ("Switching to Mission is currently not available"). A client that
        arms and starts at once hit this in 7 of 14 PX4 starts; so does it here."""
        to_mission = cmd == M.MAV_CMD_MISSION_START or (int(p[1]) == MODE_AUTO and int(p[2]) == SUB_MISSION)
        return to_mission and self.model.s.t < self._mission_valid_t

    def _command(self, cmd: int, p: list, confirmation: int = 0) -> None:  # noqa: ARG002 (COMMAND_LONG's field, unused as PX4's)
        if cmd in (M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START) and self._mission_not_validated(cmd, p):
            self.statustext("Switching to Mission is currently not available", M.MAV_SEVERITY_CRITICAL)
            self.command_ack(cmd, M.MAV_RESULT_TEMPORARILY_REJECTED)
            return
        handler = COMMAND_HANDLERS.get(cmd)
        if handler is None:
            self.command_ack(cmd, M.MAV_RESULT_UNSUPPORTED)
            return
        handler(self, cmd, p)
