"""Fly a mission on any MAVLink vehicle with MAVSDK (``mavsdk`` 4.x, the native binding), given
only a connection URL: PX4 SITL (``udpin://0.0.0.0:14540``) or the built-in vehicle (whatever
``launch_vehicle`` says); there is no code path specific to either.

The flight reads as PX4's own ``test/mavsdk_tests`` autopilot tester does, one short step each
(``FlightSession``): ``connect`` (through ``MavlinkProxy``, whose raw stream becomes the
``.tlog``), ``wait_until_healthy``, ``read_home`` (the mission is anchored at it),
``set_params`` (read back), ``upload_mission`` (downloaded back and compared field by field),
``wait_until_mission_accepted`` (mission mode while disarmed, retried while PX4 still validates
the upload, with PX4's own reason when it refuses), ``arm``, ``start_mission``, ``follow`` (records the
track; lands after the last waypoint unless the mission lands itself; ends on disarm, a stop
request, a stall, a lost link or the time limit), and ``result``.

Every failure is a ``FlightError`` subclass saying what happened: ``NoVehicle``,
``UploadRejected`` (with MAV_MISSION_RESULT), ``MissionStartRefused``, ``ArmingDenied``,
``FlightTimeout``, ``FlightStalled``, ``LinkLost`` (the last three carry the partial track).
"""
from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flight.errors import (ArmingDenied, FlightError, FlightStalled, FlightTimeout, LinkLost, MissionStartRefused,
                           NoVehicle, UploadRejected)
from flight.geo import GeoPoint
from flight.mavlink_proxy import MavlinkProxy
from flight.mission import Mission, item_positions, items_equal
from flight.track import Track

MAV = mavlink
#: a landed state of EXTENDED_SYS_STATE that means "landing"
LANDING = MAV.MAV_LANDED_STATE_LANDING
#: progress towards the active item smaller than this does not count against a stall
STALL_PROGRESS_M = 0.1


def enum_name(enum: str, value) -> str:
    """pymavlink's name of a MAVLink enum value (``MAV_RESULT_DENIED``), or the number."""
    entry = MAV.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else str(value)


@dataclass
class Timeouts:
    """Seconds. ``connect``/``health``/``link``/``mission_start`` are wall time; ``flight`` is
    vehicle time from arming to disarm (a wall-time guard of 3x it also applies)."""

    connect: float = 15.0
    health: float = 30.0
    link: float = 4.0
    flight: float = 1800.0
    param: float = 10.0
    mission_start: float = 20.0   # PX4 validates an upload for ~1.2 s before it accepts mission mode
    land: float = 90.0            # a land command (abort, stall) to disarm


@dataclass
class FlightResult:
    track: Track
    items: list[dict]
    home: GeoPoint
    tlog: Path | None
    params_set: dict[str, float]
    statustexts: list[tuple[float, int, str]]
    reached: dict[int, float]
    mission: Mission | None = None
    wall_s: float = 0.0
    vehicle_s: float = 0.0
    aborted: bool = False
    meta: dict = field(default_factory=dict)


class _Recorder:
    """Builds the track from raw messages (vehicle time from ``time_boot_ms``)."""

    def __init__(self, items: list[dict]):
        self.items = items
        wps = [it["seq"] for it in items if it["command"] == MAV.MAV_CMD_NAV_WAYPOINT]
        self.last_wp = max(wps) if wps else len(items) - 1
        self.t: list[float] = []
        self.pos: list[tuple] = []
        self.vel: list[tuple] = []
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
        self.events: dict[str, float] = {}

    def rel_t(self) -> float:
        return self.last_boot_s - (self.arm_boot_s if self.arm_boot_s is not None else self.last_boot_s)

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

    def on(self, name: str, f: dict) -> None:
        self.last_rx = time.monotonic()
        handler = getattr(self, "_on_" + name.lower(), None)
        if handler is not None:
            handler(f)

    def _on_local_position_ned(self, f: dict) -> None:
        self.last_boot_s = f["time_boot_ms"] / 1000.0
        hx, hy, hz = self.home_local
        self.t.append(self.rel_t())
        self.pos.append((f["y"] - hy, f["x"] - hx, -(f["z"] - hz)))
        self.vel.append((f["vy"], f["vx"], -f["vz"]))
        self.seq.append(self.cur_seq)
        self.phase.append(self.current_phase())

    def _on_heartbeat(self, f: dict) -> None:
        if f.get("autopilot") == MAV.MAV_AUTOPILOT_INVALID or f.get("type") in (MAV.MAV_TYPE_GCS,
                                                                                 MAV.MAV_TYPE_ONBOARD_CONTROLLER):
            return  # a GCS / onboard peer, not the vehicle
        armed = bool(int(f["base_mode"]) & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed and not self.armed:
            self.ever_armed = True
            if self.arm_boot_s is None:
                self.arm_boot_s = self.last_boot_s
        if self.armed and not armed and self.ever_armed:
            self.disarmed_after_flight = True
            self.events["disarm"] = self.rel_t()
        self.armed = armed

    def _on_home_position(self, f: dict) -> None:
        self.home_local = (f["x"], f["y"], f["z"])
        self.home = GeoPoint(f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)

    def _on_gps_global_origin(self, f: dict) -> None:
        self.origin = GeoPoint(f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)

    def _on_mission_current(self, f: dict) -> None:
        self.cur_seq = int(f["seq"])
        # a lost MISSION_ITEM_REACHED must not leave us waiting: MISSION_STATE_COMPLETE
        if (int(f.get("mission_state", 0) or 0) == MAV.MISSION_STATE_COMPLETE and self.ever_armed and self.reached
                and not self.mission_done):
            self._mission_complete("MISSION_CURRENT")

    def _on_mission_item_reached(self, f: dict) -> None:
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

    def _on_extended_sys_state(self, f: dict) -> None:
        self.landed_state = int(f["landed_state"])

    def _on_statustext(self, f: dict) -> None:
        txt = f.get("text", "")
        if isinstance(txt, list):
            txt = "".join(chr(c) for c in txt if c)
        self.statustexts.append((self.rel_t(), int(f.get("severity", 6)), str(txt).rstrip("\x00").strip()))

    def _on_mission_ack(self, f: dict) -> None:
        self.mission_acks.append(int(f["type"]))

    def _on_command_ack(self, f: dict) -> None:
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
        return Track(t[order], np.array(self.pos, dtype=float).reshape(n, 3)[order],
                     np.array(self.vel, dtype=float).reshape(n, 3)[order], np.array(self.seq, dtype=np.int64)[order],
                     [self.phase[i] for i in order], self.home, self.origin, home_offset, dict(self.reached),
                     {"source": "mavsdk", "statustexts": self.statustexts[-50:], "events": dict(self.events)})


RAW_MESSAGES = ("LOCAL_POSITION_NED", "HEARTBEAT", "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "MISSION_CURRENT",
                "MISSION_ITEM_REACHED", "EXTENDED_SYS_STATE", "STATUSTEXT", "MISSION_ACK", "COMMAND_ACK")


class _StallWatch:
    """No progress towards the active mission item for ``stall_s`` (plus that item's hold) in
    vehicle time: the vehicle is stuck (on a simulator's ground below the item, against a wall,
    circling a missed acceptance circle)."""

    def __init__(self, items: list[dict], home: GeoPoint, stall_s: float):
        self.targets = item_positions(items, home)
        self.holds = {it["seq"]: float(it["param1"]) for it in items
                      if it["command"] == MAV.MAV_CMD_NAV_WAYPOINT and np.isfinite(it["param1"])}
        self.stall_s = stall_s
        self.seq = None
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


def _quiet_mavsdk_logs() -> None:
    """MAVSDK prints every log line to stdout; keep warnings and errors only."""
    try:
        from mavsdk import LogLevel, log_subscribe
        log_subscribe(lambda level, msg, file, line: level < LogLevel.WARN or "Bad file descriptor" in msg)
    except Exception:
        pass


async def _answer(coro, seconds: float, what: str):
    try:
        return await asyncio.wait_for(coro, seconds)
    except asyncio.TimeoutError:
        raise FlightTimeout(f"{what}: no answer from the vehicle within {seconds:.0f} s") from None


class FlightSession:
    """One flight on one vehicle, as a sequence of named steps (see module doc)."""

    def __init__(self, url: str, timeouts: Timeouts, tlog_path: str | Path | None, record_uplink: bool,
                 progress: Callable[[dict], None] | None):
        self.url = url
        self.to = timeouts
        self.tlog_path = Path(tlog_path) if tlog_path else None
        self.progress = progress or (lambda ev: None)
        self.proxy = MavlinkProxy(url, tlog_path, record_uplink=record_uplink)
        self.queue: asyncio.Queue = asyncio.Queue()
        self.tasks: list[asyncio.Task] = []
        self.rec = _Recorder([])
        self.wall0 = time.monotonic()
        self.mav = None
        self.system = None
        self.params_set: dict[str, float] = {}
        self.aborted = False

    # ---- steps --------------------------------------------------------------------------------
    async def connect(self) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

        _quiet_mavsdk_logs()
        self.proxy.start()
        self.mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await self.mav.add_any_connection(self.proxy.mavsdk_url)
        self.system = await self.mav.first_autopilot(timeout_s=self.to.connect)
        if self.system is None:
            link = f"; {self.proxy.link_error}" if self.proxy.link_error else ""
            raise NoVehicle(f"no MAVLink vehicle answered on {self.url} within {self.to.connect:.0f} s "
                            f"({self.proxy.stats['from_vehicle']} reads from the vehicle{link}); is the vehicle "
                            "running and sending there?")
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        # one plugin instance each for the whole flight (a new telemetry plugin has no home cached yet)
        self.tel, self.action = TelemetryAsync(self.system), ActionAsync(self.system)
        self.mission_raw, self.param = MissionRawAsync(self.system), ParamAsync(self.system)
        self.tasks.append(asyncio.create_task(self._pump()))
        self.tasks.append(asyncio.create_task(self._drain()))
        self.tasks.append(asyncio.create_task(self._events()))

    async def _pump(self) -> None:
        # one subscription to every message keeps the vehicle's order (a MISSION_ITEM_REACHED is
        # timed by the LOCAL_POSITION_NED before it, which separate subscriptions would lose)
        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync

        wanted = set(RAW_MESSAGES)
        async for m in MavlinkDirectAsync(self.system).subscribe_message(""):
            if m.message_name in wanted:
                try:
                    self.queue.put_nowait((m.message_name, json.loads(m.fields_json)))
                except ValueError:
                    pass

    async def _drain(self) -> None:
        while True:
            name, f = await self.queue.get()
            new = name == "MISSION_ITEM_REACHED" and int(f["seq"]) not in self.rec.reached
            self.rec.on(name, f)
            if new and self.rec.ever_armed:
                self.progress({"event": "reached", "seq": int(f["seq"]), "t": self.rec.rel_t(), "of": self.rec.last_wp})

    async def _events(self) -> None:
        """PX4 says most of its reasons (mission rejected, mode not available) as events, not
        STATUSTEXT: keep them beside the status texts."""
        from mavsdk.asyncio.plugins.events import EventsAsync

        try:
            async for ev in EventsAsync(self.system).subscribe_events():
                sev = min(int(getattr(ev.log_level, "value", ev.log_level)), MAV.MAV_SEVERITY_DEBUG)
                self.rec.statustexts.append((self.rec.rel_t(), sev, f"{ev.message} [event {ev.event_name}]"))
        except Exception:
            return  # a vehicle without the events protocol

    async def wait_until_healthy(self) -> None:
        tel = self.tel

        async def healthy():
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok and h.is_local_position_ok:
                    return h
        try:
            await asyncio.wait_for(healthy(), self.to.health)
        except asyncio.TimeoutError:
            h = await tel.health()
            raise FlightTimeout(f"vehicle at {self.url} not ready within {self.to.health:.0f} s: global position ok "
                                f"{h.is_global_position_ok}, local position ok {h.is_local_position_ok}, home "
                                f"{h.is_home_position_ok}") from None
        for setter in (tel.set_rate_position_velocity_ned, tel.set_rate_position):
            try:
                await asyncio.wait_for(setter(20.0), 5.0)
            except Exception:
                pass  # a vehicle that streams at its own rate is fine

    async def read_home(self) -> GeoPoint:
        hp = await _answer(self.tel.home(), self.to.health, "home position")
        home = GeoPoint(float(hp.latitude_deg), float(hp.longitude_deg), float(hp.absolute_altitude_m))
        self.rec.home = home
        self.rec.home_local = (hp.local_north_m, hp.local_east_m, hp.local_down_m)
        return home

    def use_items(self, items: list[dict]) -> None:
        old = self.rec
        self.rec = _Recorder(items)
        self.rec.home, self.rec.home_local, self.rec.statustexts = old.home, old.home_local, old.statustexts

    async def set_params(self, params: dict[str, float]) -> None:
        for name, value in params.items():
            self.params_set[name] = await self._set_param(name, value)

    async def _set_param(self, name: str, value: float) -> float:
        from mavsdk.asyncio.plugins.param import ParamError, ParamResult

        p = self.param
        is_int = isinstance(value, int) and not isinstance(value, bool)
        for kind in (("int",) if is_int else ("float", "int")):
            try:
                if kind == "float":
                    await asyncio.wait_for(p.set_param_float(name, float(value)), self.to.param)
                    got = await asyncio.wait_for(p.get_param_float(name), self.to.param)
                    if abs(float(got) - float(value)) > 1e-4 * max(1.0, abs(float(value))):
                        raise FlightError(f"parameter {name}: set {value}, vehicle reports {got}")
                else:
                    await asyncio.wait_for(p.set_param_int(name, int(round(value))), self.to.param)
                    got = await asyncio.wait_for(p.get_param_int(name), self.to.param)
                return float(got)
            except ParamError as exc:
                if exc.result == ParamResult.WRONG_TYPE and kind == "float":
                    continue
                raise FlightError(f"vehicle did not accept parameter {name}={value}: {exc.result.name}") from None
            except asyncio.TimeoutError:
                raise FlightTimeout(f"parameter {name}: no answer within {self.to.param:.0f} s") from None
        raise FlightError(f"vehicle did not accept parameter {name}={value}")

    async def upload_mission(self, items: list[dict]) -> None:
        """Upload with the mission protocol, then download it back and compare field by field."""
        from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawError

        mr = self.mission_raw
        acks_before, texts_before = len(self.rec.mission_acks), len(self.rec.statustexts)
        mitems = [MissionItem(it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
                              it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"],
                              it.get("mission_type", 0)) for it in items]
        budget = max(30.0, 0.5 * len(items))
        try:
            await asyncio.wait_for(mr.upload_mission(mitems), budget)
        except MissionRawError as exc:
            await asyncio.sleep(0.3)
            codes = [c for c in self.rec.mission_acks[acks_before:] if c != MAV.MAV_MISSION_ACCEPTED]
            code = codes[-1] if codes else None
            texts = self.rec.warnings_since(texts_before)
            raise UploadRejected(f"vehicle rejected the mission upload: "
                                 f"{enum_name('MAV_MISSION_RESULT', code) if code is not None else 'no MISSION_ACK seen'}"
                                 f"{f' ({code})' if code is not None else ''}, MAVSDK result {exc.result.name}"
                                 + (f"; vehicle says: {texts[-1]}" if texts else ""),
                                 code if code is not None else exc.result) from None
        except asyncio.TimeoutError:
            raise FlightTimeout("mission upload did not finish in time") from None
        try:
            down = await asyncio.wait_for(mr.download_mission(), budget)
        except MissionRawError as exc:
            raise FlightError(f"could not download the mission back for verification: {exc.result.name}") from None
        got = [{"seq": d.seq, "frame": d.frame, "command": d.command, "autocontinue": d.autocontinue,
                "param1": d.param1, "param2": d.param2, "param3": d.param3, "param4": d.param4, "x": d.x, "y": d.y,
                "z": d.z, "mission_type": d.mission_type} for d in down]
        diffs = items_equal([{k: v for k, v in it.items() if k != "current"} for it in items], got)
        if diffs:
            raise UploadRejected("mission downloaded back differs from the upload: " + "; ".join(diffs[:5]), "MISMATCH")

    async def wait_until_mission_accepted(self) -> int:
        """Switch to mission mode while still disarmed, retrying until the vehicle accepts it.
        PX4 validates a new upload (feasibility checks) for about a second and refuses mission
        mode until then ("Switching to Mission is currently not available"); arming first and
        starting 8 ms later raced that check (7 of 14 starts refused). A vehicle that still
        refuses after ``Timeouts.mission_start`` ends the flight with its own reason. MAVSDK's
        ``arm`` puts PX4 back in Hold before arming; ``start_mission`` then starts at once."""
        attempts = await self.start_mission(self.to.mission_start)
        self.rec.events["mission_mode_attempts"] = attempts
        return attempts

    async def start_mission(self, budget_s: float = 5.0) -> int:
        """Mission mode, retried every 0.25 s for ``budget_s``; returns the attempts it took."""
        from mavsdk.asyncio.plugins.mission_raw import MissionRawError

        mr = self.mission_raw
        texts_before = len(self.rec.statustexts)
        deadline = time.monotonic() + budget_s
        attempts, last = 0, None
        while True:
            attempts += 1
            try:
                await asyncio.wait_for(mr.start_mission(), 10.0)
                return attempts
            except MissionRawError as exc:
                last = exc.result.name
            except asyncio.TimeoutError:
                last = "no answer within 10 s"
            if time.monotonic() > deadline:
                texts = self.rec.warnings_since(texts_before)
                raise MissionStartRefused(
                    f"vehicle refused to start the mission for {budget_s:.0f} s ({attempts} attempts, "
                    f"last answer {last})" + (f"; vehicle says: {'; '.join(dict.fromkeys(texts[-3:]))}" if texts
                                               else "; the vehicle gave no reason"), last)
            await asyncio.sleep(0.25)

    async def arm(self) -> None:
        from mavsdk.asyncio.plugins.action import ActionError

        acks_before, texts_before = len(self.rec.command_acks), len(self.rec.statustexts)
        try:
            await asyncio.wait_for(self.action.arm(), 15.0)
        except ActionError as exc:
            await asyncio.sleep(0.3)
            codes = [r for c, r in self.rec.command_acks[acks_before:] if c == MAV.MAV_CMD_COMPONENT_ARM_DISARM]
            texts = self.rec.warnings_since(texts_before)
            raise ArmingDenied(f"vehicle refused to arm: {exc.result.name}"
                               + (f" (COMMAND_ACK {enum_name('MAV_RESULT', codes[-1])})" if codes else "")
                               + (f"; vehicle says: {texts[-1]}" if texts else ""), exc.result) from None
        except asyncio.TimeoutError:
            raise ArmingDenied("vehicle did not answer the arm command within 15 s") from None

    async def land(self, why: str) -> None:
        """Command a landing where the vehicle is (not RTL: in a corridor the straight line home
        crosses walls and floors)."""
        from mavsdk.asyncio.plugins.action import ActionError

        try:
            await asyncio.wait_for(self.action.land(), 10.0)
        except (ActionError, asyncio.TimeoutError) as exc:
            raise FlightError(f"vehicle refused the land command ({why}): {exc}") from None
        self.rec.land_sent = True
        self.rec.events.setdefault("land_command", self.rec.rel_t())
        self.rec.events.setdefault("land_reason", why)

    async def follow(self, items: list[dict], home: GeoPoint, *, stop_event=None, stall_s: float | None = None) -> None:
        """Record until the vehicle disarms after the flight. Lands after the last waypoint
        (unless the mission lands itself), on a stop request (``stop_event.is_set()``) and on a
        stall; raises on a stall, a lost link and the time limit (with the partial track)."""
        rec = self.rec
        lands_itself = bool(items) and items[-1]["command"] == MAV.MAV_CMD_NAV_LAND
        watch = _StallWatch(items, home, stall_s) if stall_s else None
        stall_msg, land_deadline = None, None
        wall_armed = time.monotonic()
        while not rec.disarmed_after_flight:
            await asyncio.sleep(0.05)
            now = time.monotonic()
            if now - rec.last_rx > self.to.link:
                raise LinkLost(f"telemetry stopped {self.to.link:.0f} s ago (vehicle time {rec.rel_t():.1f} s, mission "
                               f"item {rec.cur_seq}); the partial track ({len(rec.t)} samples) is kept", rec.track())
            if rec.land_sent and land_deadline is None:
                land_deadline = now + self.to.land
            if stop_event is not None and stop_event.is_set() and not self.aborted:
                self.aborted = True
                self.progress({"event": "stopping", "t": rec.rel_t(), "why": "stop requested: landing"})
                await self.land("stop requested")
            elif rec.mission_done and not lands_itself and not rec.land_sent:
                await self.land("mission complete")
            elif watch is not None and stall_msg is None and rec.ever_armed and rec.pos and not rec.land_sent:
                stall_msg = watch.stalled(rec.cur_seq, rec.rel_t(), np.asarray(rec.pos[-1]))
                if stall_msg:
                    self.progress({"event": "stalled", "t": rec.rel_t(), "why": stall_msg})
                    await self.land("stalled")
            if land_deadline is not None and now > land_deadline:
                raise FlightTimeout(f"vehicle did not land within {self.to.land:.0f} s of the land command "
                                    f"({rec.events.get('land_reason')})", rec.track())
            if rec.rel_t() > self.to.flight or now - wall_armed > 3 * self.to.flight:
                raise FlightTimeout(f"flight not finished after {rec.rel_t():.0f} s vehicle time (limit "
                                    f"{self.to.flight:.0f} s; mission item {rec.cur_seq}, phase {rec.current_phase()})",
                                    rec.track())
        await asyncio.sleep(0.3)
        while not self.queue.empty():
            await asyncio.sleep(0.05)
        if stall_msg:
            raise FlightStalled(f"flight stalled: {stall_msg}; landed there", rec.track())

    def result(self, items: list[dict], home: GeoPoint, mission: Mission | None) -> FlightResult:
        track = self.rec.track()
        air = track.airborne()
        if air.sum() > 2:
            dt = np.diff(track.t[air])
            track.meta["rate_hz"] = float(1.0 / np.median(dt)) if np.median(dt) > 0 else None
        return FlightResult(track, items, home, self.tlog_path, dict(self.params_set), list(self.rec.statustexts),
                            dict(self.rec.reached), mission, wall_s=time.monotonic() - self.wall0,
                            vehicle_s=float(track.t[-1]) if len(track) else 0.0, aborted=self.aborted,
                            meta={"proxy": dict(self.proxy.stats), "events": dict(self.rec.events)})

    async def close(self) -> None:
        for t in self.tasks:
            t.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)
        if self.mav is not None:
            try:
                self.mav.destroy()
            except Exception:
                pass
        self.proxy.close()


async def fly_mission_async(mission: Mission | Callable[[GeoPoint], Mission], url: str, *,
                            params: dict[str, float] | None = None, tlog_path: str | Path | None = None,
                            timeouts: Timeouts | None = None, progress: Callable[[dict], None] | None = None,
                            record_uplink: bool = False, stop_event=None, stall_s: float | None = None) -> FlightResult:
    """Fly ``mission`` (or ``mission(home)``) on the vehicle at ``url`` (see module docstring).
    ``stop_event`` (anything with ``is_set()``, e.g. a ``threading.Event``) lands the vehicle and
    ends the flight with its partial track (``FlightResult.aborted``); ``stall_s`` enables the
    stall check."""
    session = FlightSession(url, timeouts or Timeouts(), tlog_path, record_uplink, progress)
    try:
        await session.connect()
        await session.wait_until_healthy()
        home = await session.read_home()
        m_obj = mission(home) if callable(mission) else mission
        items = m_obj.items if isinstance(m_obj, Mission) else list(m_obj)
        session.use_items(items)
        await session.set_params(_with_takeoff_altitude(params or {}, m_obj))
        await session.upload_mission(items)
        session.progress({"event": "uploaded", "items": len(items)})
        await session.wait_until_mission_accepted()
        await session.arm()
        await session.start_mission()
        session.progress({"event": "armed", "t": 0.0})
        await session.follow(items, home, stop_event=stop_event, stall_s=stall_s)
        return session.result(items, home, m_obj if isinstance(m_obj, Mission) else None)
    except (FlightTimeout, LinkLost, FlightStalled) as exc:
        if getattr(exc, "track", None) is None:
            exc.track = session.rec.track()
        raise
    finally:
        await session.close()


def _with_takeoff_altitude(params: dict[str, float], mission) -> dict[str, float]:
    """PX4 raises a takeoff below ``MIS_TAKEOFF_ALT`` (2.5 m) to it whenever it plans the takeoff
    itself (takeoff mode, a climb inserted before the first item): under a 3.5 m ceiling that
    is a collision. So the mission's own takeoff altitude is set as ``MIS_TAKEOFF_ALT`` too."""
    out = dict(params)
    if isinstance(mission, Mission) and "MIS_TAKEOFF_ALT" not in out:
        out["MIS_TAKEOFF_ALT"] = round(float(mission.takeoff_alt), 3)
    return out


def fly_mission(mission, url: str, **kw) -> FlightResult:
    """Synchronous wrapper of ``fly_mission_async``."""
    return asyncio.run(fly_mission_async(mission, url, **kw))
