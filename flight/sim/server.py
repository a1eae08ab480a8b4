"""The built-in vehicle's MAVLink 2 endpoint: a UDP socket that speaks to a ground station the
way PX4 SITL does (system 1, component 1, PX4 autopilot, PX4 custom modes; it sends from its
own port to the GCS port, 14540 by default, and answers whoever talks to it), serving the
mission, parameter and command protocols and streaming telemetry in *simulated* time.

pymavlink does the encoding (it is the reference MAVLink implementation in Python and lets the
vehicle send exactly PX4's messages: MAVSDK's server plugins would make MAVSDK the vehicle and
hide the wire behaviour a real PX4 shows, e.g. byte-wise INT32 parameters or MISSION_ITEM_REACHED
of the last item of a batch).

The physics runs in fixed ``dt`` steps; ``speedup`` simulated seconds pass per wall second (if
the CPU cannot keep up, simulated time slows down rather than the step growing, so a flight is
the same flight at any load). Every ``time_boot_ms`` is simulated time.

Fault injection (for the client's failure tests): ``reject_upload`` (a MAV_MISSION_RESULT name
or number sent instead of ACCEPTED), ``deny_arming`` (arming refused with a STATUSTEXT),
``link_loss_after_s`` (the vehicle goes silent that many simulated seconds after arming),
``no_home`` (never reports a home position / GPS fix).
"""
from __future__ import annotations

import math
import select
import socket
import struct
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from flight.geo import GeoPoint

#: seconds after an accepted upload before mission mode is available (PX4 SITL: ~1.2 s)
MISSION_VALIDATION_S = 1.2
from flight.sim.model import Multicopter, Noise
from flight.sim.vocabulary import (FORCE_DISARM_MAGIC, GLOBAL_FRAMES, MODE_AUTO, POSITION_CMDS, SUB_MISSION,
                                   SUPPORTED_CMDS)
from flight.sim.params import ParamStore

M = mavlink
DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 489.4)   # PX4 SITL's default spawn point (Zurich)

SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_PREARM_CHECK)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)

#: default stream intervals (simulated seconds); SET_MESSAGE_INTERVAL changes them
DEFAULT_STREAMS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.2,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 0.2,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.05,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.05,
    M.MAVLINK_MSG_ID_ATTITUDE: 0.05,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.1,
    M.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 5.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.25,
}
STREAMABLE = set(DEFAULT_STREAMS) | {M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_ALTITUDE}
MAX_RATE_HZ = 50.0


def mission_result_code(v) -> int:
    if v is None:
        return M.MAV_MISSION_ACCEPTED
    if isinstance(v, int) or (isinstance(v, str) and v.isdigit()):
        return int(v)
    name = str(v).upper()
    name = name if name.startswith("MAV_MISSION_") else "MAV_MISSION_" + name
    if not hasattr(M, name):
        raise ValueError(f"unknown MAV_MISSION_RESULT {v!r}")
    return int(getattr(M, name))


@dataclass
class Faults:
    reject_upload: int | None = None
    deny_arming: bool = False
    link_loss_after_s: float | None = None
    no_home: bool = False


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

    def __init__(self, server: "VehicleServer"):
        self.server = server

    def write(self, buf: bytes) -> None:
        self.server._send_raw(buf)


class VehicleServer:
    def __init__(self, bind: tuple[str, int] = ("127.0.0.1", 0), target: tuple[str, int] = ("127.0.0.1", 14540),
                 home: GeoPoint = DEFAULT_HOME, speedup: float = 1.0, noise: float = 0.0, seed: int = 0,
                 dt: float = 0.02, params: dict | None = None, faults: Faults | None = None, log=None):
        self.model = Multicopter(home, ParamStore(params), dt=dt, noise=Noise(level=noise, seed=seed))
        self.speedup = float(speedup)
        if not self.speedup > 0:
            raise ValueError("speedup must be > 0")
        self.faults = faults or Faults()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.peer = target
        self.mav = M.MAVLink(_Sock(self), srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.intervals = dict(DEFAULT_STREAMS)
        self.next_due = {k: 0.0 for k in self.intervals}
        self.upload: _Transfer | None = None
        self.stats = {"rx": 0, "tx": 0}
        self.running = False
        self._silent = False
        self._armed_t = None
        self.log = log
        self.uid = 0x1234_5678_9ABC
        self.gcs = (255, 190)
        self._mission_valid_t = 0.0   # vehicle time from which a new upload may be flown

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    # ---- I/O --------------------------------------------------------------------------------
    def _send_raw(self, buf: bytes) -> None:
        if self._silent or self.peer is None:
            return
        try:
            self.sock.sendto(buf, self.peer)
            self.stats["tx"] += 1
        except OSError:
            pass

    def send(self, msg) -> None:
        self.mav.send(msg)

    @property
    def boot_ms(self) -> int:
        return int(round(self.model.s.t * 1000.0))

    def _poll(self, timeout: float) -> None:
        r, _, _ = select.select([self.sock], [], [], max(timeout, 0.0))
        if not r:
            return
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self._silent:
                continue
            self.peer = addr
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
        self._flush_events()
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
        m = self.model
        s = m.s
        f = self.faults
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if m.armed:
                base |= M.MAV_MODE_FLAG_SAFETY_ARMED
            if m.main_mode == MODE_AUTO:
                base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            custom = (m.main_mode << 16) | (m.sub_mode << 24)
            state = M.MAV_STATE_ACTIVE if m.armed else M.MAV_STATE_STANDBY
            self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, custom, state, 3))
        elif mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            health = SENSORS
            if f.no_home:
                health &= ~(M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK)
            if f.deny_arming:
                health &= ~M.MAV_SYS_STATUS_PREARM_CHECK
            self.send(M.MAVLink_sys_status_message(SENSORS, SENSORS, health, 200, 16200, 500, 90, 0, 0, 0, 0, 0, 0))
        elif mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            self.send(M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, m.landed_state))
        elif mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon, alt = m.global_position()
            fix = 0 if f.no_home else 3
            self.send(M.MAVLink_gps_raw_int_message(int(s.t * 1e6), fix, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                    int(alt * 1000), 80, 120, int(math.hypot(s.vel[0], s.vel[1]) * 100),
                                                    65535, 0 if f.no_home else 12))
        elif mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            if f.no_home:
                return False
            lat, lon, alt = m.global_position()
            hdg = int(round(math.degrees(s.yaw) % 360 * 100))
            self.send(M.MAVLink_global_position_int_message(
                self.boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                int(round(m.alt_rel * 1000)), int(round(s.vel[0] * 100)), int(round(s.vel[1] * 100)),
                int(round(s.vel[2] * 100)), hdg))
        elif mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            self.send(M.MAVLink_local_position_ned_message(self.boot_ms, s.pos[0], s.pos[1], s.pos[2],
                                                           s.vel[0], s.vel[1], s.vel[2]))
        elif mid in (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
            # tilt from the achieved acceleration (small-angle multicopter)
            c, sn = math.cos(s.yaw), math.sin(s.yaw)
            ax, ay = s.acc[0], s.acc[1]
            fwd, right = c * ax + sn * ay, -sn * ax + c * ay
            pitch, roll = -math.atan2(fwd, 9.81), math.atan2(right, 9.81)
            if mid == M.MAVLINK_MSG_ID_ATTITUDE:
                self.send(M.MAVLink_attitude_message(self.boot_ms, roll, pitch, s.yaw, 0.0, 0.0, 0.0))
            else:
                cr, sr = math.cos(roll / 2), math.sin(roll / 2)
                cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
                cy, sy = math.cos(s.yaw / 2), math.sin(s.yaw / 2)
                q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy)
                self.send(M.MAVLink_attitude_quaternion_message(self.boot_ms, *q, 0.0, 0.0, 0.0))
        elif mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            if not m.armed:
                return False
            self.send(M.MAVLink_position_target_local_ned_message(
                self.boot_ms, M.MAV_FRAME_LOCAL_NED, 0, *m.sp_pos, *m.sp_vel, *m.sp_acc, 0.0, 0.0))
        elif mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            if f.no_home:
                return False
            h, hl = m.home, m.home_local
            self.send(M.MAVLink_home_position_message(int(round(h.lat * 1e7)), int(round(h.lon * 1e7)),
                                                      int(round(h.alt * 1000)), hl[0], hl[1], hl[2], [1.0, 0.0, 0.0, 0.0],
                                                      0.0, 0.0, 0.0, int(s.t * 1e6)))
        elif mid == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            if f.no_home:
                return False
            o = m.origin
            self.send(M.MAVLink_gps_global_origin_message(int(round(o.lat * 1e7)), int(round(o.lon * 1e7)),
                                                          int(round(o.alt * 1000)), int(s.t * 1e6)))
        elif mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            n = len(m.items)
            st = (M.MISSION_STATE_NO_MISSION if n == 0 else
                  M.MISSION_STATE_COMPLETE if m.mission_finished else
                  M.MISSION_STATE_ACTIVE if (m.armed and m.sub_mode == SUB_MISSION) else M.MISSION_STATE_NOT_STARTED)
            self.send(M.MAVLink_mission_current_message(min(m.cur_seq, max(n - 1, 0)), n, st, 0))
        elif mid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            self.send(M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500,
                                                       [4050] * 4 + [65535] * 6, 500, -1, -1, 90))
        elif mid == M.MAVLINK_MSG_ID_VFR_HUD:
            gs = math.hypot(s.vel[0], s.vel[1])
            self.send(M.MAVLink_vfr_hud_message(gs, gs, int(math.degrees(s.yaw) % 360), 50 if m.armed else 0,
                                                m.global_position()[2], -s.vel[2]))
        elif mid == M.MAVLINK_MSG_ID_ALTITUDE:
            a = m.global_position()[2]
            self.send(M.MAVLink_altitude_message(int(s.t * 1e6), a, a, -s.pos[2], m.alt_rel, m.alt_rel, float("nan")))
        elif mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.send(M.MAVLink_autopilot_version_message(CAPABILITIES, (1 << 24) | (16 << 16), 0, 0, 0,
                                                          list(b"corridor"), [0] * 8, [0] * 8, 0, 0, self.uid))
        else:
            return False
        return True

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.send(M.MAVLink_statustext_message(severity, text.encode()[:50]))

    def _flush_events(self) -> None:
        m = self.model
        reached = None
        for ev in m.events:
            if ev.kind == "statustext":
                self.statustext(str(ev.value), ev.severity)
            elif ev.kind == "reached":
                reached = int(ev.value)      # PX4 reports the last item reached in a cycle
            elif ev.kind == "current":
                self.send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)
            elif ev.kind in ("armed", "mode"):
                if ev.kind == "armed":
                    self._armed_t = m.s.t if ev.value else None
                self.send_message(M.MAVLINK_MSG_ID_HEARTBEAT)
            elif ev.kind == "landed_state":
                self.send_message(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
            elif ev.kind == "home":
                self.send_message(M.MAVLINK_MSG_ID_HOME_POSITION)
        m.events.clear()
        if reached is not None:
            self.send(M.MAVLink_mission_item_reached_message(reached))

    # ---- protocol handlers --------------------------------------------------------------------
    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 1)
        tc = getattr(msg, "target_component", 1)
        return ts in (0, 1) and tc in (0, 1)

    def handle(self, msg, addr) -> None:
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

    def _on_param_request_list(self, msg) -> None:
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
        if result == M.MAV_MISSION_ACCEPTED and self.faults.reject_upload is not None:
            result = self.faults.reject_upload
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
    def _cmd_ack(self, cmd: int, result: int) -> None:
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

    def _command(self, cmd: int, p: list, confirmation: int = 0) -> None:
        m = self.model
        R = M
        if cmd == R.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                if self.faults.deny_arming:
                    self.statustext("Arming denied: preflight checks failed (fault injection)", R.MAV_SEVERITY_CRITICAL)
                    self._cmd_ack(cmd, R.MAV_RESULT_DENIED)
                    return
                if self.faults.no_home:
                    self.statustext("Arming denied: no GPS fix / home position", R.MAV_SEVERITY_CRITICAL)
                    self._cmd_ack(cmd, R.MAV_RESULT_DENIED)
                    return
                ok, why = m.arm()
            else:
                ok, why = m.disarm(force=abs(p[1] - FORCE_DISARM_MAGIC) < 0.5)
            if not ok:
                self.statustext(why, R.MAV_SEVERITY_CRITICAL)
            self._flush_events()
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_TEMPORARILY_REJECTED)
        elif cmd in (R.MAV_CMD_DO_SET_MODE, R.MAV_CMD_MISSION_START) and self._mission_not_validated(cmd, p):
            self.statustext("Switching to Mission is currently not available", R.MAV_SEVERITY_CRITICAL)
            self._cmd_ack(cmd, R.MAV_RESULT_TEMPORARILY_REJECTED)
        elif cmd == R.MAV_CMD_DO_SET_MODE:
            ok = m.set_mode(int(p[1]), int(p[2])) if int(p[0]) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else False
            self._flush_events()
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_DENIED)
        elif cmd == R.MAV_CMD_MISSION_START:
            first = int(p[0]) if p[0] and p[0] > 0 else None
            ok = m.start_mission(first)
            self._flush_events()
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_DENIED)
        elif cmd == R.MAV_CMD_NAV_TAKEOFF:
            alt = p[6] - m.home.alt if math.isfinite(p[6]) else None
            ok = m.takeoff(alt)
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_TEMPORARILY_REJECTED)
        elif cmd == R.MAV_CMD_NAV_LAND:
            ok = m.land()
            self._flush_events()
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_TEMPORARILY_REJECTED)
        elif cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ok = m.rtl()
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_TEMPORARILY_REJECTED)
        elif cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] > 0:
                m.cruise = float(p[1])
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED)
        elif cmd == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, us = int(p[0]), p[1]
            if mid not in STREAMABLE:
                self._cmd_ack(cmd, R.MAV_RESULT_UNSUPPORTED if mid not in (R.MAVLINK_MSG_ID_AUTOPILOT_VERSION,) else R.MAV_RESULT_ACCEPTED)
                return
            if us < 0:
                self.intervals[mid] = None
            elif us == 0:
                self.intervals[mid] = DEFAULT_STREAMS.get(mid, 1.0)
            else:
                self.intervals[mid] = max(us * 1e-6, 1.0 / MAX_RATE_HZ)
            self.next_due[mid] = m.s.t
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED)
        elif cmd in (R.MAV_CMD_REQUEST_MESSAGE, R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = int(p[0]) if cmd == R.MAV_CMD_REQUEST_MESSAGE else R.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            self._cmd_ack(cmd, R.MAV_RESULT_ACCEPTED if mid in STREAMABLE or mid == R.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                          else R.MAV_RESULT_UNSUPPORTED)
            self.send_message(mid)
        elif cmd == R.MAV_CMD_DO_SET_HOME:
            self._cmd_ack(cmd, R.MAV_RESULT_DENIED)
        else:
            self._cmd_ack(cmd, R.MAV_RESULT_UNSUPPORTED)
