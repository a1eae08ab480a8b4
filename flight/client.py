"""Fly a mission on any MAVLink vehicle with MAVSDK (``mavsdk`` 4.x, the native binding), given
only a connection URL: PX4 SITL (``udpin://0.0.0.0:14540``) or the built-in vehicle (whatever
``launch_vehicle`` says); there is no code path specific to either.

The flight reads as PX4's own ``test/mavsdk_tests`` autopilot tester does, one short step each
(``FlightSession``): ``connect`` (through ``MavlinkProxy``, whose raw stream becomes the
``.tlog``), ``wait_until_healthy``, ``read_home`` (the mission is anchored at it),
``set_params`` (read back), ``wait_until_armable`` (PX4's own health report says it may arm:
never a sleep), ``upload_mission`` (downloaded back and compared field by field),
``wait_until_mission_accepted`` (mission mode while disarmed, retried while PX4 answers
TEMPORARILY_REJECTED, with PX4's own reason when it refuses), ``wait_until_armable`` again (now
in mission mode), ``arm`` (a TEMPORARILY_REJECTED arm waits for the health report again and
retries within ``Timeouts.arming``), ``start_mission``, ``follow`` (records the track; lands
after the last waypoint unless the mission lands itself; ends on disarm, a stop request, a
stall, a lost link or the time limit), and ``result``.

The start cannot race PX4: a report counts only if it was sent after the step that may have
changed it (a heartbeat newer than the parameter writes / the mode switch, see
``flight.recorder.ArmingReadiness``). PX4 SIH refused an arm 12 ms after it accepted mission
mode ("Arming denied: Resolve system health failures first": its checks for the new mode
failed for 108 ms while the navigator validated the upload, ``px4-flights/arming_denied_after_params``);
arming only once a heartbeat in mission mode says ``MAV_STATE_STANDBY`` waits those 108 ms out.

Every failure is a ``FlightError`` subclass saying what happened: ``NoVehicle``,
``UploadRejected`` (with MAV_MISSION_RESULT), ``MissionStartRefused``, ``ArmingDenied``,
``FlightTimeout``, ``FlightStalled``, ``LinkLost`` (the last three carry the partial track).
"""
from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np
from mavsdk import LogLevel, log_subscribe
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, System
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.events import EventsAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkDirectError, MavlinkMessage
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync, MissionRawError, MissionRawResult
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError, ParamResult
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.telemetry import Health
from pymavlink.dialects.v20 import common as mavlink

from flight.errors import (
    ArmingDenied,
    FlightError,
    FlightStalled,
    FlightTimeout,
    LandedEarly,
    LinkLost,
    MissionStartRefused,
    NoVehicle,
    UploadRejected,
)
from flight.geo import GeoPoint
from flight.identity import SIH_PARAM, VehicleIdentity
from flight.mavlink_proxy import MavlinkProxy
from flight.mission import Mission
from flight.mission_items import items_equal
from flight.recorder import LANDING, RAW_MESSAGES, StallWatch, TrackRecorder
from flight.recorder import enum_label as enum_name
from flight.track import Track

MAV = mavlink
T = TypeVar("T")

#: PX4's custom mode of AUTO / MISSION as HEARTBEAT carries it (main mode 4 << 16, sub mode 4 << 24)
PX4_MISSION_MODE = (4 << 16) | (4 << 24)
#: how often the health report is asked for while waiting (PX4 streams HEARTBEAT at 1 Hz)
READINESS_POLL_S = 0.2
#: a land command whose ACK never came is sent this many times in all
LAND_ATTEMPTS = 3
#: ...and for this long at least (wall s): a Stop on a loaded machine (a real-time PX4 beside the
#: built-in vehicle and a browser) saw three lost in 6 s while the vehicle flew on
LAND_COMMAND_BUDGET_S = 30.0
#: a mission upload that timed out with no refusal is sent this many times in all (flight.client.FlightSession.upload_mission)
UPLOAD_ATTEMPTS = 3
#: below this clock rate (vehicle time per wall time) a timeout's error says the vehicle ran slow
SLOW_CLOCK_RATE = 0.8
#: HIL_STATE_QUATERNION every 50 ms (20 Hz, the rate the position is asked for)
TRUTH_INTERVAL_US = 50_000
#: a local position counts as streamed while its last LOCAL_POSITION_NED is this recent (wall
#: seconds; PX4 streams it at 30 Hz to an onboard link, the built-in vehicle at 20 Hz)
LOCAL_POSITION_FRESH_S = 1.0
#: the commands MAVSDK's mission start sends (a mode switch, or MISSION_START)
MODE_COMMANDS = (MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_CMD_MISSION_START)


class StopEvent(Protocol):
    """What ``follow`` asks of a stop request: ``threading.Event`` and ``asyncio.Event`` fit."""

    def is_set(self) -> bool: ...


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
    arming: float = 30.0          # health report says armable / a TEMPORARILY_REJECTED arm retried
    land: float = 90.0            # a land command (abort, stall) to disarm


@dataclass
class FlightResult:
    track: Track
    items: list[dict[str, Any]]
    home: GeoPoint
    tlog: Path | None
    params_set: dict[str, float]
    statustexts: list[tuple[float, int, str]]
    reached: dict[int, float]
    mission: Mission | None = None
    wall_s: float = 0.0
    vehicle_s: float = 0.0
    aborted: bool = False
    meta: dict[str, Any] = field(default_factory=dict)


_LOGS_QUIET = threading.Lock()
_logs_quieted = False


def _quiet_mavsdk_logs() -> None:
    """MAVSDK prints every log line to stdout; keep warnings and errors only. Once per process:
    each ``log_subscribe`` frees the previous callback's C trampoline, and a MAVSDK instance
    logging from another thread meanwhile (``mavsdk_create`` logs its version) jumps into freed
    memory. Two flights starting at once in two threads (the service's flights, the px4 group's
    two PX4s) died of that with SIGSEGV (CI-style run, 2026-12-21; tests/test_flight_mavsdk_threads.py)."""
    global _logs_quieted
    with _LOGS_QUIET:
        if _logs_quieted:
            return
        try:
            log_subscribe(lambda level, msg, _file, _line: level < LogLevel.WARN or "Bad file descriptor" in msg)
        except Exception:
            return
        _logs_quieted = True


def new_mavsdk() -> Mavsdk:
    """A MAVSDK instance for one flight (a ground station), its logs quieted once per process:
    safe to call from several threads at once."""
    _quiet_mavsdk_logs()
    return Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))


def _vehicle_says(texts: list[str]) -> str:
    """The vehicle's last three distinct warnings as a message's tail ("" when it said none)."""
    return f"; vehicle says: {'; '.join(dict.fromkeys(texts[-3:]))}" if texts else ""


async def _answer(coro: Awaitable[T], seconds: float, what: str) -> T:
    try:
        return await asyncio.wait_for(coro, seconds)
    except TimeoutError:
        raise FlightTimeout(f"{what}: no answer from the vehicle within {seconds:.0f} s") from None


class ParamTimeout(Exception):
    """MAVSDK saw no echo of a PARAM_SET (internal: ``_set_param`` sends it again)."""


class FlightSession:
    """One flight on one vehicle, as a sequence of named steps (see module doc)."""
    def __init__(self, url: str, timeouts: Timeouts, tlog_path: str | Path | None, record_uplink: bool,
                 progress: Callable[[dict[str, Any]], None] | None, require_gps: bool = True):
        self.url = url
        self.require_gps = require_gps
        self.to = timeouts
        self.tlog_path = Path(tlog_path) if tlog_path else None
        self.progress = progress or (lambda _ev: None)
        self.proxy = MavlinkProxy(url, tlog_path, record_uplink=record_uplink)
        self.queue: asyncio.Queue[tuple[str, dict[str, Any]]] = asyncio.Queue()
        self.tasks: list[asyncio.Task[None]] = []
        self.rec = TrackRecorder([])
        self.wall0 = time.monotonic()
        self.mav: Mavsdk | None = None
        self.system: System | None = None
        self.params_set: dict[str, float] = {}
        self.aborted = False

    # ---- steps --------------------------------------------------------------------------------
    async def connect(self) -> None:
        self.proxy.start()
        self.mav = mav = new_mavsdk()
        await mav.add_any_connection(self.proxy.mavsdk_url)
        self.system = await mav.first_autopilot(timeout_s=self.to.connect)
        if self.system is None:
            link = f"; {self.proxy.link_error}" if self.proxy.link_error else ""
            raise NoVehicle(f"no MAVLink vehicle answered on {self.url} within {self.to.connect:.0f} s "
                            f"({self.proxy.stats['from_vehicle']} reads from the vehicle{link}); is the vehicle "
                            "running and sending there?")

        self.system_id = int(await self.system.get_system_id())
        # one plugin instance each for the whole flight (a new telemetry plugin has no home cached yet)
        self.tel, self.action = TelemetryAsync(self.system), ActionAsync(self.system)
        self.mission_raw, self.param = MissionRawAsync(self.system), ParamAsync(self.system)
        self.direct, self.events_plugin = MavlinkDirectAsync(self.system), EventsAsync(self.system)
        self.tasks.append(asyncio.create_task(self._pump()))
        self.tasks.append(asyncio.create_task(self._drain()))
        self.tasks.append(asyncio.create_task(self._events()))

    async def _pump(self) -> None:
        # one subscription to every message keeps the vehicle's order (a MISSION_ITEM_REACHED is
        # timed by the LOCAL_POSITION_NED before it, which separate subscriptions would lose)

        wanted = set(RAW_MESSAGES)
        async for m in self.direct.subscribe_message(""):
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

        try:
            async for ev in self.events_plugin.subscribe_events():
                sev = min(int(getattr(ev.log_level, "value", ev.log_level)), MAV.MAV_SEVERITY_DEBUG)
                self.rec.statustexts.append((self.rec.rel_t(), sev, f"{ev.message} [event {ev.event_name}]"))
        except Exception:
            return  # a vehicle without the events protocol

    async def wait_until_healthy(self) -> None:
        """Home, a streamed local position and (unless ``require_gps`` is off) the global position.

        MAVSDK's ``is_global_position_ok`` is the GPS sensor's health bit of SYS_STATUS, never set
        on a GPS-denied vehicle; there the home position, which PX4 sets only from a valid global
        position (external vision around the origin the product set), stands for it. MAVSDK's
        ``is_local_position_ok`` is not used: each LOCAL_POSITION_NED sets it and each SYS_STATUS
        without a GPS, flow or vision bit clears it (PX4 sets no vision bit), and its health event
        comes with HEARTBEAT. On a GPS-denied PX4 it reads False whenever a SYS_STATUS was the last
        of the two before a heartbeat, a phase of PX4's stream loop that can hold for minutes on
        one machine's timing (CI: 30 s of it). A LOCAL_POSITION_NED within ``LOCAL_POSITION_FRESH_S``
        is what the flag means without the race."""
        tel = self.tel
        need_gps = self.require_gps
        last: list[Health] = []

        def ready(h: Health) -> bool:
            return bool((h.is_global_position_ok or not need_gps) and h.is_home_position_ok
                        and self._local_position_streamed())

        async def healthy() -> Health | None:
            async for h in tel.subscribe_health():
                last[:] = [h]
                if ready(h):
                    return h
            return None
        try:
            await asyncio.wait_for(healthy(), self.to.health)
        except TimeoutError:
            h = last[0] if last else await tel.health()
            age = self.rec.local_position_age()
            lpos = "none received" if age is None else f"last {age:.1f} s ago"
            gps = f"global position ok {h.is_global_position_ok}, " if need_gps else ""
            raise FlightTimeout(f"vehicle at {self.url} not ready within {self.to.health:.0f} s: {gps}home "
                                f"{h.is_home_position_ok}, local position {lpos}") from None
        for setter in (tel.set_rate_position_velocity_ned, tel.set_rate_position):
            try:
                await asyncio.wait_for(setter(20.0), 5.0)
            except Exception:
                pass  # a vehicle that streams at its own rate is fine
        # a simulator's ground truth (flight.truth): PX4 SITL and the built-in vehicle send it when
        # asked; a real vehicle refuses, and the track then has no truth
        await self._send_command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
                                 TRUTH_INTERVAL_US)

    def _local_position_streamed(self) -> bool:
        age = self.rec.local_position_age()
        return age is not None and age <= LOCAL_POSITION_FRESH_S

    async def read_home(self) -> GeoPoint:
        hp = await _answer(self.tel.home(), self.to.health, "home position")
        home = GeoPoint(float(hp.latitude_deg), float(hp.longitude_deg), float(hp.absolute_altitude_m))
        self.rec.home = home
        self.rec.home_local = (hp.local_north_m, hp.local_east_m, hp.local_down_m)
        return home

    async def identify(self) -> VehicleIdentity:
        """Which vehicle this is, from its parameters (``flight.identity``): PX4 SIH or not."""
        ident = VehicleIdentity(await self._param_int_or_none("SYS_AUTOSTART"),
                                await self._param_int_or_none(SIH_PARAM))
        self.rec.events["vehicle_identity"] = ident.describe()
        return ident

    async def _param_int_or_none(self, name: str) -> int | None:
        """An INT32 parameter, or None when the vehicle has no such parameter or does not answer."""
        try:
            return int(await asyncio.wait_for(self.param.get_param_int(name), min(self.to.param, 5.0)))
        except (TimeoutError, ParamError):
            return None

    def use_items(self, items: list[dict[str, Any]]) -> None:
        old = self.rec
        self.rec = TrackRecorder(items)
        self.rec.home, self.rec.home_local, self.rec.statustexts = old.home, old.home_local, old.statustexts
        self.rec.events, self.rec.readiness = old.events, old.readiness

    async def set_params(self, params: dict[str, float]) -> None:
        for name, value in params.items():
            self.params_set[name] = await self._set_param(name, value)

    async def _set_param(self, name: str, value: float) -> float:
        """Set and read back one parameter. A set MAVSDK gave up on for want of the vehicle's
        echo (TIMEOUT: on a loaded machine the echo can come after MAVSDK's own retries) is sent
        again, as the parameter protocol says a ground station does, until ``Timeouts.param``
        (the same value again changes nothing)."""
        deadline = time.monotonic() + self.to.param
        while True:
            try:
                return await self._set_param_once(name, value)
            except ParamTimeout:
                if time.monotonic() > deadline:
                    raise FlightError(f"vehicle did not accept parameter {name}={value}: TIMEOUT (no echo within "
                                      f"{self.to.param:.0f} s){self._clock_note()}") from None

    def _clock_note(self) -> str:
        """Why a vehicle may be silent: its clock running far below real time (a simulator
        starved of CPU). Empty when it ran at real-time pace or was not measured."""
        rate = self.rec.clock_rate()
        if rate is None or rate >= SLOW_CLOCK_RATE:
            return ""
        return (f"; the vehicle's clock ran at {rate:.2f}x real time over the last 10 s: a simulator starved of CPU "
                "(more real-time simulators than the machine's cores can run?)")

    async def _set_param_once(self, name: str, value: float) -> float:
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
                if exc.result == ParamResult.TIMEOUT:
                    raise ParamTimeout(name) from None
                raise FlightError(f"vehicle did not accept parameter {name}={value}: {exc.result.name}") from None
            except TimeoutError:
                raise FlightTimeout(f"parameter {name}: no answer within {self.to.param:.0f} s") from None
        raise FlightError(f"vehicle did not accept parameter {name}={value}")

    async def upload_mission(self, items: list[dict[str, Any]]) -> None:
        """Upload with the mission protocol, then download it back and compare field by field.
        A transfer that timed out with no refusal from the vehicle (MAVSDK's per-item timeout on a
        starved machine: the built-in vehicle at speed-up 40 beside two PX4s, load average 10) is
        sent again, up to ``UPLOAD_ATTEMPTS`` times: an upload replaces the vehicle's mission, so a
        repeat is safe; a refusal (a MISSION_ACK with an error) ends at once."""
        mr = self.mission_raw
        acks_before, texts_before = len(self.rec.mission_acks), len(self.rec.statustexts)
        mitems = [MissionItem(it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
                              it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"],
                              it.get("mission_type", 0)) for it in items]
        budget = max(30.0, 0.5 * len(items))
        for attempt in range(1, UPLOAD_ATTEMPTS + 1):
            try:
                await asyncio.wait_for(mr.upload_mission(mitems), budget)
                break
            except MissionRawError as exc:
                await asyncio.sleep(0.3)
                codes = [c for c in self.rec.mission_acks[acks_before:] if c != MAV.MAV_MISSION_ACCEPTED]
                if not codes and exc.result == MissionRawResult.TIMEOUT and attempt < UPLOAD_ATTEMPTS:
                    self.rec.events["upload_attempts"] = attempt + 1
                    continue
                self._upload_refused(exc, codes, texts_before)
            except TimeoutError:
                raise FlightTimeout("mission upload did not finish in time") from None
        await self._verify_upload(items, budget)

    def _upload_refused(self, exc: MissionRawError, codes: list[int], texts_before: int) -> None:
        code = codes[-1] if codes else None
        texts = self.rec.warnings_since(texts_before)
        raise UploadRejected(f"vehicle rejected the mission upload: "
                                 f"{enum_name('MAV_MISSION_RESULT', code) if code is not None else 'no MISSION_ACK seen'}"
                                 f"{f' ({code})' if code is not None else ''}, MAVSDK result {exc.result.name}"
                                 + (f"; vehicle says: {texts[-1]}" if texts else ""),
                             code if code is not None else exc.result) from None

    async def _verify_upload(self, items: list[dict[str, Any]], budget: float) -> None:
        mr = self.mission_raw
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
        """Mission mode, retried every 0.25 s for ``budget_s`` while the vehicle answers
        TEMPORARILY_REJECTED (or not at all); any other refusal ends at once with the vehicle's
        words. Returns the attempts it took."""
        mr = self.mission_raw
        texts_before = len(self.rec.statustexts)
        deadline = time.monotonic() + budget_s
        attempts, last = 0, None
        while True:
            attempts += 1
            acks_before = len(self.rec.command_acks)
            try:
                await asyncio.wait_for(mr.start_mission(), 10.0)
                return attempts
            except MissionRawError as exc:
                last = exc.result.name
            except TimeoutError:
                last = "no answer within 10 s"
            await asyncio.sleep(0.05)          # the COMMAND_ACK may still be in the queue
            result = self._last_ack(acks_before, MODE_COMMANDS)
            if result is not None:
                last = enum_name("MAV_RESULT", result)
            transient = result in (None, MAV.MAV_RESULT_TEMPORARILY_REJECTED)
            if not transient or time.monotonic() > deadline:
                texts = self.rec.warnings_since(texts_before)
                raise MissionStartRefused(
                    "vehicle refused to start the mission"
                    + (f" for {budget_s:.0f} s ({attempts} attempts, last answer {last})" if transient
                       else f": {last}")
                    + (_vehicle_says(texts) or "; the vehicle gave no reason"), last)
            await asyncio.sleep(0.2)

    def _down(self) -> bool:
        """The vehicle has landed and disarmed since it armed: a land command whose ACK was lost
        did its work, and a repeat is then DENIED (the built-in vehicle and PX4 refuse to land a
        disarmed vehicle; the page's Stop test saw 'COMMAND_DENIED; 2 sent')."""
        return self.rec.ever_armed and not self.rec.armed

    def _last_ack(self, acks_before: int, commands: tuple[int, ...]) -> int | None:
        """The MAV_RESULT of the last COMMAND_ACK for one of ``commands`` since ``acks_before``."""
        codes = [r for c, r in self.rec.command_acks[acks_before:] if c in commands]
        return codes[-1] if codes else None

    async def wait_until_armable(self, after: str, custom_mode: int | None = None,
                                 deadline: float | None = None) -> float:
        """Wait until the vehicle's own health report, sent after this call began, says it may
        arm (``ArmingReadiness.ready_since``; in ``custom_mode`` on a PX4), asking for a
        heartbeat every ``READINESS_POLL_S`` rather than waiting for PX4's 1 Hz one. Returns
        the seconds waited; ``ArmingDenied`` with the vehicle's reasons when ``deadline`` (default
        ``Timeouts.arming`` from now) passes first."""
        r = self.rec.readiness
        n, t0, texts_before = r.heartbeats, time.monotonic(), len(self.rec.statustexts)
        deadline = deadline if deadline is not None else t0 + self.to.arming
        while not r.ready_since(n, custom_mode):
            if time.monotonic() > deadline:
                reasons = await self._arming_reasons(texts_before)
                raise ArmingDenied(f"vehicle not ready to arm {after} after {time.monotonic() - t0:.0f} s: its health "
                                   f"report says {r.describe()}" + (f"; vehicle says: {reasons}" if reasons else ""),
                                   "NOT_READY")
            await self._send_command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_HEARTBEAT)
            await asyncio.sleep(READINESS_POLL_S)
        waited = time.monotonic() - t0
        self.rec.events[f"armable_{after.replace(' ', '_')}_s"] = round(waited, 3)
        return waited

    async def _send_command(self, command: int, *params: float) -> None:
        """A COMMAND_LONG to the autopilot without waiting for its answer (the recorder sees the
        COMMAND_ACK); a vehicle that does not know the command just refuses it."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        fields = {"target_system": self.system_id, "target_component": 1, "command": int(command), "confirmation": 0,
                  **{f"param{i + 1}": v for i, v in enumerate(p)}}
        msg = MavlinkMessage("COMMAND_LONG", 0, 0, self.system_id, 1, json.dumps(fields))
        try:
            await asyncio.wait_for(self.direct.send_message(msg), 2.0)
        except (TimeoutError, MavlinkDirectError):
            pass

    async def _arming_reasons(self, texts_before: int) -> str:
        """The vehicle's own words on why it cannot arm: PX4 reports every failing check as an
        event when asked to run its pre-arm checks (MAV_CMD_RUN_PREARM_CHECKS), and its arming
        check report lists the problems for the intended mode."""
        await self._send_command(MAV.MAV_CMD_RUN_PREARM_CHECKS)
        await asyncio.sleep(0.5)
        words = list(self.rec.warnings_since(texts_before))
        try:
            report = await asyncio.wait_for(self.events_plugin.get_health_and_arming_checks_report(), 1.0)
            words += [p.message for p in report.current_mode_intention.problems if p.message]
        except Exception:
            pass    # a vehicle without PX4's events protocol
        return "; ".join(list(dict.fromkeys(words))[-4:])

    async def arm(self) -> int:
        """Arm; a TEMPORARILY_REJECTED arm (PX4: a check failing for now, e.g. "Resolve system
        health failures first" while it validates the mission for the new mode) waits until the
        health report says armable again and retries, within ``Timeouts.arming``. Any other
        refusal, or a report that stays unready, ends with the vehicle's own words. Returns the
        attempts it took."""
        deadline = time.monotonic() + self.to.arming
        attempts = 0
        while True:
            attempts += 1
            acks_before, texts_before = len(self.rec.command_acks), len(self.rec.statustexts)
            try:
                await asyncio.wait_for(self.action.arm(), 15.0)
                self.rec.events["arm_attempts"] = attempts
                return attempts
            except ActionError as exc:
                await asyncio.sleep(0.3)
                code = self._last_ack(acks_before, (MAV.MAV_CMD_COMPONENT_ARM_DISARM,))
                texts = self.rec.warnings_since(texts_before)
                if code == MAV.MAV_RESULT_TEMPORARILY_REJECTED and time.monotonic() < deadline:
                    self.progress({"event": "arming_retry", "attempt": attempts,
                                   "why": texts[-1] if texts else "TEMPORARILY_REJECTED"})
                    # in whatever mode the vehicle is now: MAVSDK's arm switches a PX4 it sees in mission
                    # mode to Hold first, and start_mission puts it back after arming
                    await self.wait_until_armable("after refused arm", None, deadline)
                    continue
                raise ArmingDenied(f"vehicle refused to arm: {exc.result.name}"
                                   + (f" (COMMAND_ACK {enum_name('MAV_RESULT', code)})" if code is not None else "")
                                   + (f" after {attempts} attempts" if attempts > 1 else "")
                                   + _vehicle_says(texts), exc.result) from None
            except TimeoutError:
                raise ArmingDenied("vehicle did not answer the arm command within 15 s") from None

    async def land(self, why: str) -> None:
        """Command a landing where the vehicle is (not RTL: in a corridor the straight line home
        crosses walls and floors)."""

        deadline = time.monotonic() + LAND_COMMAND_BUDGET_S
        attempt = 0
        while True:
            attempt += 1
            acks_before = len(self.rec.command_acks)
            try:
                await asyncio.wait_for(self.action.land(), 10.0)
                break
            except (TimeoutError, ActionError) as exc:
                # MAVSDK can miss the ACK on a loaded machine while the vehicle is already landing:
                # the relay's own record of the ACK, or the vehicle saying it is landing, counts; a
                # lost command is sent again (landing twice changes nothing) for LAND_COMMAND_BUDGET_S
                # and at least LAND_ATTEMPTS times; a refusal fails at once
                await asyncio.sleep(0.3)
                code = self._last_ack(acks_before, (MAV.MAV_CMD_NAV_LAND,))
                if code == MAV.MAV_RESULT_ACCEPTED or self.rec.landed_state == LANDING or self._down():
                    break
                lost = code is None and (isinstance(exc, asyncio.TimeoutError) or "TIMEOUT" in str(exc))
                if not lost or (attempt >= LAND_ATTEMPTS and time.monotonic() > deadline):
                    raise FlightError(f"vehicle refused the land command ({why}): {exc}; {attempt} sent in "
                                      f"{LAND_COMMAND_BUDGET_S:.0f} s{self._clock_note()}") from None
        self.rec.land_sent = True
        self.rec.events.setdefault("land_command", self.rec.rel_t())
        self.rec.events.setdefault("land_reason", why)

    async def follow(self, items: list[dict[str, Any]], home: GeoPoint, *, stop_event: StopEvent | None = None,
                     stall_s: float | None = None) -> None:
        """Record until the vehicle disarms after the flight. Lands after the last waypoint
        (unless the mission lands itself), on a stop request (``stop_event.is_set()``) and on a
        stall; raises on a stall, a lost link and the time limit (with the partial track)."""
        rec = self.rec
        lands_itself = bool(items) and items[-1]["command"] == MAV.MAV_CMD_NAV_LAND
        watch = StallWatch(items, home, stall_s) if stall_s else None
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
        if not rec.mission_done and "land_reason" not in rec.events and not lands_itself:  # land_reason: self.land
            # PX4 SIH once lost its simulated baro and compass right after take-off, failsafe-landed
            # and disarmed: the loop above ended as after a finished mission (2026-12-21, px4 group)
            texts = self.rec.warnings_since(0)
            raise LandedEarly(f"the vehicle landed and disarmed by itself at mission item {rec.cur_seq} of "
                              f"{len(items)}, before the mission's end"
                              + _vehicle_says(texts), rec.track())

    def result(self, items: list[dict[str, Any]], home: GeoPoint, mission: Mission | None) -> FlightResult:
        track = self.rec.track()
        air = track.airborne()
        if air.sum() > 2:
            dt = np.diff(track.t[air])
            track.meta["rate_hz"] = float(1.0 / np.median(dt)) if np.median(dt) > 0 else None
        return FlightResult(track, items, home, self.tlog_path, dict(self.params_set), list(self.rec.statustexts),
                            dict(self.rec.reached), mission, wall_s=time.monotonic() - self.wall0,
                            vehicle_s=float(track.t[-1]) if len(track) else 0.0, aborted=self.aborted,
                            meta={"proxy": dict(self.proxy.stats), "events": dict(self.rec.events),
                                  "clock_rate_min_10s": self.rec.slowest_clock()})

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


async def fly_mission_async(mission: Mission | list[dict[str, Any]] | Callable[[GeoPoint, VehicleIdentity], Mission],
                            url: str, *,
                            params: dict[str, float] | None = None, tlog_path: str | Path | None = None,
                            timeouts: Timeouts | None = None, progress: Callable[[dict[str, Any]], None] | None = None,
                            record_uplink: bool = False, stop_event: StopEvent | None = None, stall_s: float | None = None,
                            require_gps: bool = True) -> FlightResult:
    """Fly ``mission`` (or ``mission(home, identity)``: built once the vehicle's home and kind are
    known) on the vehicle at ``url`` (see module docstring).
    ``stop_event`` (anything with ``is_set()``, e.g. a ``threading.Event``) lands the vehicle and
    ends the flight with its partial track (``FlightResult.aborted``); ``stall_s`` enables the
    stall check; ``require_gps`` False for a GPS-denied vehicle (see ``wait_until_healthy``)."""
    session = FlightSession(url, timeouts or Timeouts(), tlog_path, record_uplink, progress, require_gps)
    try:
        await session.connect()
        await session.wait_until_healthy()
        home = await session.read_home()
        identity = await session.identify()
        m_obj = mission(home, identity) if callable(mission) else mission
        items = m_obj.items if isinstance(m_obj, Mission) else list(m_obj)
        session.use_items(items)
        await session.set_params(_with_takeoff_altitude(params or {}, m_obj))
        await session.wait_until_armable("after params")
        await session.upload_mission(items)
        session.progress({"event": "uploaded", "items": len(items)})
        await session.wait_until_mission_accepted()
        await session.wait_until_armable("in mission mode", PX4_MISSION_MODE)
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


def _with_takeoff_altitude(params: dict[str, float], mission: Mission | list[dict[str, Any]]) -> dict[str, float]:
    """PX4 raises a takeoff below ``MIS_TAKEOFF_ALT`` (2.5 m) to it whenever it plans the takeoff
    itself (takeoff mode, a climb inserted before the first item): under a 3.5 m ceiling that
    is a collision. So the mission's own takeoff altitude is set as ``MIS_TAKEOFF_ALT`` too."""
    out = dict(params)
    if isinstance(mission, Mission) and "MIS_TAKEOFF_ALT" not in out:
        out["MIS_TAKEOFF_ALT"] = round(float(mission.takeoff_alt), 3)
    return out


def fly_mission(mission: Mission | list[dict[str, Any]] | Callable[[GeoPoint, VehicleIdentity], Mission], url: str,
                **kw: Any) -> FlightResult:
    """Synchronous wrapper of ``fly_mission_async``."""
    return asyncio.run(fly_mission_async(mission, url, **kw))
