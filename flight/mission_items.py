"""MAVLink mission items as plain dicts, the one vocabulary every part of ``flight`` uses.

An item is a dict shaped exactly like PX4's ``mission_items.json`` (``seq, frame, command,
current, autocontinue, param1..param4, x, y, z, mission_type``; NaN where PX4 has ``null``).
Commands and frames are pymavlink's ``common`` enums, re-exported here under their MAVLink
names. This module builds, checks, compares and places items; ``flight.mission`` turns a
planned path into them.
"""
from __future__ import annotations

import math
from typing import Any, SupportsInt

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flight.errors import MissionError
from flight.geo import GeoPoint, MapProjection, e7_to_deg, geodetic_to_enu

MAV_FRAME_MISSION = mavlink.MAV_FRAME_MISSION
MAV_FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL
MAV_FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
MAV_FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
MAV_CMD_NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
MAV_CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND
MAV_CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
MAV_CMD_DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED

#: commands whose x/y/z are a position
POSITION_COMMANDS = {MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF,
                     mavlink.MAV_CMD_NAV_LOITER_TURNS, mavlink.MAV_CMD_NAV_LOITER_TIME,
                     mavlink.MAV_CMD_NAV_LOITER_TO_ALT}
ITEM_KEYS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
             "x", "y", "z", "mission_type")


def make_item(seq: int, command: int, frame: int, x: SupportsInt = 0, y: SupportsInt = 0, z: float = 0.0,
              param1: float = 0.0, param2: float = 0.0, param3: float = 0.0, param4: float = 0.0,
              current: int = 0, autocontinue: int = 1, mission_type: int = 0) -> dict[str, Any]:
    return {"seq": int(seq), "frame": int(frame), "command": int(command), "current": int(current),
            "autocontinue": int(autocontinue), "param1": float(param1), "param2": float(param2),
            "param3": float(param3), "param4": float(param4), "x": int(x), "y": int(y), "z": float(z),
            "mission_type": int(mission_type)}


def normalize_items(items: Any, source: str = "mission") -> list[dict[str, Any]]:
    """Check a list of item dicts (``null`` -> NaN, missing ``mission_type`` -> 0) and return copies."""
    if isinstance(items, dict) and "items" in items:
        items = items["items"]
    if not isinstance(items, list) or not items:
        raise MissionError(f"{source}: expected a non-empty list of mission items")
    out = []
    for n, it in enumerate(items):
        if not isinstance(it, dict):
            raise MissionError(f"{source}: item {n} is not an object")
        missing = [k for k in ITEM_KEYS if k not in it and k != "mission_type"]
        if missing:
            raise MissionError(f"{source}: item {n} lacks {', '.join(missing)}")
        try:
            d = {k: it.get(k, 0) for k in ITEM_KEYS}
            for k in ("param1", "param2", "param3", "param4", "z"):
                d[k] = float("nan") if d[k] is None else float(d[k])
            for k in ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type"):
                d[k] = int(d[k])
        except (TypeError, ValueError) as exc:
            raise MissionError(f"{source}: item {n} has a non-numeric field: {exc}") from exc
        if d["seq"] != n:
            raise MissionError(f"{source}: item {n} has seq {d['seq']} (items must be numbered 0, 1, 2, ...)")
        out.append(d)
    return out


def items_equal(a: list[dict[str, Any]], b: list[dict[str, Any]], tol: float = 1e-4) -> list[str]:
    """Field-by-field differences between two item lists (empty when equal; NaN equals NaN)."""
    diffs = []
    if len(a) != len(b):
        diffs.append(f"{len(a)} items vs {len(b)}")
    for ia, ib in zip(a, b, strict=False):
        for k in ITEM_KEYS:
            va, vb = ia.get(k, 0), ib.get(k, 0)
            va = float("nan") if va is None else va
            vb = float("nan") if vb is None else vb
            if isinstance(va, float) or isinstance(vb, float):
                if (math.isnan(va) and math.isnan(vb)) or abs(float(va) - float(vb)) <= tol * max(1.0, abs(float(va))):
                    continue
            elif va == vb:
                continue
            diffs.append(f"seq {ia.get('seq')}: {k} {va!r} != {vb!r}")
    return diffs


def items_to_json(items: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Items with NaN as ``None`` (what ``mission_items.json`` holds)."""
    return [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in it.items()} for it in items]


# ---- inverse: items -> local points ----------------------------------------------------------
def item_positions(items: list[dict[str, Any]], home: GeoPoint, *, origin: GeoPoint | None = None,
                   home_offset: np.ndarray | None = None) -> dict[int, np.ndarray]:
    """seq -> ENU position relative to ``home`` of every position item. Frame 6/3 heights are
    relative to home, frames 5/0 are AMSL; ``x``/``y`` are 1e-7 degrees for ``*_INT`` frames.
    With ``origin`` + ``home_offset``, lat/lon are projected around the origin and shifted by
    home's offset (PX4's local frame)."""
    out: dict[int, np.ndarray] = {}
    for it in items:
        if it["command"] not in POSITION_COMMANDS or it["frame"] == MAV_FRAME_MISSION:
            continue
        if it["frame"] in (MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            lat, lon = e7_to_deg(it["x"]), e7_to_deg(it["y"])
        elif it["frame"] in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT):
            lat, lon = float(it["x"]), float(it["y"])
        else:
            raise MissionError(f"item {it['seq']}: frame {it['frame']} is not a global frame this tool can place")
        if (it["x"], it["y"]) == (0, 0):
            lat, lon = home.lat, home.lon  # PX4: 0/0 means "here"
        if origin is not None and home_offset is not None:
            n, e = MapProjection(origin.lat, origin.lon).project(lat, lon)
            xy = np.array([float(e) - home_offset[0], float(n) - home_offset[1]])
        else:
            xy = geodetic_to_enu(home, lat, lon)[:2]
        up = it["z"] if it["frame"] in (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT) else it["z"] - home.alt
        out[int(it["seq"])] = np.array([xy[0], xy[1], float(up)])
    return out
