"""What a flight session records while it follows the vehicle: the track built from the raw
MAVLink stream (vehicle time from ``time_boot_ms``, phases from the mission's progress), and
the stall watch that notices a vehicle making no progress towards its active item."""
from __future__ import annotations

import time
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flight.geo import GeoPoint
from flight.mission_items import item_positions
from flight.track import Track
from flight.truth import global_track, truth_sample, truth_track

MAV = mavlink
#: a landed state of EXTENDED_SYS_STATE that means "landing"
LANDING = MAV.MAV_LANDED_STATE_LANDING
#: characters in one STATUSTEXT
STATUSTEXT_CHUNK = 50
#: progress towards the active item smaller than this does not count against a stall
STALL_PROGRESS_M = 0.1


class ArmingReadiness:
    """What the vehicle's own health report says about arming, from the two messages PX4 fills
    from its arming checks (PX4 ``src/modules/mavlink/streams/``):

    * ``HEARTBEAT.system_status`` is ``MAV_STATE_STANDBY`` while disarmed only if commander's
      ``pre_flight_checks_pass`` holds for the current mode (else ``MAV_STATE_UNINIT``), and the
      same message carries that mode (``custom_mode``): one consistent snapshot;
    * ``SYS_STATUS`` sets ``MAV_SYS_STATUS_PREARM_CHECK`` in ``onboard_control_sensors_health``
      only if the health report's ``can_arm_mode_flags`` allow arming in the current mode.

    ``ready_since(n)`` asks for a heartbeat newer than the ``n``-th one (so that a report from
    before a parameter change or a mode switch never counts) saying STANDBY in the wanted mode,
    and no SYS_STATUS after it clearing the pre-arm bit. The mode is compared on a PX4 only
    (``custom_mode`` is autopilot-specific)."""

    def __init__(self) -> None:
        self.heartbeats = 0
        self.state: int | None = None
        self.custom_mode: int | None = None
        self.autopilot: int | None = None
        self.prearm_ok_after_heartbeat: bool | None = None

    def on_heartbeat(self, system_status: int, custom_mode: int, autopilot: int) -> None:
        self.heartbeats += 1
        self.state, self.custom_mode, self.autopilot = system_status, custom_mode, autopilot
        self.prearm_ok_after_heartbeat = None

    def on_sys_status(self, health: int) -> None:
        ok = bool(health & MAV.MAV_SYS_STATUS_PREARM_CHECK)
        self.prearm_ok_after_heartbeat = ok if self.prearm_ok_after_heartbeat is None else (
            self.prearm_ok_after_heartbeat and ok)

    def ready_since(self, n: int, custom_mode: int | None = None) -> bool:
        if self.heartbeats <= n or self.state != MAV.MAV_STATE_STANDBY or self.prearm_ok_after_heartbeat is False:
            return False
        return custom_mode is None or self.autopilot != MAV.MAV_AUTOPILOT_PX4 or self.custom_mode == custom_mode

    def describe(self) -> str:
        state = enum_label("MAV_STATE", self.state) if self.state is not None else "no heartbeat"
        prearm = {None: "", True: ", pre-arm check passed", False: ", pre-arm check failing"}[
            self.prearm_ok_after_heartbeat]
        return f"{state}{prearm}"


def enum_label(enum: str, value: int) -> str:
    """pymavlink's name of a MAVLink enum value (``MAV_STATE_STANDBY``), or the number."""
    entry = MAV.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else str(value)


class TrackRecorder:
    """Builds the track from raw messages (vehicle time from ``time_boot_ms``)."""
    def __init__(self, items: list[dict[str, Any]]):
        self.items = items
        wps = [it["seq"] for it in items if it["command"] == MAV.MAV_CMD_NAV_WAYPOINT]
        self.last_wp = max(wps) if wps else len(items) - 1
        self.t: list[float] = []
        self.pos: list[tuple[float, float, float]] = []
        self.vel: list[tuple[float, float, float]] = []
        self.seq: list[int] = []
        self.phase: list[str] = []
        self.home_local = (0.0, 0.0, 0.0)
        self.home: GeoPoint | None = None
        self.origin: GeoPoint | None = None
        self.cur_seq = -1
        self.armed = False
        self.ever_armed = False
        self.arm_boot_s: float | None = None
        self.last_boot_s = 0.0
        self.reached: dict[int, float] = {}
        self.mission_done = False
        self.land_sent = False
        self.landed_state = 0
        self.statustexts: list[tuple[float, int, str]] = []
        self.last_rx = time.monotonic()
        self.mission_acks: list[int] = []
        self.command_acks: list[tuple[int, int]] = []
        self.disarmed_after_flight = False
        self.events: dict[str, float | str] = {}  # times (s since arming) and a few names (mission_complete_from)
        self.readiness = ArmingReadiness()
        self.truth: list[tuple[float, float, float, float]] = []     # HIL_STATE_QUATERNION (flight.truth)
        self.gpi: list[tuple[float, float, float, float]] = []       # GLOBAL_POSITION_INT (boot ms, lat, lon, relative alt m)
        self.boot_ms: list[float] = []   # each sample's vehicle boot time
        self.wall_s: list[float] = []    # each sample's arrival (monotonic wall clock)
        self._chunks: dict[int, list[str]] = {}

    def rel_t(self) -> float:
        return self.last_boot_s - (self.arm_boot_s if self.arm_boot_s is not None else self.last_boot_s)

    def clock_rate(self, window_s: float = 10.0) -> float | None:
        """How fast the vehicle's clock ran against the wall clock over the last ``window_s``
        (1.0: real time). A simulator starved of CPU (more real-time PX4s than the machine's
        cores can run) runs slower, and every wall-clock timeout then means less to it: the
        reason a start fails on an overloaded machine, said in its error and its report."""
        if len(self.wall_s) < 2 or self.wall_s[-1] - self.wall_s[0] < 0.5 * window_s:
            return None
        i = int(np.searchsorted(self.wall_s, self.wall_s[-1] - window_s))
        dw = self.wall_s[-1] - self.wall_s[i]
        return (self.boot_ms[-1] - self.boot_ms[i]) / 1000.0 / dw if dw > 0 else None

    def slowest_clock(self, window_s: float = 10.0) -> float | None:
        """The lowest ``clock_rate`` over any ``window_s`` of the flight (each sample's window)."""
        if len(self.wall_s) < 2 or self.wall_s[-1] - self.wall_s[0] < window_s:
            return None
        w, b = np.asarray(self.wall_s), np.asarray(self.boot_ms) / 1000.0
        j = np.searchsorted(w, w - window_s)
        ok = w - w[j] >= 0.9 * window_s
        return float(np.min((b[ok] - b[j[ok]]) / (w[ok] - w[j[ok]]))) if ok.any() else None

    def local_position_age(self) -> float | None:
        """Wall seconds since the last LOCAL_POSITION_NED (None: none yet): whether the vehicle
        streams a local position now."""
        return time.monotonic() - self.wall_s[-1] if self.wall_s else None

    def current_phase(self) -> str:
        if not self.armed:
            return "disarmed" if self.ever_armed else "pre_arm"
        if self.land_sent or self.landed_state == LANDING:
            self.land_sent = True      # sticky until disarm (landing ends ON_GROUND, still armed)
            self.events.setdefault("land_command", self.rel_t())
            return "land"
        if not self.reached:
            return "takeoff"
        if self.mission_done:
            return "loiter"
        return "mission"

    def on(self, name: str, f: dict[str, Any]) -> None:
        self.last_rx = time.monotonic()
        handler = getattr(self, "_on_" + name.lower(), None)
        if handler is not None:
            handler(f)

    def _on_hil_state_quaternion(self, f: dict[str, Any]) -> None:
        self.truth.append(truth_sample(self.last_boot_s * 1000.0, f["lat"], f["lon"], f["alt"]))

    def _on_global_position_int(self, f: dict[str, Any]) -> None:
        self.gpi.append((float(f["time_boot_ms"]), f["lat"] * 1e-7, f["lon"] * 1e-7, f["relative_alt"] * 1e-3))

    def _on_local_position_ned(self, f: dict[str, Any]) -> None:
        self.last_boot_s = f["time_boot_ms"] / 1000.0
        self.boot_ms.append(float(f["time_boot_ms"]))
        self.wall_s.append(self.last_rx)
        hx, hy, hz = self.home_local
        self.t.append(self.rel_t())
        self.pos.append((f["y"] - hy, f["x"] - hx, -(f["z"] - hz)))
        self.vel.append((f["vy"], f["vx"], -f["vz"]))
        self.seq.append(self.cur_seq)
        self.phase.append(self.current_phase())

    def _on_heartbeat(self, f: dict[str, Any]) -> None:
        if f.get("autopilot") == MAV.MAV_AUTOPILOT_INVALID or f.get("type") in (MAV.MAV_TYPE_GCS,
                                                                                 MAV.MAV_TYPE_ONBOARD_CONTROLLER):
            return  # a GCS / onboard peer, not the vehicle
        armed = bool(int(f["base_mode"]) & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        self.readiness.on_heartbeat(int(f["system_status"]), int(f["custom_mode"]), int(f.get("autopilot", 0)))
        if armed and not self.armed:
            self.ever_armed = True
            if self.arm_boot_s is None:
                self.arm_boot_s = self.last_boot_s
        if self.armed and not armed and self.ever_armed:
            self.disarmed_after_flight = True
            self.events["disarm"] = self.rel_t()
        self.armed = armed

    def _on_sys_status(self, f: dict[str, Any]) -> None:
        self.readiness.on_sys_status(int(f["onboard_control_sensors_health"]))

    def _on_home_position(self, f: dict[str, Any]) -> None:
        self.home_local = (f["x"], f["y"], f["z"])
        self.home = GeoPoint(f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)

    def _on_gps_global_origin(self, f: dict[str, Any]) -> None:
        self.origin = GeoPoint(f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)

    def _on_mission_current(self, f: dict[str, Any]) -> None:
        self.cur_seq = int(f["seq"])
        # a lost MISSION_ITEM_REACHED must not leave us waiting: MISSION_STATE_COMPLETE
        if (int(f.get("mission_state", 0) or 0) == MAV.MISSION_STATE_COMPLETE and self.ever_armed and self.reached
                and not self.mission_done):
            self._mission_complete("MISSION_CURRENT")

    def _on_mission_item_reached(self, f: dict[str, Any]) -> None:
        s = int(f["seq"])
        if self.ever_armed:
            self.reached.setdefault(s, self.rel_t())
            if s >= self.last_wp and not self.mission_done:
                self._mission_complete("MISSION_ITEM_REACHED")

    def _mission_complete(self, source: str) -> None:
        self.mission_done = True
        self.events["last_waypoint_reached"] = self.rel_t()
        self.events["mission_complete_from"] = source
        self.reached.setdefault(self.last_wp, self.rel_t())

    def _on_extended_sys_state(self, f: dict[str, Any]) -> None:
        self.landed_state = int(f["landed_state"])

    def _on_statustext(self, f: dict[str, Any]) -> None:
        """One text per STATUSTEXT, or per chunked text: PX4 sends a text longer than 50
        characters as chunks with the same ``id`` (``chunk_seq`` 0, 1, ...), the last one shorter."""
        txt = f.get("text", "")
        if isinstance(txt, list):
            txt = "".join(chr(c) for c in txt if c)
        txt = str(txt).rstrip("\x00")
        text_id = int(f.get("id", 0) or 0)
        if text_id:
            parts = self._chunks.setdefault(text_id, [])
            if int(f.get("chunk_seq", 0) or 0) == 0:
                parts.clear()
            parts.append(txt)
            if len(txt) >= STATUSTEXT_CHUNK:
                return
            txt = "".join(self._chunks.pop(text_id))
        self.statustexts.append((self.rel_t(), int(f.get("severity", 6)), txt.strip()))

    def _on_mission_ack(self, f: dict[str, Any]) -> None:
        self.mission_acks.append(int(f["type"]))

    def _on_command_ack(self, f: dict[str, Any]) -> None:
        self.command_acks.append((int(f["command"]), int(f["result"])))

    def warnings_since(self, n: int) -> list[str]:
        """Warning-or-worse texts (STATUSTEXT and PX4 events) after the first ``n``."""
        return [s for _, sev, s in self.statustexts[n:] if sev <= MAV.MAV_SEVERITY_WARNING]

    def track(self) -> Track:
        n = len(self.t)
        t = np.array(self.t, dtype=float)
        order = np.argsort(t, kind="stable") if n else np.arange(0)
        home_offset = None
        if self.home is not None:
            hx, hy, hz = self.home_local
            home_offset = np.array([hy, hx, -hz])
        boot_ms = np.array(self.boot_ms, dtype=float)[order]
        arm_ms = self.arm_boot_s * 1000.0 if self.arm_boot_s is not None else None
        return Track(t[order], np.array(self.pos, dtype=float).reshape(n, 3)[order],
                     np.array(self.vel, dtype=float).reshape(n, 3)[order], np.array(self.seq, dtype=np.int64)[order],
                     [self.phase[i] for i in order], self.home, self.origin, home_offset, dict(self.reached),
                     {"source": "mavsdk", "statustexts": self.statustexts[-50:], "events": dict(self.events)},
                     truth=truth_track(self.truth, boot_ms, arm_ms), global_pos=global_track(self.gpi, boot_ms, self.home))


RAW_MESSAGES = ("LOCAL_POSITION_NED", "HEARTBEAT", "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "MISSION_CURRENT",
                "MISSION_ITEM_REACHED", "EXTENDED_SYS_STATE", "STATUSTEXT", "MISSION_ACK", "COMMAND_ACK", "SYS_STATUS",
                "HIL_STATE_QUATERNION", "GLOBAL_POSITION_INT")


class StallWatch:
    """No progress towards the active mission item for ``stall_s`` (plus that item's hold) in
    vehicle time: the vehicle is stuck (on a simulator's ground below the item, against a wall,
    circling a missed acceptance circle)."""

    def __init__(self, items: list[dict[str, Any]], home: GeoPoint, stall_s: float):
        self.targets = item_positions(items, home)
        self.holds = {it["seq"]: float(it["param1"]) for it in items
                      if it["command"] == MAV.MAV_CMD_NAV_WAYPOINT and np.isfinite(it["param1"])}
        self.stall_s = stall_s
        self.seq: int | None = None
        self.best = np.inf
        self.since = 0.0

    def stalled(self, seq: int, t: float, pos: np.ndarray) -> str | None:
        target = self.targets.get(seq)
        if target is None:
            return None
        d = float(np.linalg.norm(pos - target))
        if seq != self.seq or d < self.best - STALL_PROGRESS_M:
            self.seq, self.best, self.since = seq, min(d, self.best) if seq == self.seq else d, t
            return None
        if t - self.since > self.stall_s + self.holds.get(seq, 0.0):
            return (f"no progress towards mission item {seq} for {t - self.since:.0f} s (vehicle time {t:.1f} s): "
                    f"{d:.2f} m from it at local position {np.round(pos, 2).tolist()}")
        return None
