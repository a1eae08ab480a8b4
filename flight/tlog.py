"""Read a MAVLink telemetry log (``.tlog``: ours, PX4's, QGroundControl's) into a ``Track``.

Times are the vehicle's ``time_boot_ms`` (never the host receive stamps, which run at a different
rate and are batched by UDP); messages without a boot time (HEARTBEAT, STATUSTEXT,
MISSION_CURRENT, MISSION_ITEM_REACHED, ...) get the boot time of the latest timed message before
them in the stream. Only the vehicle's messages (system 1, component 1 by default) are used;
messages of dialects pymavlink does not know (PX4 main's ``development``) decode as
``UNKNOWN_<id>`` and are skipped.

Positions: LOCAL_POSITION_NED relative to the home position valid during the flight
(HOME_POSITION x/y/z, the latest one set between arming and the end of the mission), converted
to ENU; when GLOBAL_POSITION_INT is more than twice as dense (or the only one), it is used
instead, projected around home (heights: its relative altitude).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flight.errors import TlogError
from flight.geo import GeoPoint, MapProjection, ned_to_enu
from flight.mission import MAV_CMD_NAV_LAND, MAV_CMD_NAV_WAYPOINT, normalize_items
from flight.track import Track

MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_LANDED_STATE_LANDING = 4
# PX4 custom_mode: main mode in bits 16..23, sub mode in bits 24..31
PX4_MAIN_AUTO = 4
PX4_SUB_AUTO_LAND, PX4_SUB_AUTO_RTL = 6, 5


@dataclass
class TlogFlight:
    """What a tlog tells about one flight."""

    track: Track
    items: list[dict] | None  # the uploaded mission, when the tlog holds the MISSION_ITEM_INT exchange
    home_before_arming: GeoPoint | None
    events: dict[str, float]  # name -> s since arming
    statustext: list[tuple[float, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    arm_boot_ms: float = 0.0
    raw: dict = field(default_factory=dict, repr=False)

    def with_mission(self, items: list[dict]) -> "TlogFlight":
        """The same log re-read knowing the mission flown (phases depend on which seq is the
        last waypoint), without parsing the file again."""
        return _build(self.raw, items)


def _geo_from_msg(msg) -> GeoPoint:
    return GeoPoint(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3)


def vehicle_id(path: str | Path) -> tuple[int, int]:
    """(system, component) of the first autopilot heartbeat in a tlog: PX4 SITL instance i is
    system i + 1, so the id cannot be assumed. (1, 1) when no autopilot heartbeat is found."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    try:
        while True:
            msg = conn.recv_match(type="HEARTBEAT")
            if msg is None:
                return 1, 1
            if msg.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID and msg.type not in NOT_A_VEHICLE:
                return msg.get_srcSystem(), msg.get_srcComponent()
    except Exception:
        return 1, 1
    finally:
        conn.close()


#: heartbeat types of peers that are not the vehicle (GCS, onboard controller, gimbal, ADSB)
NOT_A_VEHICLE = (6, 18, 26, 27)


def read_tlog(path: str | Path, *, system: int | None = None, component: int | None = None,
              items: list[dict] | None = None) -> TlogFlight:
    """Parse ``path``. ``items``: the mission flown, when known from elsewhere (the plan); the
    tlog's own MISSION_ITEM_INT exchange wins. The mission tells which MISSION_ITEM_REACHED ends
    the takeoff (the first one below the first NAV_WAYPOINT; PX4 reports the takeoff as seq 1)
    and the mission phase (the last NAV_WAYPOINT); without one, the first reached message and
    MISSION_CURRENT's ``total`` - 1 are used."""
    p = Path(path)
    if not p.is_file():
        raise TlogError(f"{p}: no such tlog file")
    if p.stat().st_size < 16:
        raise TlogError(f"{p}: file is empty or too short to be a tlog")
    if p.suffix == ".gz":
        return _read_gzipped(p, system=system, component=component, items=items)
    if system is None or component is None:
        auto = vehicle_id(p)
        system, component = system or auto[0], component or auto[1]
    try:
        from pymavlink import mavutil
        conn = mavutil.mavlink_connection(str(p), robust_parsing=True)
    except Exception as exc:  # pymavlink raises plain Exceptions for unreadable files
        raise TlogError(f"{p}: cannot open as a tlog: {exc}") from exc

    boot_ms = None  # latest vehicle boot time seen
    lpn, gpi = [], []
    hb = []  # (boot_ms, armed, custom_mode)
    texts, home_msgs, origin = [], [], None
    current, reached, landed = [], {}, []
    counts: dict[str, int] = {}
    mission_sets: list[dict] = []  # {"count", "items", "from_vehicle"}
    acks = []
    try:
        while True:
            msg = conn.recv_match()
            if msg is None:
                break
            typ = msg.get_type()
            counts[typ] = counts.get(typ, 0) + 1
            if typ == "BAD_DATA" or typ.startswith("UNKNOWN"):
                continue
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if typ in ("MISSION_COUNT", "MISSION_ITEM_INT"):
                _collect_mission(mission_sets, typ, msg, src == (system, component))
                continue
            if src != (system, component):
                continue
            tb = getattr(msg, "time_boot_ms", None)
            if tb is not None:
                boot_ms = float(tb)
            if typ == "LOCAL_POSITION_NED":
                lpn.append((float(tb), msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))
            elif typ == "GLOBAL_POSITION_INT":
                gpi.append((float(tb), msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1e3, msg.vx / 100, msg.vy / 100, msg.vz / 100))
            if boot_ms is None:
                continue
            if typ == "HEARTBEAT":
                if msg.type in NOT_A_VEHICLE:
                    continue
                hb.append((boot_ms, bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED), int(msg.custom_mode)))
            elif typ == "STATUSTEXT":
                texts.append((boot_ms, str(msg.text).strip("\x00").strip()))
            elif typ == "HOME_POSITION":
                # when home was set: its own time_usec if plausible, else when it arrived
                tu = float(getattr(msg, "time_usec", 0) or 0) / 1000.0
                home_msgs.append((tu if 0 < tu <= boot_ms + 1000 else boot_ms, msg))
            elif typ == "GPS_GLOBAL_ORIGIN":
                origin = _geo_from_msg(msg)
            elif typ == "MISSION_CURRENT":
                current.append((boot_ms, int(msg.seq), int(getattr(msg, "total", 0) or 0)))
            elif typ == "MISSION_ITEM_REACHED":
                reached.setdefault(int(msg.seq), boot_ms)
            elif typ == "EXTENDED_SYS_STATE":
                landed.append((boot_ms, int(msg.landed_state)))
            elif typ == "COMMAND_ACK":
                acks.append((boot_ms, int(msg.command), int(msg.result)))
    except Exception as exc:
        raise TlogError(f"{p}: unreadable MAVLink data: {exc}") from exc

    raw = dict(p=p, system=system, component=component, lpn=lpn, gpi=gpi, hb=hb, texts=texts, home_msgs=home_msgs,
               origin=origin, current=current, reached=reached, landed=landed, counts=counts,
               mission_sets=mission_sets, acks=acks)
    return _build(raw, items)


def _read_gzipped(p: Path, **kw) -> "TlogFlight":
    """A gzipped tlog (how the recorded flights are kept): pymavlink reads plain files only."""
    import gzip
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        plain = Path(d) / p.with_suffix("").name
        try:
            with gzip.open(p, "rb") as src, open(plain, "wb") as dst:
                shutil.copyfileobj(src, dst)
        except (OSError, EOFError) as exc:
            raise TlogError(f"{p}: not a readable gzip file: {exc}") from exc
        return read_tlog(plain, **kw)


def _build(raw: dict, items: list[dict] | None) -> "TlogFlight":
    p, system, component = raw["p"], raw["system"], raw["component"]
    lpn, gpi, hb, texts, home_msgs = raw["lpn"], raw["gpi"], raw["hb"], raw["texts"], raw["home_msgs"]
    origin, current, reached, landed = raw["origin"], raw["current"], raw["reached"], raw["landed"]
    counts, mission_sets, acks = raw["counts"], raw["mission_sets"], raw["acks"]
    if not lpn and not gpi:
        raise TlogError(f"{p}: no LOCAL_POSITION_NED or GLOBAL_POSITION_INT from system {system}/{component} "
                        f"(messages seen: {', '.join(sorted(counts)) or 'none'})")
    if not hb:
        raise TlogError(f"{p}: no HEARTBEAT from system {system}/{component}: cannot tell when the vehicle was armed")

    # arming / disarming: first armed heartbeat, refined by an earlier "Armed" STATUSTEXT
    arm = next((t for t, a, _ in hb if a), None)
    if arm is None:
        raise TlogError(f"{p}: the vehicle never armed in this log")
    prev_disarmed = max([t for t, a, _ in hb if not a and t < arm], default=-np.inf)
    for t, txt in texts:
        if prev_disarmed < t <= arm and re.search(r"\barmed\b", txt, re.I) and not re.search(r"disarm", txt, re.I):
            arm = t
            break
    for t, cmd, res in acks:  # MAV_CMD_COMPONENT_ARM_DISARM accepted
        if cmd == 400 and res == 0 and prev_disarmed < t <= arm:
            arm = t
            break
    disarm = next((t for t, a, _ in hb if not a and t > arm), None)

    logged = _pick_mission(mission_sets)
    mission = logged or (normalize_items(items, "mission") if items else None)
    wp = [it["seq"] for it in mission or [] if it["command"] == MAV_CMD_NAV_WAYPOINT]
    last_waypoint_seq = wp[-1] if wp else None
    if last_waypoint_seq is None:
        totals = [tot for _, _, tot in current if 0 < tot < 65535]
        last_waypoint_seq = totals[-1] - 1 if totals else None
    land_seq = {it["seq"] for it in mission or [] if it["command"] == MAV_CMD_NAV_LAND}

    # home during the flight: the latest HOME_POSITION set between arming and the end of the
    # mission (PX4 sets it at arming and at takeoff, and again at landing), else the latest before
    t_last_reached = reached.get(last_waypoint_seq) if last_waypoint_seq is not None else None
    end = t_last_reached if t_last_reached is not None else (disarm if disarm is not None else np.inf)
    during = [m for t, m in home_msgs if arm - 50 <= t <= end]
    before = [m for t, m in home_msgs if t < arm - 50]
    home_msg = during[-1] if during else (before[-1] if before else None)
    home = _geo_from_msg(home_msg) if home_msg is not None else None
    home_before = _geo_from_msg(before[-1]) if before else None
    home_offset = ned_to_enu([home_msg.x, home_msg.y, home_msg.z]) if home_msg is not None else None

    # mission events
    below = [t for sq, t in reached.items() if t >= arm and (not wp or sq < wp[0])]
    t_takeoff = min(below) if below else None
    t_last = reached.get(last_waypoint_seq) if last_waypoint_seq is not None else None
    cands = []
    after = t_last if t_last is not None else (t_takeoff if t_takeoff is not None else arm)
    for t, _, mode in hb:
        main, sub = (mode >> 16) & 0xFF, (mode >> 24) & 0xFF
        if t >= after and t > arm and main == PX4_MAIN_AUTO and sub in (PX4_SUB_AUTO_LAND, PX4_SUB_AUTO_RTL):
            cands.append(t)
            break
    for t, txt in texts:
        if t >= after and re.match(r"(landing at|landing$|returning|land)", txt, re.I) and "detected" not in txt.lower():
            cands.append(t)
            break
    for t, st in landed:
        if t >= after and st == MAV_LANDED_STATE_LANDING:
            cands.append(t)
            break
    for t, seq, _ in current:
        if t >= after and seq in land_seq:
            cands.append(t)
            break
    t_land = min(cands) if cands and (disarm is None or min(cands) < disarm) else None

    # samples
    # LOCAL_POSITION_NED unless GLOBAL_POSITION_INT is much denser (a GCS's default streams:
    # PX4 sends LOCAL_POSITION_NED at 1 Hz and GLOBAL_POSITION_INT at 5 Hz unless asked)
    use_lpn = bool(lpn) and len(lpn) * 2 >= len(gpi)
    if use_lpn:
        a = np.array(lpn)
        tb_ms = a[:, 0]
        ned = a[:, 1:4]
        pos = ned_to_enu(ned) - (home_offset if home_offset is not None else 0.0)
        vel = ned_to_enu(a[:, 4:7])
    else:
        a = np.array(gpi)
        tb_ms = a[:, 0]
        ref = home or GeoPoint(a[0, 1], a[0, 2], 0.0)
        n, e = MapProjection(ref.lat, ref.lon).project(a[:, 1], a[:, 2])
        pos = np.stack([e, n, a[:, 3]], axis=1)  # relative_alt is already relative to home
        vel = ned_to_enu(a[:, 4:7])
        home_offset = None
        origin = None
    order = np.argsort(tb_ms, kind="stable")
    tb_ms, pos, vel = tb_ms[order], pos[order], vel[order]
    keep = np.concatenate([[True], np.diff(tb_ms) > 0])  # drop repeated boot times
    tb_ms, pos, vel = tb_ms[keep], pos[keep], vel[keep]

    seq = np.full(tb_ms.size, -1, dtype=np.int64)
    if current:
        ct = np.array([c[0] for c in current])
        cs = np.array([c[1] for c in current])
        idx = np.searchsorted(ct, tb_ms, side="right") - 1
        seq[idx >= 0] = cs[idx[idx >= 0]]

    phase = np.empty(tb_ms.size, dtype=object)
    phase[:] = "pre_arm"
    phase[tb_ms >= arm] = "takeoff"
    if t_takeoff is not None:
        phase[tb_ms >= t_takeoff] = "mission"
    if t_last is not None:
        phase[tb_ms >= t_last] = "loiter"
    if t_land is not None:
        phase[tb_ms >= t_land] = "land"
    if disarm is not None:
        phase[tb_ms >= disarm] = "disarmed"

    t = (tb_ms - arm) / 1000.0
    events = {"arm": 0.0}
    for name, v in (("takeoff_reached", t_takeoff), ("last_waypoint_reached", t_last), ("land", t_land), ("disarm", disarm)):
        if v is not None:
            events[name] = (v - arm) / 1000.0
    track = Track(t, pos, vel, seq, list(phase), home, origin, home_offset,
                  {k: (v - arm) / 1000.0 for k, v in reached.items()},
                  {"source": str(p), "last_waypoint_seq": last_waypoint_seq, "events": events})
    return TlogFlight(track, logged, home_before, events, [((tt - arm) / 1000.0, s) for tt, s in texts], counts, arm, raw)


def _collect_mission(sets: list[dict], typ: str, msg, from_vehicle: bool) -> None:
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


def _pick_mission(sets: list[dict]) -> list[dict] | None:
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
