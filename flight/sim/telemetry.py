"""The built-in vehicle's telemetry (PX4's mavlink streams): one small builder per MAVLink message
it streams or answers with, ``MESSAGE_BUILDERS[msg_id](server) -> message`` (None: nothing to send
now, e.g. no home position under the ``no_home`` fault; the fields are the ones PX4 SITL fills),
and the ``StreamScheduler`` that says which streams are due at a vehicle time (their intervals
are simulated seconds, so the telemetry of a flight does not depend on the machine's load)."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from flight.sim.vocabulary import MODE_AUTO, SUB_MISSION

if TYPE_CHECKING:
    from flight.sim.server import VehicleServer
    from flight.sim.topics import VehicleState

M = mavlink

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
#: sent only when asked for (SET_MESSAGE_INTERVAL), as PX4 SITL sends its ground truth
STREAMABLE = set(DEFAULT_STREAMS) | {M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_ALTITUDE,
                                     M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION}
MAX_RATE_HZ = 50.0


class StreamScheduler:
    """The stream intervals (``DEFAULT_STREAMS``, changed by SET_MESSAGE_INTERVAL) and when each
    stream is next due, in vehicle time."""

    def __init__(self) -> None:
        self.intervals: dict[int, float | None] = dict(DEFAULT_STREAMS)
        self.next_due = dict.fromkeys(self.intervals, 0.0)

    def set_interval(self, mid: int, interval_us: float, t: float) -> None:
        """SET_MESSAGE_INTERVAL's meaning: < 0 stop, 0 the default rate, else at most ``MAX_RATE_HZ``;
        the stream is due at once."""
        if interval_us < 0:
            self.intervals[mid] = None
        elif interval_us == 0:
            self.intervals[mid] = DEFAULT_STREAMS.get(mid, 1.0)
        else:
            self.intervals[mid] = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        self.next_due[mid] = t

    def due(self, t: float) -> list[int]:
        """The streams to send at vehicle time ``t`` (in interval order), each scheduled for its
        next time (never closer than half an interval to ``t``, so one late step sends once)."""
        out = []
        for mid, interval in self.intervals.items():
            if interval is None or interval <= 0:
                continue
            if t + 1e-9 >= self.next_due.get(mid, 0.0):
                self.next_due[mid] = max(self.next_due.get(mid, 0.0) + interval, t + interval * 0.5)
                out.append(mid)
        return out


def _heartbeat(srv: VehicleServer) -> mavlink.MAVLink_message:
    m = srv.model
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if m.status.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if m.status.main_mode == MODE_AUTO:
        base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    custom = (m.status.main_mode << 16) | (m.status.sub_mode << 24)
    # PX4 (streams/HEARTBEAT.hpp): STANDBY only while commander's pre_flight_checks_pass holds
    state = M.MAV_STATE_ACTIVE if m.status.armed else M.MAV_STATE_STANDBY if srv.can_arm() else M.MAV_STATE_UNINIT
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, custom, state, 3)


def _sys_status(srv: VehicleServer) -> mavlink.MAVLink_message:
    health = SENSORS
    if srv.faults.no_home:
        health &= ~(M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK)
    if not srv.can_arm():
        health &= ~M.MAV_SYS_STATUS_PREARM_CHECK   # PX4 (streams/SYS_STATUS.hpp): can_arm_mode_flags
    return M.MAVLink_sys_status_message(SENSORS, SENSORS, health, 200, 16200, 500, 90, 0, 0, 0, 0, 0, 0)


def _extended_sys_state(srv: VehicleServer) -> mavlink.MAVLink_message:
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, srv.model.status.landed_state)


def _gps_raw_int(srv: VehicleServer) -> mavlink.MAVLink_message:
    m, s, no_home = srv.model, srv.model.state, srv.faults.no_home
    lat, lon, alt = m.global_position()
    return M.MAVLink_gps_raw_int_message(int(s.t * 1e6), 0 if no_home else 3, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                         int(alt * 1000), 80, 120, int(math.hypot(s.vel[0], s.vel[1]) * 100),
                                         65535, 0 if no_home else 12)


def _global_position_int(srv: VehicleServer) -> mavlink.MAVLink_message:
    if srv.faults.no_home:
        return None
    m, s = srv.model, srv.model.state
    lat, lon, alt = m.global_position()
    hdg = int(round(math.degrees(s.yaw) % 360 * 100))
    return M.MAVLink_global_position_int_message(
        srv.boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
        int(round(m.status.alt_rel(m.state) * 1000)), int(round(s.vel[0] * 100)), int(round(s.vel[1] * 100)),
        int(round(s.vel[2] * 100)), hdg)


def _local_position_ned(srv: VehicleServer) -> mavlink.MAVLink_message:
    s = srv.model.state
    return M.MAVLink_local_position_ned_message(srv.boot_ms, s.pos[0], s.pos[1], s.pos[2], s.vel[0], s.vel[1], s.vel[2])


def _roll_pitch(s: VehicleState) -> tuple[float, float]:
    """Tilt from the achieved acceleration (small-angle multicopter)."""
    c, sn = math.cos(s.yaw), math.sin(s.yaw)
    ax, ay = s.acc[0], s.acc[1]
    fwd, right = c * ax + sn * ay, -sn * ax + c * ay
    return math.atan2(right, 9.81), -math.atan2(fwd, 9.81)


def _attitude(srv: VehicleServer) -> mavlink.MAVLink_message:
    s = srv.model.state
    roll, pitch = _roll_pitch(s)
    return M.MAVLink_attitude_message(srv.boot_ms, roll, pitch, s.yaw, 0.0, 0.0, 0.0)


def _attitude_quaternion(srv: VehicleServer) -> mavlink.MAVLink_message:
    s = srv.model.state
    roll, pitch = _roll_pitch(s)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(s.yaw / 2), math.sin(s.yaw / 2)
    q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy)
    return M.MAVLink_attitude_quaternion_message(srv.boot_ms, *q, 0.0, 0.0, 0.0)


def _hil_state_quaternion(srv: VehicleServer) -> mavlink.MAVLink_message:
    """The vehicle's true state, as PX4 SITL sends its simulator's ground truth (streams/
    HIL_STATE_QUATERNION.hpp: time_usec 0, global position, local velocity). The built-in
    vehicle has no estimator: its truth is what it reports, so its estimator error is zero."""
    m, s = srv.model, srv.model.state
    lat, lon, alt = m.global_position()
    q = _attitude_quaternion(srv)
    return M.MAVLink_hil_state_quaternion_message(
        0, [q.q1, q.q2, q.q3, q.q4], 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
        int(round(s.vel[0] * 100)), int(round(s.vel[1] * 100)), int(round(s.vel[2] * 100)), 0, 0,
        int(s.acc[0] * 1000 / 9.81), int(s.acc[1] * 1000 / 9.81), int(s.acc[2] * 1000 / 9.81))


def _position_target_local_ned(srv: VehicleServer) -> mavlink.MAVLink_message:
    m = srv.model
    if not m.status.armed:
        return None
    return M.MAVLink_position_target_local_ned_message(srv.boot_ms, M.MAV_FRAME_LOCAL_NED, 0, *m.setpoint.pos, *m.setpoint.vel,
                                                       *m.setpoint.acc, 0.0, 0.0)


def _home_position(srv: VehicleServer) -> mavlink.MAVLink_message:
    if srv.faults.no_home:
        return None
    h, hl = srv.model.home, srv.model.status.home_local
    return M.MAVLink_home_position_message(int(round(h.lat * 1e7)), int(round(h.lon * 1e7)), int(round(h.alt * 1000)),
                                           hl[0], hl[1], hl[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                           int(srv.model.state.t * 1e6))


def _gps_global_origin(srv: VehicleServer) -> mavlink.MAVLink_message:
    if srv.faults.no_home:
        return None
    o = srv.model.origin
    return M.MAVLink_gps_global_origin_message(int(round(o.lat * 1e7)), int(round(o.lon * 1e7)), int(round(o.alt * 1000)),
                                               int(srv.model.state.t * 1e6))


def _mission_current(srv: VehicleServer) -> mavlink.MAVLink_message:
    m = srv.model
    n = len(m.items)
    st = (M.MISSION_STATE_NO_MISSION if n == 0 else
          M.MISSION_STATE_COMPLETE if m.mission_finished else
          M.MISSION_STATE_ACTIVE if (m.status.armed and m.status.sub_mode == SUB_MISSION) else M.MISSION_STATE_NOT_STARTED)
    return M.MAVLink_mission_current_message(min(m.cur_seq, max(n - 1, 0)), n, st, 0)


def _battery_status(_srv: VehicleServer) -> mavlink.MAVLink_message:
    return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500,
                                            [4050] * 4 + [65535] * 6, 500, -1, -1, 90)


def _vfr_hud(srv: VehicleServer) -> mavlink.MAVLink_message:
    m, s = srv.model, srv.model.state
    gs = math.hypot(s.vel[0], s.vel[1])
    return M.MAVLink_vfr_hud_message(gs, gs, int(math.degrees(s.yaw) % 360), 50 if m.status.armed else 0,
                                     m.global_position()[2], -s.vel[2])


def _altitude(srv: VehicleServer) -> mavlink.MAVLink_message:
    m = srv.model
    a = m.global_position()[2]
    return M.MAVLink_altitude_message(int(m.state.t * 1e6), a, a, -m.state.pos[2], m.status.alt_rel(m.state), m.status.alt_rel(m.state), float("nan"))


def _autopilot_version(srv: VehicleServer) -> mavlink.MAVLink_message:
    return M.MAVLink_autopilot_version_message(CAPABILITIES, (1 << 24) | (16 << 16), 0, 0, 0, list(b"corridor"),
                                               [0] * 8, [0] * 8, 0, 0, srv.uid)


MESSAGE_BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: _position_target_local_ned,
    M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: _hil_state_quaternion,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: _gps_global_origin,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: _mission_current,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    M.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    M.MAVLINK_MSG_ID_ALTITUDE: _altitude,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}
