"""Mission files operators use: QGroundControl ``.plan`` (JSON, mission version 2) and the
``QGC WPL 110`` text format (Mission Planner, QGC, pymavlink's ``mavwp``).

Items in and out are our item dicts (``flight.mission``). In files, positions are degrees and
frames are the non-``_INT`` ones QGC writes (``MAV_FRAME_GLOBAL_RELATIVE_ALT`` = 3 for our
frame 6, ``MAV_FRAME_GLOBAL`` = 0 for 5); reading maps them back to the ``_INT`` frames we upload
with ``MISSION_ITEM_INT``. NaN parameters are ``null`` in ``.plan`` files and ``nan`` in WPL.
A WPL file's line 0 is the home position (the convention of both ground stations), so mission
item ``seq`` k is line k + 1.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw import MissionRaw, MissionRawError
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.dialects.v20 import common as mavlink2

from flight.errors import FlightFileError, MissionError
from flight.geo import GeoPoint, deg_to_e7, e7_to_deg
from flight.mission import Mission
from flight.mission_items import MAV_CMD_NAV_WAYPOINT, POSITION_COMMANDS, items_to_json, make_item, normalize_items

#: QGroundControl's .plan and WPL files keep the non-INT twin of each INT frame (degrees, not 1e-7)
_TO_FILE_FRAME = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
                  mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT}
_FROM_FILE_FRAME = {v: k for k, v in _TO_FILE_FRAME.items()}
_INT_FRAMES = set(_TO_FILE_FRAME)
MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4
MAV_TYPE_QUADROTOR = mavlink.MAV_TYPE_QUADROTOR


@dataclass
class MissionFile:
    """What a mission file holds: the items and the planned home position (if any)."""

    items: list[dict[str, Any]]
    home: GeoPoint | None


def _items_and_home(mission: Mission | list[dict[str, Any]], home: GeoPoint | None) -> tuple[list[dict[str, Any]], GeoPoint | None]:
    if isinstance(mission, Mission):
        return mission.items, home or mission.home
    return normalize_items(mission), home


def _nan_to_none(v: float) -> float | None:
    return None if isinstance(v, float) and math.isnan(v) else v


def _latlon(it: dict[str, Any]) -> tuple[float, float]:
    if it["frame"] in _INT_FRAMES:
        return float(e7_to_deg(it["x"])), float(e7_to_deg(it["y"]))
    return float(it["x"]), float(it["y"])


def _write(text: str, path: str | Path | None) -> None:
    if path is not None:
        try:
            Path(path).write_text(text)
        except OSError as exc:
            raise FlightFileError(f"cannot write {path}: {exc}") from exc


def _read(source: str | Path, what: str) -> tuple[str, str]:
    """(text, name): ``source`` is a path or the file's text itself."""
    if isinstance(source, Path) or ("\n" not in str(source) and not str(source).lstrip().startswith("{")):
        p = Path(source)
        try:
            return p.read_text(), str(p)
        except OSError as exc:
            raise FlightFileError(f"cannot read {what} {p}: {exc}") from exc
        except UnicodeDecodeError as exc:
            raise FlightFileError(f"{p} is not a text {what}: {exc}") from exc
    return str(source), what


# ---- QGroundControl .plan -----------------------------------------------------------------
def export_plan(mission: Mission | list[dict[str, Any]], path: str | Path | None = None, *, home: GeoPoint | None = None,
                cruise_speed: float | None = None) -> dict[str, Any]:
    """The ``.plan`` document of a mission (written to ``path`` when given)."""
    items, home = _items_and_home(mission, home)
    if home is None:
        raise FlightFileError("a .plan file needs the planned home position: pass home=")
    speed = cruise_speed if cruise_speed is not None else next(
        (it["param2"] for it in items if it["command"] == 178 and it["param2"] > 0), 1.0)
    out = []
    for it in items:
        frame = _TO_FILE_FRAME.get(it["frame"], it["frame"])
        positional = it["command"] in POSITION_COMMANDS and it["frame"] != 2
        if positional:
            lat, lon = _latlon(it)
            p567 = [lat, lon, float(it["z"])]
        else:
            p567 = [float(it["x"]), float(it["y"]), float(it["z"])]
        d: dict[str, Any] = {"autoContinue": bool(it["autocontinue"]), "command": int(it["command"]),
                             "doJumpId": int(it["seq"]) + 1, "frame": int(frame),
                             "params": [_nan_to_none(float(it[f"param{k}"])) for k in (1, 2, 3, 4)] + p567,
                             "type": "SimpleItem"}
        if positional:
            d["Altitude"] = float(it["z"])
            d["AltitudeMode"] = 1 if frame == 3 else 2
            d["AMSLAltAboveTerrain"] = None
        out.append(d)
    doc = {"fileType": "Plan", "version": 1, "groundStation": "corridor-planner",
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2},
           "mission": {"version": 2, "firmwareType": MAV_AUTOPILOT_PX4, "vehicleType": MAV_TYPE_QUADROTOR,
                       "globalPlanAltitudeMode": 1, "cruiseSpeed": float(speed), "hoverSpeed": float(speed),
                       "plannedHomePosition": [home.lat, home.lon, home.alt], "items": out}}
    _write(json.dumps(doc, indent=2), path)
    return doc


def import_plan(source: str | Path | dict[str, Any]) -> MissionFile:
    """Read a ``.plan`` (path, JSON text or parsed dict) into items + planned home."""
    if isinstance(source, dict):
        doc, name = source, ".plan"
    else:
        text, name = _read(source, ".plan file")
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FlightFileError(f"{name}: not JSON ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise FlightFileError(f"{name}: not a QGroundControl plan (fileType is not 'Plan')")
    ms = doc.get("mission")
    if not isinstance(ms, dict):
        raise FlightFileError(f"{name}: no 'mission' section")
    if ms.get("version") != 2:
        raise FlightFileError(f"{name}: mission version {ms.get('version')!r} is not supported (need 2)")
    raw = ms.get("items")
    if not isinstance(raw, list) or not raw:
        raise FlightFileError(f"{name}: the mission has no items")
    items = []
    for n, d in enumerate(raw):
        if not isinstance(d, dict):
            raise FlightFileError(f"{name}: mission item {n} is not an object")
        if d.get("type") != "SimpleItem":
            raise FlightFileError(f"{name}: mission item {n} is a {d.get('type')!r} (survey/corridor scans are not "
                                  "supported; convert them to waypoints in QGroundControl)")
        try:
            params = [float("nan") if v is None else float(v) for v in d["params"]]
            if len(params) != 7:
                raise ValueError(f"{len(params)} params instead of 7")
            frame = _FROM_FILE_FRAME.get(int(d["frame"]), int(d["frame"]))
            cmd = int(d["command"])
            if cmd in POSITION_COMMANDS and frame != 2:
                lat, lon = params[4], params[5]
                if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                    raise ValueError(f"latitude/longitude {lat}, {lon} out of range")
                x, y = (deg_to_e7(lat), deg_to_e7(lon)) if frame in _INT_FRAMES else (lat, lon)
            else:
                x, y = (int(params[4]) if math.isfinite(params[4]) else 0), (int(params[5]) if math.isfinite(params[5]) else 0)
            items.append(make_item(n, cmd, frame, x, y, params[6], params[0], params[1], params[2], params[3], current=1 if n == 0 else 0,
                                   autocontinue=1 if d.get("autoContinue", True) else 0))
        except (KeyError, TypeError, ValueError) as exc:
            raise FlightFileError(f"{name}: mission item {n}: {exc}") from exc
    home = None
    php = ms.get("plannedHomePosition")
    if php is not None:
        try:
            home = GeoPoint(float(php[0]), float(php[1]), float(php[2]))
        except (TypeError, ValueError, IndexError, MissionError) as exc:
            raise FlightFileError(f"{name}: bad plannedHomePosition {php!r}") from exc
    return MissionFile(items, home)


# ---- QGC WPL 110 --------------------------------------------------------------------------
def export_wpl(mission: Mission | list[dict[str, Any]], path: str | Path | None = None, *, home: GeoPoint | None = None) -> str:
    """``QGC WPL 110`` text: line 0 home (frame 0, AMSL), then one line per item."""
    items, home = _items_and_home(mission, home)
    if home is None:
        raise FlightFileError("a WPL file starts with the home position: pass home=")

    def fmt(v: float) -> str:
        return "nan" if math.isnan(v) else repr(float(v))

    lines = ["QGC WPL 110",
             "\t".join(["0", "1", "0", str(MAV_CMD_NAV_WAYPOINT), "0", "0", "0", "0",
                        f"{home.lat:.8f}", f"{home.lon:.8f}", fmt(home.alt), "1"])]
    for it in items:
        frame = _TO_FILE_FRAME.get(it["frame"], it["frame"])
        if it["command"] in POSITION_COMMANDS and it["frame"] != 2:
            lat, lon = _latlon(it)
            xy = [f"{lat:.8f}", f"{lon:.8f}"]
        else:
            xy = [fmt(float(it["x"])), fmt(float(it["y"]))]
        lines.append("\t".join([str(it["seq"] + 1), "0", str(frame), str(it["command"]),
                                *(fmt(it[f"param{k}"]) for k in (1, 2, 3, 4)), *xy, fmt(it["z"]),
                                str(int(it["autocontinue"]))]))
    text = "\n".join(lines) + "\n"
    _write(text, path)
    return text


def import_wpl(source: str | Path) -> MissionFile:
    """Read ``QGC WPL 110`` text (path or text): line 0 is home, the rest the items."""
    text, name = _read(source, "WPL file")
    rows = [ln for ln in text.splitlines() if ln.strip()]
    if not rows or not rows[0].strip().startswith("QGC WPL"):
        raise FlightFileError(f"{name}: not a QGC WPL file (first line must be 'QGC WPL 110')")
    if rows[0].split()[-1] != "110":
        raise FlightFileError(f"{name}: WPL version {rows[0].split()[-1]!r} is not supported (need 110)")
    parsed = []
    for n, ln in enumerate(rows[1:], start=2):
        f = ln.split("\t") if "\t" in ln else ln.split()
        if len(f) != 12:
            raise FlightFileError(f"{name}: line {n} has {len(f)} fields, expected 12")
        try:
            parsed.append((int(f[0]), int(f[1]), int(f[2]), int(f[3]), [float(v) for v in f[4:11]], int(f[11])))
        except ValueError as exc:
            raise FlightFileError(f"{name}: line {n}: {exc}") from exc
    if not parsed:
        raise FlightFileError(f"{name}: no waypoints")
    home = None
    if parsed[0][0] == 0:
        h = parsed.pop(0)
        try:
            home = GeoPoint(h[4][4], h[4][5], h[4][6])
        except MissionError as exc:
            raise FlightFileError(f"{name}: bad home line: {exc}") from exc
    if not parsed:
        raise FlightFileError(f"{name}: only a home position, no mission items")
    items = []
    for k, (_seq, _cur, frame_f, cmd, p, auto) in enumerate(parsed):
        frame = _FROM_FILE_FRAME.get(frame_f, frame_f)
        if cmd in POSITION_COMMANDS and frame != 2:
            x, y = (deg_to_e7(p[4]), deg_to_e7(p[5])) if frame in _INT_FRAMES else (p[4], p[5])
        else:
            x, y = (int(p[4]) if math.isfinite(p[4]) else 0), (int(p[5]) if math.isfinite(p[5]) else 0)
        items.append(make_item(k, cmd, frame, x, y, p[6], p[0], p[1], p[2], p[3], current=1 if k == 0 else 0,
                               autocontinue=auto))
    return MissionFile(items, home)


def export_items_json(mission: Mission | list[dict[str, Any]], path: str | Path | None = None) -> dict[str, Any]:
    """``mission_items.json`` as in the PX4 recordings (NaN as null)."""

    items, _ = _items_and_home(mission, None)
    doc = {"items": items_to_json(items)}
    _write(json.dumps(doc, indent=1), path)
    return doc


def import_plan_with_mavsdk(plan: str | Path | dict[str, Any]) -> list[dict[str, Any]]:
    """Parse a ``.plan`` with MAVSDK's own importer (``MissionRaw.import_qgroundcontrol_mission_
    from_string``), with no vehicle: a MAVSDK instance on a ``raw://`` connection is shown one
    autopilot HEARTBEAT so that it hands out a System to attach the plugin to. Returns the items
    as dicts (MAVSDK keeps the file's frame, e.g. 3 where we upload 6)."""

    if isinstance(plan, dict):
        text = json.dumps(plan)
    else:
        text, _ = _read(plan, ".plan file")
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection("raw://")
        link = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        hb = link.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0, 0,
                                   mavlink2.MAV_STATE_STANDBY).pack(link)
        system = None
        for _ in range(5):
            sdk.pass_received_raw_bytes(hb)
            system = sdk.first_autopilot(0.5)
            if system is not None:
                break
        if system is None:
            raise FlightFileError("MAVSDK did not accept the local heartbeat; cannot run its .plan importer")
        try:
            data = MissionRaw(system).import_qgroundcontrol_mission_from_string(text)
        except MissionRawError as exc:
            raise FlightFileError(f"MAVSDK rejected the .plan: {exc}") from exc
        return [{k: getattr(it, k) for k in ("seq", "frame", "command", "current", "autocontinue", "param1", "param2",
                                                "param3", "param4", "x", "y", "z", "mission_type")}
                for it in data.mission_items]
    finally:
        sdk.destroy()
