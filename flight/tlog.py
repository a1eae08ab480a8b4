"""Read a MAVLink telemetry log (``.tlog``: ours, PX4's, QGroundControl's) into a ``Track``.

Times are the vehicle's ``time_boot_ms`` (never the host receive stamps, which run at a different
rate and are batched by UDP); messages without a boot time (HEARTBEAT, STATUSTEXT,
MISSION_CURRENT, MISSION_ITEM_REACHED, ...) get the boot time of the latest timed message before
them in the stream. Only the vehicle's messages (system 1, component 1 by default) are used;
messages of dialects pymavlink does not know (PX4 main's ``development``) decode as
``UNKNOWN_<id>`` and are skipped.

The simulator's ground truth (HIL_STATE_QUATERNION, ``flight.truth``) becomes the track's
``truth``, and GLOBAL_POSITION_INT beside a local track its ``global_pos``.

Positions: LOCAL_POSITION_NED relative to the home position valid during the flight
(HOME_POSITION x/y/z, the latest one set between arming and the end of the mission), converted
to ENU; when GLOBAL_POSITION_INT is more than twice as dense (or the only one), it is used
instead, projected around home (heights: its relative altitude).

A log being written (a flight watched live): ``TlogFollower`` reads only the bytes appended
since its last call, into the same streams, and gives what ``read_tlog`` would of the file then.
"""
from __future__ import annotations

import gzip
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flight.errors import TlogError
from flight.geo import GeoPoint, MapProjection, ned_to_enu
from flight.mission_items import MAV_CMD_NAV_LAND, MAV_CMD_NAV_WAYPOINT, normalize_items
from flight.sim.vocabulary import MODE_AUTO, SUB_LAND, SUB_RTL
from flight.tlog_frames import Decoder, FrameWalk, type_name
from flight.track import Track
from flight.truth import MSG_NAME as TRUTH_MSG
from flight.truth import global_track, truth_sample, truth_track

# PX4 custom_mode: main mode in bits 16..23, sub mode in bits 24..31 (PX4's px4_custom_mode.h,
# kept with the built-in vehicle's vocabulary: pymavlink has no PX4 mode enum)
PX4_MAIN_AUTO = MODE_AUTO
PX4_SUB_AUTO_LAND, PX4_SUB_AUTO_RTL = SUB_LAND, SUB_RTL

#: heartbeat types of peers that are not the vehicle (GCS, onboard controller, gimbal, ADSB)
NOT_A_VEHICLE = (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_GIMBAL,
                 mavlink.MAV_TYPE_ADSB)

# the fields read straight from the payload of the messages logged by the thousand (wire order)
LPN_FIELDS = ("x", "y", "z", "vx", "vy", "vz")
GPI_FIELDS = ("lat", "lon", "relative_alt", "vx", "vy", "vz")
TRUTH_FIELDS = ("lat", "lon", "alt")
HEARTBEAT_KIND = ("type", "autopilot")
#: the vehicle's other messages the reader uses, decoded whole (``_collect_event``)
EVENT_TYPES = frozenset(("HEARTBEAT", "STATUSTEXT", "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "MISSION_CURRENT",
                         "MISSION_ITEM_REACHED", "EXTENDED_SYS_STATE", "COMMAND_ACK"))


@dataclass
class TlogFlight:
    """What a tlog tells about one flight."""

    track: Track
    items: list[dict[str, Any]] | None  # the uploaded mission, when the tlog holds the MISSION_ITEM_INT exchange
    home_before_arming: GeoPoint | None
    events: dict[str, float]  # name -> s since arming
    statustext: list[tuple[float, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    arm_boot_ms: float = 0.0
    raw: TlogStreams | None = field(default=None, repr=False)

    def with_mission(self, items: list[dict[str, Any]]) -> TlogFlight:
        """The same log re-read knowing the mission flown (phases depend on which seq is the
        last waypoint), without parsing the file again."""
        assert self.raw is not None
        return _build(self.raw, items)


def _geo_from_msg(msg: mavlink.MAVLink_message) -> GeoPoint:
    return GeoPoint(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3)


def vehicle_id(path: str | Path) -> tuple[int, int]:
    """(system, component) of the first autopilot heartbeat in a tlog: PX4 SITL instance i is
    system i + 1, so the id cannot be assumed. (1, 1) when no autopilot heartbeat is found."""
    try:
        return _vehicle_id(_read_bytes(Path(path)))
    except TlogError:
        return 1, 1


def _vehicle_id(data: bytes) -> tuple[int, int]:
    return _autopilot(data) or (1, 1)


def _autopilot(data: bytes, *, final_only: bool = False) -> tuple[int, int] | None:
    """(system, component) of the first autopilot heartbeat, None when there is none
    (``final_only``: none among the frames more bytes cannot change, ``FrameWalk.settled``)."""
    decoder = Decoder(data)
    walk = FrameWalk(data)
    for f in walk:
        if final_only and walk.cut_short:
            return None
        if f.msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            typ, autopilot = decoder.fields(f, HEARTBEAT_KIND)
            if autopilot != mavlink.MAV_AUTOPILOT_INVALID and typ not in NOT_A_VEHICLE:
                return f.system, f.component
    return None


@dataclass
class TlogStreams:
    """The vehicle's messages of one tlog, as time-stamped lists (boot time, ms): what the
    reader scans once and every later step (and ``with_mission``) works from."""

    path: Path
    system: int
    component: int
    lpn: list[tuple[float, ...]] = field(default_factory=list)  # (boot_ms, x, y, z, vx, vy, vz) LOCAL_POSITION_NED
    gpi: list[tuple[float, ...]] = field(default_factory=list)  # (boot_ms, lat, lon, rel_alt, vx, vy, vz) GLOBAL_POSITION_INT
    heartbeats: list[tuple[float, bool, int]] = field(default_factory=list)  # (boot_ms, armed, custom_mode)
    texts: list[tuple[float, str]] = field(default_factory=list)  # (boot_ms, STATUSTEXT)
    homes: list[tuple[float, mavlink.MAVLink_message]] = field(default_factory=list)  # (boot_ms set, HOME_POSITION message)
    origin: GeoPoint | None = None  # GPS_GLOBAL_ORIGIN
    current: list[tuple[float, int, int]] = field(default_factory=list)  # (boot_ms, seq, total) MISSION_CURRENT
    reached: dict[int, float] = field(default_factory=dict)  # seq -> first boot_ms MISSION_ITEM_REACHED
    landed: list[tuple[float, int]] = field(default_factory=list)  # (boot_ms, landed_state) EXTENDED_SYS_STATE
    acks: list[tuple[float, int, int]] = field(default_factory=list)  # (boot_ms, command, result) COMMAND_ACK
    counts: dict[str, int] = field(default_factory=dict)  # message type -> count (every source)
    mission_sets: list[dict[str, Any]] = field(default_factory=list)  # {"count", "items", "from_vehicle"}
    truth: list[tuple[float, float, float, float]] = field(default_factory=list)  # (boot_ms, lat, lon, alt m) HIL_STATE_QUATERNION (flight.truth)
    # the scan's running state, kept here so that a log read in pieces (TlogFollower) reads as one
    boot_ms: float | None = None  # latest vehicle boot time seen
    bad_records: int = 0


def read_tlog(path: str | Path, *, system: int | None = None, component: int | None = None,
              items: list[dict[str, Any]] | None = None) -> TlogFlight:
    """Parse ``path``. ``items``: the mission flown, when known from elsewhere (the plan); the
    tlog's own MISSION_ITEM_INT exchange wins. The mission tells which MISSION_ITEM_REACHED ends
    the takeoff (the first one below the first NAV_WAYPOINT; PX4 reports the takeoff as seq 1)
    and the mission phase (the last NAV_WAYPOINT); without one, the first reached message and
    MISSION_CURRENT's ``total`` - 1 are used."""
    p = Path(path)
    data = _read_bytes(p)
    if system is None or component is None:
        auto = _vehicle_id(data)
        system, component = system or auto[0], component or auto[1]
    streams = TlogStreams(p, system, component)
    _scan(data, streams)
    return _build(streams, items)


class TlogFollower:
    """A tlog being written, read as it grows: each ``flight()`` reads only the bytes appended
    since the last call (a flight watched live asks every few seconds; re-reading a 20-minute
    log each time costs seconds of CPU) and gives what ``read_tlog`` gives of the file then.

    The vehicle is decided as ``read_tlog`` decides it (the first autopilot heartbeat); until
    one is in the log, every call reads the whole file (it is short then). A record cut short
    by the end of the file, and whatever follows damage too near the end to be final, are read
    again next time (``FrameWalk.settled``). A file that shrank or was replaced is read from the
    start. A gzipped log is not being written: read whole. Not thread-safe: one caller at a time.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._streams: TlogStreams | None = None
        self._offset = 0  # bytes of the file read into the streams for good
        self._file: tuple[int, int] | None = None  # (device, inode) the streams were read from

    def flight(self, items: list[dict[str, Any]] | None = None) -> TlogFlight:
        """The flight as the log tells it now (``read_tlog``'s answer for the file as it is).
        Its ``counts`` are a copy and it has no ``raw`` streams: the follower's go on growing."""
        if self.path.suffix == ".gz":
            return read_tlog(self.path, items=items)
        fl = _build(self._update(), items)
        fl.counts, fl.raw = dict(fl.counts), None
        return fl

    def _update(self) -> TlogStreams:
        """The streams with the bytes appended since the last call read into them; when the
        rest of the file holds frames more bytes could change, streams of the whole file
        read once instead (the kept ones stay at the last final byte)."""
        p = self.path
        try:
            st = p.stat()
        except OSError:
            st = None
        if st is None or not p.is_file():
            raise TlogError(f"{p}: no such tlog file")
        if st.st_size < 16:
            raise TlogError(f"{p}: file is empty or too short to be a tlog")
        if (st.st_dev, st.st_ino) != self._file or st.st_size < self._offset:
            self._streams, self._offset, self._file = None, 0, (st.st_dev, st.st_ino)
        data = _read_from(p, self._offset)
        if self._streams is None:
            vehicle = _autopilot(data, final_only=True)
            if vehicle is None:  # not decided yet: read as read_tlog reads, keep nothing
                return _scanned(p, data, _vehicle_id(data))
            self._streams = TlogStreams(p, *vehicle)
        s = self._streams
        settled, whole = _scan(data, s, final_only=True)
        self._offset += settled
        if not whole:  # frames after a cut-short one (damage near the end): read as read_tlog reads
            return _scanned(p, _read_from(p, 0), (s.system, s.component))
        return s


def _read_from(p: Path, offset: int) -> bytes:
    try:
        with p.open("rb") as f:
            f.seek(offset, os.SEEK_SET)
            return f.read()
    except OSError as exc:
        raise TlogError(f"{p}: not readable: {exc}") from exc


def _scanned(p: Path, data: bytes, vehicle: tuple[int, int]) -> TlogStreams:
    s = TlogStreams(p, *vehicle)
    _scan(data, s)
    return s


def _read_bytes(p: Path) -> bytes:
    """The log's bytes; a gzipped tlog (how the recorded flights are kept) unpacked in memory."""
    if not p.is_file():
        raise TlogError(f"{p}: no such tlog file")
    if p.stat().st_size < 16:
        raise TlogError(f"{p}: file is empty or too short to be a tlog")
    try:
        if p.suffix == ".gz":
            with gzip.open(p, "rb") as f:
                return f.read()
        return p.read_bytes()
    except (OSError, EOFError) as exc:
        kind = "a readable gzip file" if p.suffix == ".gz" else "readable"
        raise TlogError(f"{p}: not {kind}: {exc}") from exc


def _scan(data: bytes, s: TlogStreams, *, final_only: bool = False) -> tuple[int, bool]:
    """One pass over the frames: the mission transfers of every peer, the vehicle's own messages
    into ``s``. Untimed messages get the latest boot time seen before them. Only the messages
    the report reads are decoded (``flight.tlog_frames``). ``final_only``: stop before the first
    frame that more bytes could change (``FrameWalk.settled``), for a log being written.
    Returns (how many bytes were read for good, whether every frame of ``data`` was scanned)."""
    decoder = Decoder(data)
    walk = FrameWalk(data)
    vehicle = (s.system, s.component)
    bad, whole = 0, True
    for f in walk:
        if final_only and walk.cut_short:
            whole = False
            break
        bad = walk.bad_records
        typ = type_name(f.msgid)
        s.counts[typ] = s.counts.get(typ, 0) + 1
        if typ.startswith("UNKNOWN"):
            continue
        if typ in ("MISSION_COUNT", "MISSION_ITEM_INT"):
            _collect_mission(s.mission_sets, typ, decoder.message(f), (f.system, f.component) == vehicle)
            continue
        if (f.system, f.component) != vehicle:
            continue
        tb = decoder.boot_ms(f)
        if tb is not None:
            s.boot_ms = float(tb)
        boot_ms = s.boot_ms
        if typ == "LOCAL_POSITION_NED" and tb is not None:  # both carry time_boot_ms (tb is never None here)
            s.lpn.append((float(tb), *decoder.fields(f, LPN_FIELDS)))
        elif typ == "GLOBAL_POSITION_INT" and tb is not None:
            lat, lon, rel, vx, vy, vz = decoder.fields(f, GPI_FIELDS)
            s.gpi.append((float(tb), lat / 1e7, lon / 1e7, rel / 1e3, vx / 100, vy / 100, vz / 100))
        elif typ == TRUTH_MSG and boot_ms is not None:
            s.truth.append(truth_sample(boot_ms, *decoder.fields(f, TRUTH_FIELDS)))
        elif boot_ms is not None and typ in EVENT_TYPES:
            _collect_event(s, typ, decoder.message(f), boot_ms)
    s.bad_records += bad
    if s.bad_records:  # counted last, as one pass over the whole log counts it
        s.counts.pop("BAD_DATA", None)
        s.counts["BAD_DATA"] = s.bad_records
    return walk.settled, whole


def _collect_event(s: TlogStreams, typ: str, msg: mavlink.MAVLink_message, boot_ms: float) -> None:
    if typ == "HEARTBEAT":
        if msg.type not in NOT_A_VEHICLE:
            s.heartbeats.append((boot_ms, bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), int(msg.custom_mode)))
    elif typ == "STATUSTEXT":
        s.texts.append((boot_ms, str(msg.text).strip("\x00").strip()))
    elif typ == "HOME_POSITION":
        # when home was set: its own time_usec if plausible, else when it arrived
        tu = float(getattr(msg, "time_usec", 0) or 0) / 1000.0
        s.homes.append((tu if 0 < tu <= boot_ms + 1000 else boot_ms, msg))
    elif typ == "GPS_GLOBAL_ORIGIN":
        s.origin = _geo_from_msg(msg)
    elif typ == "MISSION_CURRENT":
        s.current.append((boot_ms, int(msg.seq), int(getattr(msg, "total", 0) or 0)))
    elif typ == "MISSION_ITEM_REACHED":
        s.reached.setdefault(int(msg.seq), boot_ms)
    elif typ == "EXTENDED_SYS_STATE":
        s.landed.append((boot_ms, int(msg.landed_state)))
    elif typ == "COMMAND_ACK":
        s.acks.append((boot_ms, int(msg.command), int(msg.result)))


@dataclass
class _MissionLayout:
    """Which sequence numbers matter for the phases."""

    logged: list[dict[str, Any]] | None  # the mission transfer found in the log
    waypoints: list[int]  # seqs of NAV_WAYPOINT items
    last_waypoint_seq: int | None
    land_seqs: set[int]


def _build(s: TlogStreams, items: list[dict[str, Any]] | None) -> TlogFlight:
    """The flight the streams describe: arming, the mission's phases, home and the track."""
    _check_usable(s)
    arm, disarm = _arming_times(s)
    layout = _mission_layout(s, items)
    home_msg, home_before = _home_during_flight(s, arm, disarm, layout)
    home = _geo_from_msg(home_msg) if home_msg is not None else None
    home_offset = ned_to_enu([home_msg.x, home_msg.y, home_msg.z]) if home_msg is not None else None
    below = [t for sq, t in s.reached.items() if t >= arm and (not layout.waypoints or sq < layout.waypoints[0])]
    t_takeoff = min(below) if below else None
    t_last = s.reached.get(layout.last_waypoint_seq) if layout.last_waypoint_seq is not None else None
    t_land = _landing_time(s, arm, disarm, t_takeoff, t_last, layout.land_seqs)

    tb_ms, pos, vel, home_offset, origin = _samples(s, home, home_offset)
    seq = _current_seq_at(s, tb_ms)
    phase = _phases(tb_ms, arm, t_takeoff, t_last, t_land, disarm)
    t = (tb_ms - arm) / 1000.0
    events = {"arm": 0.0}
    for name, v in (("takeoff_reached", t_takeoff), ("last_waypoint_reached", t_last), ("land", t_land), ("disarm", disarm)):
        if v is not None:
            events[name] = (v - arm) / 1000.0
    track = Track(t, pos, vel, seq, list(phase), home, origin, home_offset,
                  {k: (v - arm) / 1000.0 for k, v in s.reached.items()},
                  {"source": str(s.path), "last_waypoint_seq": layout.last_waypoint_seq, "events": events},
                  truth=truth_track(s.truth, tb_ms, arm),
                  global_pos=global_track([g[:4] for g in s.gpi], tb_ms, home) if home_offset is not None else None)
    return TlogFlight(track, layout.logged, home_before, events, [((tt - arm) / 1000.0, x) for tt, x in s.texts],
                      s.counts, arm, s)


def _check_usable(s: TlogStreams) -> None:
    if not s.lpn and not s.gpi:
        raise TlogError(f"{s.path}: no LOCAL_POSITION_NED or GLOBAL_POSITION_INT from system {s.system}/{s.component} "
                        f"(messages seen: {', '.join(sorted(s.counts)) or 'none'})")
    if not s.heartbeats:
        raise TlogError(f"{s.path}: no HEARTBEAT from system {s.system}/{s.component}: cannot tell when the vehicle was armed")


def _arming_times(s: TlogStreams) -> tuple[float, float | None]:
    """(arm, disarm) boot times: the first armed heartbeat, refined by an earlier "Armed"
    STATUSTEXT or accepted arm command; the first disarmed heartbeat after it (None: never)."""
    hb = s.heartbeats
    arm = next((t for t, a, _ in hb if a), None)
    if arm is None:
        raise TlogError(f"{s.path}: the vehicle never armed in this log")
    prev_disarmed = max([t for t, a, _ in hb if not a and t < arm], default=-np.inf)
    for t, txt in s.texts:
        if prev_disarmed < t <= arm and re.search(r"\barmed\b", txt, re.I) and not re.search(r"disarm", txt, re.I):
            arm = t
            break
    for t, cmd, res in s.acks:
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and res == mavlink.MAV_RESULT_ACCEPTED and prev_disarmed < t <= arm:
            arm = t
            break
    disarm = next((t for t, a, _ in hb if not a and t > arm), None)
    return arm, disarm


def _mission_layout(s: TlogStreams, items: list[dict[str, Any]] | None) -> _MissionLayout:
    logged = _pick_mission(s.mission_sets)
    mission = logged or (normalize_items(items, "mission") if items else None)
    wp = [it["seq"] for it in mission or [] if it["command"] == MAV_CMD_NAV_WAYPOINT]
    last = wp[-1] if wp else None
    if last is None:
        totals = [tot for _, _, tot in s.current if 0 < tot < 65535]
        last = totals[-1] - 1 if totals else None
    return _MissionLayout(logged, wp, last, {it["seq"] for it in mission or [] if it["command"] == MAV_CMD_NAV_LAND})


def _home_during_flight(s: TlogStreams, arm: float, disarm: float | None,
                        layout: _MissionLayout) -> tuple[mavlink.MAVLink_message | None, GeoPoint | None]:
    """(home message, home before arming): the latest HOME_POSITION set between arming and the
    end of the mission (PX4 sets it at arming and at takeoff, and again at landing), else the
    latest before arming."""
    t_last = s.reached.get(layout.last_waypoint_seq) if layout.last_waypoint_seq is not None else None
    end = t_last if t_last is not None else (disarm if disarm is not None else np.inf)
    during = [m for t, m in s.homes if arm - 50 <= t <= end]
    before = [m for t, m in s.homes if t < arm - 50]
    home_msg = during[-1] if during else (before[-1] if before else None)
    return home_msg, (_geo_from_msg(before[-1]) if before else None)


def _landing_time(s: TlogStreams, arm: float, disarm: float | None, t_takeoff: float | None,
                  t_last: float | None, land_seqs: set[int]) -> float | None:
    """When the landing began: the earliest of a PX4 land/RTL mode, a landing STATUSTEXT, the
    LANDING landed state and the mission reaching a NAV_LAND item, after the last waypoint (or
    the takeoff); None if none of them came before the disarm."""
    after = t_last if t_last is not None else (t_takeoff if t_takeoff is not None else arm)
    cands = []
    for t, _, mode in s.heartbeats:
        main, sub = (mode >> 16) & 0xFF, (mode >> 24) & 0xFF
        if t >= after and t > arm and main == PX4_MAIN_AUTO and sub in (PX4_SUB_AUTO_LAND, PX4_SUB_AUTO_RTL):
            cands.append(t)
            break
    for t, txt in s.texts:
        if t >= after and re.match(r"(landing at|landing$|returning|land)", txt, re.I) and "detected" not in txt.lower():
            cands.append(t)
            break
    for t, st in s.landed:
        if t >= after and st == mavlink.MAV_LANDED_STATE_LANDING:
            cands.append(t)
            break
    for t, seq, _ in s.current:
        if t >= after and seq in land_seqs:
            cands.append(t)
            break
    return min(cands) if cands and (disarm is None or min(cands) < disarm) else None


def _samples(s: TlogStreams, home: GeoPoint | None, home_offset: np.ndarray | None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, GeoPoint | None]:
    """(boot_ms, ENU position relative to home, ENU velocity, home offset, origin), sorted by
    boot time without repeats. LOCAL_POSITION_NED unless GLOBAL_POSITION_INT is much denser (a
    GCS's default streams: PX4 sends LOCAL_POSITION_NED at 1 Hz and GLOBAL_POSITION_INT at 5 Hz
    unless asked); from GLOBAL_POSITION_INT there is no local frame (no offset, no origin)."""
    origin = s.origin
    if s.lpn and len(s.lpn) * 2 >= len(s.gpi):
        a = np.array(s.lpn)
        pos = ned_to_enu(a[:, 1:4]) - (home_offset if home_offset is not None else 0.0)
    else:
        a = np.array(s.gpi)
        ref = home or GeoPoint(a[0, 1], a[0, 2], 0.0)
        n, e = MapProjection(ref.lat, ref.lon).project(a[:, 1], a[:, 2])
        pos = np.stack([e, n, a[:, 3]], axis=1)  # relative_alt is already relative to home
        home_offset, origin = None, None
    tb_ms, vel = a[:, 0], ned_to_enu(a[:, 4:7])
    order = np.argsort(tb_ms, kind="stable")
    tb_ms, pos, vel = tb_ms[order], pos[order], vel[order]
    keep = np.concatenate([[True], np.diff(tb_ms) > 0])  # drop repeated boot times
    return tb_ms[keep], pos[keep], vel[keep], home_offset, origin


def _current_seq_at(s: TlogStreams, tb_ms: np.ndarray) -> np.ndarray:
    """The mission's current item at every sample (-1 before the first MISSION_CURRENT)."""
    seq = np.full(tb_ms.size, -1, dtype=np.int64)
    if s.current:
        ct = np.array([c[0] for c in s.current])
        cs = np.array([c[1] for c in s.current])
        idx = np.searchsorted(ct, tb_ms, side="right") - 1
        seq[idx >= 0] = cs[idx[idx >= 0]]
    return seq


def _phases(tb_ms: np.ndarray, arm: float, t_takeoff: float | None, t_last: float | None, t_land: float | None,
            disarm: float | None) -> np.ndarray:
    phase = np.empty(tb_ms.size, dtype=object)
    phase[:] = "pre_arm"
    for name, t in (("takeoff", arm), ("mission", t_takeoff), ("loiter", t_last), ("land", t_land), ("disarmed", disarm)):
        if t is not None:
            phase[tb_ms >= t] = name
    return phase


def _collect_mission(sets: list[dict[str, Any]], typ: str, msg: mavlink.MAVLink_message, from_vehicle: bool) -> None:
    if getattr(msg, "mission_type", 0) != 0:
        return
    if typ == "MISSION_COUNT":
        sets.append({"count": int(msg.count), "items": {}, "from_vehicle": from_vehicle})
        return
    if not sets:
        return
    s = sets[-1]
    s["items"][int(msg.seq)] = {
        "seq": int(msg.seq), "frame": int(msg.frame), "command": int(msg.command), "current": int(msg.current),
        "autocontinue": int(msg.autocontinue), "param1": float(msg.param1), "param2": float(msg.param2),
        "param3": float(msg.param3), "param4": float(msg.param4), "x": int(msg.x), "y": int(msg.y),
        "z": float(msg.z), "mission_type": int(getattr(msg, "mission_type", 0))}


def _pick_mission(sets: list[dict[str, Any]]) -> list[dict[str, Any]] | None:
    """The last complete mission transfer, preferring a download (items sent by the vehicle)."""
    complete = [s for s in sets if s["count"] > 0 and sorted(s["items"]) == list(range(s["count"]))]
    if not complete:
        return None
    best = [s for s in complete if s["from_vehicle"]] or complete
    s = best[-1]
    try:
        return normalize_items([s["items"][i] for i in range(s["count"])], "tlog mission")
    except Exception:
        return None
