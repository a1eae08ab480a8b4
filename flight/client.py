"""Fly a mission on any MAVLink vehicle with MAVSDK (``mavsdk`` 4.x, the native binding), given
only a connection URL: PX4 SITL (``udpin://0.0.0.0:14540``) or the built-in vehicle (whatever
``launch_vehicle`` says); there is no code path specific to either.

Sequence: relay the link through ``MavlinkProxy`` (the raw stream becomes the ``.tlog``),
connect, wait until the vehicle is healthy and reports a home position, anchor the mission at
that home (``mission`` may be a callable ``home -> Mission``), set the PX4 parameters the profile
asks for and read them back, upload with ``mission_raw`` and download it back to compare field
by field, arm, start, record the track (LOCAL_POSITION_NED at >= 10 Hz in vehicle time, relative
to home, with mission progress and phase), land after the last waypoint unless the mission
lands itself, wait for disarm. Every failure is a ``FlightError`` subclass with a message saying
what happened: ``NoVehicle``, ``UploadRejected`` (with the MAVLink MAV_MISSION_RESULT code),
``ArmingDenied``, ``FlightTimeout``, ``LinkLost`` (both carry the partial track).
"""
from __future__ import annotations

import asyncio
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from flight.errors import (ArmingDenied, FlightError, FlightTimeout, LinkLost, MissionError, NoVehicle,
                           UploadRejected)
from flight.geo import GeoPoint
from flight.mavlink_proxy import MavlinkProxy
from flight.mission import MAV_CMD_NAV_LAND, MAV_CMD_NAV_WAYPOINT, Mission, items_equal
from flight.track import Track

MAV_MISSION_RESULT = {0: "MAV_MISSION_ACCEPTED", 1: "MAV_MISSION_ERROR", 2: "MAV_MISSION_UNSUPPORTED_FRAME",
                      3: "MAV_MISSION_UNSUPPORTED", 4: "MAV_MISSION_NO_SPACE", 5: "MAV_MISSION_INVALID",
                      6: "MAV_MISSION_INVALID_PARAM1", 7: "MAV_MISSION_INVALID_PARAM2", 8: "MAV_MISSION_INVALID_PARAM3",
                      9: "MAV_MISSION_INVALID_PARAM4", 10: "MAV_MISSION_INVALID_PARAM5_X",
                      11: "MAV_MISSION_INVALID_PARAM6_Y", 12: "MAV_MISSION_INVALID_PARAM7",
                      13: "MAV_MISSION_INVALID_SEQUENCE", 14: "MAV_MISSION_DENIED",
                      15: "MAV_MISSION_OPERATION_CANCELLED"}
MAV_RESULT = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
              5: "IN_PROGRESS", 6: "CANCELLED"}
MAV_CMD_COMPONENT_ARM_DISARM = 400


@dataclass
class Timeouts:
    """Seconds. ``connect``/``health``/``link`` are wall time; ``flight`` is vehicle time from
    arming to disarm (a wall-time guard of 3x it also applies)."""

    connect: float = 15.0
    health: float = 30.0
    link: float = 4.0
    flight: float = 1800.0
    param: float = 10.0


@dataclass
class FlightResult:
    track: Track
    items: list[dict]
    home: GeoPoint
    tlog: Path | None
    params_set: dict[str, float]
    statustexts: list[tuple[float, int, str]]
    reached: dict[int, float]
    download_matches: bool
    mission: Mission | None = None
    wall_s: float = 0.0
    vehicle_s: float = 0.0
    meta: dict = field(default_factory=dict)


class _Recorder:
    """Builds the track from raw messages (vehicle time from ``time_boot_ms``)."""

    def __init__(self, items: list[dict]):
        self.items = items
        wps = [it["seq"] for it in items if it["command"] == MAV_CMD_NAV_WAYPOINT]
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
        if self.land_sent or self.landed_state == 4:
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
        if name == "LOCAL_POSITION_NED":
            self.last_boot_s = f["time_boot_ms"] / 1000.0
            hx, hy, hz = self.home_local
            self.t.append(self.rel_t())
            self.pos.append((f["y"] - hy, f["x"] - hx, -(f["z"] - hz)))
            self.vel.append((f["vy"], f["vx"], -f["vz"]))
            self.seq.append(self.cur_seq)
            self.phase.append(self.current_phase())
        elif name == "HEARTBEAT":
            if f.get("autopilot") == 8 or f.get("type") in (6, 18):  # a GCS / onboard peer, not the vehicle
                return
            armed = bool(int(f["base_mode"]) & 128)
            if armed and not self.armed:
                self.ever_armed = True
                if self.arm_boot_s is None:
                    self.arm_boot_s = self.last_boot_s
            if self.armed and not armed and self.ever_armed:
                self.disarmed_after_flight = True
                self.events["disarm"] = self.rel_t()
            self.armed = armed
        elif name == "HOME_POSITION":
            self.home_local = (f["x"], f["y"], f["z"])
            self.home = GeoPoint(f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)
        elif name == "GPS_GLOBAL_ORIGIN":
            self.origin = GeoPoint(f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)
        elif name == "MISSION_CURRENT":
            self.cur_seq = int(f["seq"])
            # a lost MISSION_ITEM_REACHED must not leave us waiting: MISSION_STATE_COMPLETE (5)
            if int(f.get("mission_state", 0) or 0) == 5 and self.ever_armed and self.reached and not self.mission_done:
                self.mission_done = True
                self.events["last_waypoint_reached"] = self.rel_t()
                self.events["mission_complete_from"] = "MISSION_CURRENT"
                self.reached.setdefault(self.last_wp, self.rel_t())
        elif name == "MISSION_ITEM_REACHED":
            s = int(f["seq"])
            if self.ever_armed:
                self.reached.setdefault(s, self.rel_t())
                if s >= self.last_wp and not self.mission_done:
                    self.mission_done = True
                    self.events["last_waypoint_reached"] = self.rel_t()
        elif name == "EXTENDED_SYS_STATE":
            self.landed_state = int(f["landed_state"])
        elif name == "STATUSTEXT":
            txt = f.get("text", "")
            if isinstance(txt, list):
                txt = "".join(chr(c) for c in txt if c)
            self.statustexts.append((self.rel_t(), int(f.get("severity", 6)), str(txt).rstrip("\x00").strip()))
        elif name == "MISSION_ACK":
            self.mission_acks.append(int(f["type"]))
        elif name == "COMMAND_ACK":
            self.command_acks.append((int(f["command"]), int(f["result"])))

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


def _quiet_mavsdk_logs() -> None:
    """MAVSDK prints every log line to stdout; keep warnings and errors only."""
    try:
        from mavsdk import LogLevel, log_subscribe
        log_subscribe(lambda level, msg, file, line: level < LogLevel.WARN or "Bad file descriptor" in msg)
    except Exception:
        pass


async def _with_timeout(coro, seconds: float, what: str):
    try:
        return await asyncio.wait_for(coro, seconds)
    except asyncio.TimeoutError:
        raise FlightTimeout(f"{what}: no answer from the vehicle within {seconds:.0f} s") from None


async def fly_mission_async(mission: Mission | Callable[[GeoPoint], Mission], url: str, *,
                            params: dict[str, float] | None = None, tlog_path: str | Path | None = None,
                            timeouts: Timeouts | None = None, telemetry_hz: float = 20.0,
                            progress: Callable[[dict], None] | None = None, record_uplink: bool = False) -> FlightResult:
    """Fly ``mission`` on the vehicle at ``url`` (see module docstring)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.action import ActionError
    from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync, MissionRawError
    from mavsdk.asyncio.plugins.param import ParamAsync, ParamError, ParamResult
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    to = timeouts or Timeouts()
    wall0 = time.monotonic()
    _quiet_mavsdk_logs()
    proxy = MavlinkProxy(url, tlog_path, record_uplink=record_uplink).start()
    tasks: list[asyncio.Task] = []
    rec: _Recorder | None = None
    queue: asyncio.Queue = asyncio.Queue()
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mav.add_any_connection(proxy.mavsdk_url)
        system = await mav.first_autopilot(timeout_s=to.connect)
        if system is None:
            raise NoVehicle(f"no MAVLink vehicle answered on {url} within {to.connect:.0f} s "
                            f"({proxy.stats['from_vehicle']} datagrams received); is the vehicle running and sending there?")
        tel = TelemetryAsync(system)
        direct = MavlinkDirectAsync(system)

        wanted = set(RAW_MESSAGES)

        async def pump():
            # one subscription to every message keeps the vehicle's order (a MISSION_ITEM_REACHED
            # is timed by the LOCAL_POSITION_NED before it, which separate subscriptions would lose)
            async for m in direct.subscribe_message(""):
                if m.message_name in wanted:
                    try:
                        queue.put_nowait((m.message_name, json.loads(m.fields_json)))
                    except ValueError:
                        pass

        tasks.append(asyncio.create_task(pump()))

        # healthy, with a home position
        async def healthy():
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok and h.is_local_position_ok:
                    return h
        try:
            await asyncio.wait_for(healthy(), to.health)
        except asyncio.TimeoutError:
            h = await tel.health()
            raise FlightTimeout(f"vehicle at {url} not ready within {to.health:.0f} s: global position ok "
                                f"{h.is_global_position_ok}, local position ok {h.is_local_position_ok}, home "
                                f"{h.is_home_position_ok}") from None
        hp = await _with_timeout(tel.home(), to.health, "home position")
        home = GeoPoint(float(hp.latitude_deg), float(hp.longitude_deg), float(hp.absolute_altitude_m))
        m_obj = mission(home) if callable(mission) else mission
        items = m_obj.items if isinstance(m_obj, Mission) else list(m_obj)
        rec = _Recorder(items)
        rec.home = home
        rec.home_local = (hp.local_north_m, hp.local_east_m, hp.local_down_m)

        async def drain():
            while True:
                name, f = await queue.get()
                rec.on(name, f)
                if progress is not None and name == "MISSION_ITEM_REACHED":
                    progress({"event": "reached", "seq": int(f["seq"]), "t": rec.rel_t(), "of": rec.last_wp})

        tasks.append(asyncio.create_task(drain()))
        for setter in (tel.set_rate_position_velocity_ned, tel.set_rate_position):
            try:
                await asyncio.wait_for(setter(telemetry_hz), 5.0)
            except Exception:
                pass  # a vehicle that streams at its own rate is fine; the rate is checked below

        # parameters
        p = ParamAsync(system)
        params_set: dict[str, float] = {}
        for name, value in (params or {}).items():
            is_int = isinstance(value, int) and not isinstance(value, bool)
            for attempt in (("int",) if is_int else ("float", "int")):
                try:
                    if attempt == "float":
                        await asyncio.wait_for(p.set_param_float(name, float(value)), to.param)
                        got = await asyncio.wait_for(p.get_param_float(name), to.param)
                    else:
                        await asyncio.wait_for(p.set_param_int(name, int(round(value))), to.param)
                        got = await asyncio.wait_for(p.get_param_int(name), to.param)
                    if abs(float(got) - float(value)) > 1e-4 * max(1.0, abs(float(value))) and attempt == "float":
                        raise FlightError(f"parameter {name}: set {value}, vehicle reports {got}")
                    params_set[name] = float(got)
                    break
                except ParamError as exc:
                    if exc.result == ParamResult.WRONG_TYPE and attempt == "float":
                        continue
                    raise FlightError(f"vehicle did not accept parameter {name}={value}: {exc.result.name}") from None
                except asyncio.TimeoutError:
                    raise FlightTimeout(f"parameter {name}: no answer within {to.param:.0f} s") from None

        # upload, then download and compare
        mr = MissionRawAsync(system)
        acks_before = len(rec.mission_acks)
        mitems = [MissionItem(it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
                              it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"],
                              it.get("mission_type", 0)) for it in items]
        try:
            await asyncio.wait_for(mr.upload_mission(mitems), max(30.0, 0.5 * len(items)))
        except MissionRawError as exc:
            await asyncio.sleep(0.2)
            codes = rec.mission_acks[acks_before:]
            code = next((c for c in reversed(codes) if c != 0), None)
            name = MAV_MISSION_RESULT.get(code, str(code)) if code is not None else "no MISSION_ACK seen"
            texts = [s for _, sev, s in rec.statustexts[-3:] if sev <= 4]
            raise UploadRejected(f"vehicle rejected the mission upload: {name}"
                                 f"{f' ({code})' if code is not None else ''}, MAVSDK result {exc.result.name}"
                                 + (f"; vehicle says: {texts[-1]}" if texts else ""), code if code is not None else exc.result) from None
        except asyncio.TimeoutError:
            raise FlightTimeout("mission upload did not finish in time") from None
        try:
            down = await asyncio.wait_for(mr.download_mission(), max(30.0, 0.5 * len(items)))
        except MissionRawError as exc:
            raise FlightError(f"could not download the mission back for verification: {exc.result.name}") from None
        got = [{"seq": d.seq, "frame": d.frame, "command": d.command, "current": d.current, "autocontinue": d.autocontinue,
                "param1": d.param1, "param2": d.param2, "param3": d.param3, "param4": d.param4, "x": d.x, "y": d.y,
                "z": d.z, "mission_type": d.mission_type} for d in down]
        diffs = items_equal([{k: v for k, v in it.items() if k != "current"} for it in items],
                            [{k: v for k, v in it.items() if k != "current"} for it in got])
        if diffs:
            raise UploadRejected("mission downloaded back differs from the upload: " + "; ".join(diffs[:5]), "MISMATCH")

        # arm and start
        action = ActionAsync(system)
        acks_before = len(rec.command_acks)
        try:
            await asyncio.wait_for(action.arm(), 15.0)
        except ActionError as exc:
            await asyncio.sleep(0.3)
            codes = [r for c, r in rec.command_acks[acks_before:] if c == MAV_CMD_COMPONENT_ARM_DISARM]
            texts = [s for _, sev, s in rec.statustexts[-5:] if sev <= 4 or "denied" in s.lower()]
            raise ArmingDenied(f"vehicle refused to arm: {exc.result.name}"
                               + (f" (COMMAND_ACK {MAV_RESULT.get(codes[-1], codes[-1])})" if codes else "")
                               + (f"; vehicle says: {texts[-1]}" if texts else ""), exc.result) from None
        except asyncio.TimeoutError:
            raise ArmingDenied("vehicle did not answer the arm command within 15 s") from None
        try:
            await asyncio.wait_for(mr.start_mission(), 15.0)
        except MissionRawError as exc:
            raise FlightError(f"vehicle refused to start the mission: {exc.result.name}") from None

        # follow the flight
        lands_itself = bool(items) and items[-1]["command"] == MAV_CMD_NAV_LAND
        wall_armed = time.monotonic()
        while True:
            await asyncio.sleep(0.05)
            now = time.monotonic()
            if now - rec.last_rx > to.link:
                raise LinkLost(f"telemetry stopped {to.link:.0f} s ago (vehicle time {rec.rel_t():.1f} s, mission item "
                               f"{rec.cur_seq}); the partial track ({len(rec.t)} samples) is kept", rec.track())
            if rec.disarmed_after_flight:
                break
            if rec.mission_done and not lands_itself and not rec.land_sent:
                try:
                    await asyncio.wait_for(action.land(), 10.0)
                    rec.land_sent = True
                    rec.events["land_command"] = rec.rel_t()
                except (ActionError, asyncio.TimeoutError) as exc:
                    raise FlightError(f"vehicle refused the land command after the mission: {exc}") from None
            if rec.rel_t() > to.flight or now - wall_armed > 3 * to.flight:
                raise FlightTimeout(f"flight not finished after {rec.rel_t():.0f} s vehicle time (limit {to.flight:.0f} s;"
                                    f" mission item {rec.cur_seq}, phase {rec.current_phase()})", rec.track())
        await asyncio.sleep(0.3)
        while not queue.empty():
            await asyncio.sleep(0.05)
        track = rec.track()
        air = track.airborne()
        if air.sum() > 2:
            dt = np.diff(track.t[air])
            track.meta["rate_hz"] = float(1.0 / np.median(dt)) if np.median(dt) > 0 else None
        return FlightResult(track, items, home, Path(tlog_path) if tlog_path else None, params_set,
                            list(rec.statustexts), dict(rec.reached), True, m_obj if isinstance(m_obj, Mission) else None,
                            wall_s=time.monotonic() - wall0, vehicle_s=float(track.t[-1]) if len(track) else 0.0,
                            meta={"proxy": dict(proxy.stats)})
    except (FlightTimeout, LinkLost) as exc:
        if getattr(exc, "track", None) is None and rec is not None:
            exc.track = rec.track()
        raise
    except MissionError:
        raise
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        try:
            mav.destroy()
        except Exception:
            pass
        proxy.close()


def fly_mission(mission, url: str, **kw) -> FlightResult:
    """Synchronous wrapper of ``fly_mission_async``."""
    return asyncio.run(fly_mission_async(mission, url, **kw))
