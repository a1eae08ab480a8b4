"""Planned path + anchoring -> MAVLink mission items (and back).

Items are dicts shaped exactly like PX4's ``mission_items.json`` (``seq, frame, command, current,
autocontinue, param1..param4, x, y, z, mission_type``; NaN where PX4 has ``null``).

Anchoring. The vehicle sits on the ground at its home and takes off vertically from there, so
**home is the point on the floor under the plan's start point** (map ENU ``(sx, sy, floor_z)``);
the floor height comes from the map (top of the highest occupied voxel below the start), or is
given (``ground_z``). A waypoint's relative altitude (``z`` of a frame-6 item) is therefore its
map ``z - floor_z``, and the takeoff climbs to the start point's height above the floor
(``profile.takeoff_alt_m`` overrides it). Two anchorings:

* default: the start point maps to the vehicle's reported home and the rest follows in the local
  frame (lat/lon by PX4's projection around home);
* fixed georeference (lat, lon, alt of the map origin): lat/lon come from projecting the map
  frame around the origin, and a home farther than ``anchor_tolerance_m`` from where the map
  puts the floor under the start is an ``AnchorMismatch`` before anything is uploaded.

Mission layout: seq 0 ``NAV_TAKEOFF`` (frame 6, at home), seq 1 ``DO_CHANGE_SPEED`` (frame 2),
seq 2.. one ``NAV_WAYPOINT`` per path waypoint (frame 6; param1 hold: ``takeoff_hold_s`` at the
start point, ``hold_s`` at the other fixed points; param2 acceptance radius from
``acceptance_radii``: the profile's at the fixed points, up to ``Profile.pass_radius_m`` at the
planner's intermediate waypoints where the map leaves room; param4 NaN), last
``NAV_LAND`` at the end point, its ``z`` the floor under the end point relative to home (or
``NAV_LOITER_UNLIM`` there).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from flight.errors import AnchorMismatch, MissionError
from flight.geo import GeoPoint, deg_to_e7, enu_to_geodetic, geodetic_to_enu
from flight.mission_items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    item_positions,
    items_to_json,
    make_item,
    normalize_items,
)
from flight.polyline import point_at, polyline_samples, segment_distances
from flight.profile import Profile
from flight.simplify import simplify_waypoints
from mapping.defaults import DEFAULT_SAFETY_DISTANCE_M, DEFAULT_UAV_RADIUS_M
from mapping.errors import MapError
from mapping.interface import CorridorMap
from planner.errors import PlanError
from planner.result import PlanResult, read_path_points


# ---- planned path ----------------------------------------------------------------------------
@dataclass
class PlannedPath:
    """Waypoints (N, 3) in the map ENU frame; ``fixed_index`` marks start, inspection points, end."""

    waypoints: np.ndarray
    fixed_index: list[int]
    name: str = "path"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 3 or len(w) < 2:
            raise MissionError(f"{self.name}: waypoints must be a list of at least 2 [x, y, z] points, got shape {w.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(w), axis=1))
        if bad.size:
            raise MissionError(f"{self.name}: waypoint {int(bad[0])} is not finite: {w[bad[0]].tolist()}")
        self.waypoints = w
        try:
            fi = [int(i) for i in self.fixed_index]
        except (TypeError, ValueError) as exc:
            raise MissionError(f"{self.name}: fixed_index must be a list of integers") from exc
        if any(i < 0 or i >= len(w) for i in fi):
            raise MissionError(f"{self.name}: fixed_index {fi} has entries outside 0..{len(w) - 1}")
        if any(b <= a for a, b in zip(fi, fi[1:], strict=False)):
            raise MissionError(f"{self.name}: fixed_index {fi} must be strictly increasing")
        self.fixed_index = fi

    @classmethod
    def from_json(cls, d: Any, name: str = "path.json") -> PlannedPath:
        """Read a ``corridor-path/1`` document (a dict or a ``PlanResult``) with the planner's one
        reader of it (``planner.result.read_path_points``: its rules, its messages), as a
        MissionError."""
        if isinstance(d, PlanResult):
            d = d.to_json()
        try:
            w, fi = read_path_points(d, name)
        except PlanError as exc:
            raise MissionError(str(exc)) from exc
        meta = {k: d[k] for k in ("map", "scene", "uav_radius", "safety_distance", "algorithm", "seed") if k in d}
        return cls(w, fi, name=str(d.get("scene") or d.get("map") or name), meta=meta)

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0, :]

    @property
    def end(self) -> np.ndarray:
        return self.waypoints[-1, :]

    def kind(self, i: int) -> str:
        """``start``, ``inspection``, ``end`` for fixed points, else ``waypoint``."""
        if i == 0:
            return "start"
        if i == len(self.waypoints) - 1 and i in self.fixed_index:
            return "end"
        return "inspection" if i in self.fixed_index else "waypoint"


def floor_below(m: CorridorMap, point: npt.ArrayLike) -> float:
    """Height of the floor under ``point`` (``CorridorMap.floor_below``: the top of the highest
    occupied voxel below it, the median over the 3 x 3 columns around it), as a MissionError
    when the map cannot tell (outside it, in an obstacle, no floor: then give ground_z)."""
    try:
        return m.floor_below(np.asarray(point, dtype=np.float64))
    except MapError as exc:
        raise MissionError(f"{exc}: give ground_z") from exc


def map_home(m: CorridorMap | None, plan_doc: dict[str, Any]) -> tuple[GeoPoint, GeoPoint] | tuple[None, None]:
    """(home, georeference) from a map's georeference: home is the floor under the plan's start
    point, projected from the map origin's lat/lon/alt; the georeference makes the mission
    fly the map's own projection (``build_mission(georeference=...)``). ``(None, None)`` when
    the map has none."""
    if m is None or m.georef is None:
        return None, None

    geo = GeoPoint(*m.georef)
    start = PlannedPath.from_json(plan_doc).start
    lat, lon, alt = enu_to_geodetic(geo, [float(start[0]), float(start[1]), floor_below(m, start)])
    return GeoPoint(float(lat), float(lon), float(alt)), geo


@dataclass
class Mission:
    """MAVLink mission of a planned path: ``items``, the ``home`` it was anchored to, the plan,
    home's position in the map frame (``home_map``), and which item flies which waypoint."""

    items: list[dict[str, Any]]
    home: GeoPoint
    plan: PlannedPath
    home_map: npt.NDArray[np.float64]
    waypoint_seq: list[int]
    takeoff_alt: float
    profile: Profile = field(default_factory=Profile)
    georeference: GeoPoint | None = None
    anchor: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.home_map = np.asarray(self.home_map, dtype=np.float64).reshape(3)
        if len(self.waypoint_seq) != len(self.plan.waypoints):
            raise MissionError(f"waypoint_seq has {len(self.waypoint_seq)} entries for {len(self.plan.waypoints)} waypoints")

    # frames -----------------------------------------------------------------------------------
    def map_to_local(self, p: npt.ArrayLike) -> np.ndarray:
        """Map ENU -> ENU relative to home."""
        a = np.asarray(p, dtype=np.float64)
        if self.georeference is None:
            return a - self.home_map
        lat, lon, alt = enu_to_geodetic(self.georeference, a)
        loc = geodetic_to_enu(self.home, lat, lon)
        loc[..., 2] = a[..., 2] - self.home_map[2]
        return loc

    def local_to_map(self, p: npt.ArrayLike, home: GeoPoint | None = None) -> np.ndarray:
        """ENU relative to ``home`` (default the mission's home) -> map ENU. A different home (PX4
        re-sets home at arming) shifts horizontally; heights stay relative to the floor."""
        a = np.array(p, dtype=np.float64)
        if home is not None and (home.lat, home.lon) != (self.home.lat, self.home.lon):
            shift = geodetic_to_enu(self.home, home.lat, home.lon)
            a[..., :2] += shift[:2]
        if self.georeference is None:
            return a + self.home_map
        lat, lon, _ = enu_to_geodetic(self.home, a)
        m = geodetic_to_enu(self.georeference, lat, lon)
        m[..., 2] = a[..., 2] + self.home_map[2]
        return m

    def planned_local(self, home: GeoPoint | None = None, origin: GeoPoint | None = None,
                      home_offset: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) the uploaded waypoints as the vehicle flies them, ENU relative to ``home`` (the
        home at arming; default the mission's). With ``origin`` and ``home_offset`` (home in the
        origin's local frame), lat/lon are projected around the origin instead, as PX4 does."""
        pts = item_positions(self.items, home or self.home, origin=origin, home_offset=home_offset)
        return np.array([pts[s] for s in self.waypoint_seq])

    def acceptance_radius(self) -> np.ndarray:
        return np.array([_accept(self.items[s], self.profile) for s in self.waypoint_seq])

    def hold(self) -> np.ndarray:
        return np.array([self.items[s]["param1"] if self.items[s]["command"] == MAV_CMD_NAV_WAYPOINT else 0.0
                         for s in self.waypoint_seq])

    @property
    def last_waypoint_seq(self) -> int:
        return self.waypoint_seq[-1]

    # json -------------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {"format": "corridor-mission/1", "items": items_to_json(self.items), "home": self.home.as_dict(),
                "home_map": self.home_map.tolist(), "waypoint_seq": list(self.waypoint_seq),
                "takeoff_alt": self.takeoff_alt, "profile": self.profile.to_json(),
                "georeference": self.georeference.as_dict() if self.georeference else None,
                "anchor": self.anchor,
                "plan": {"waypoints": self.plan.waypoints.tolist(), "fixed_index": self.plan.fixed_index,
                         "name": self.plan.name, "meta": self.plan.meta}}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Mission:
        try:
            plan = PlannedPath(d["plan"]["waypoints"], d["plan"]["fixed_index"], d["plan"].get("name", "path"),
                               d["plan"].get("meta", {}))
            return cls(normalize_items(d["items"]), GeoPoint.from_dict(d["home"]), plan, d["home_map"],
                       list(d["waypoint_seq"]), float(d["takeoff_alt"]), Profile.from_json(d.get("profile")),
                       GeoPoint.from_dict(d["georeference"]) if d.get("georeference") else None,
                       dict(d.get("anchor") or {}))
        except (KeyError, TypeError) as exc:
            raise MissionError(f"not a corridor mission document: missing {exc}") from exc


def _accept(item: dict[str, Any], profile: Profile) -> float:
    if item["command"] == MAV_CMD_NAV_WAYPOINT and item["param2"] > 0:
        return float(item["param2"])
    return float(profile.acceptance_radius_m)


def acceptance_radii(path: PlannedPath, profile: Profile, corridor_map: CorridorMap | None = None) -> np.ndarray:
    """Acceptance radius (param2) of every waypoint.

    PX4 switches to the next item as soon as the vehicle is inside the circle (several at once
    when they are closer together than the radius), so near a waypoint it flies roughly the
    chord from the point ``radius`` before it to the point ``radius`` after it; and when the
    vehicle misses a circle (tracking noise) it turns back for it, a multi-metre excursion
    (``zigzag_1p5_repeat``). So the fixed points (start, inspection points, end: they carry holds
    and must be reached) get ``acceptance_radius_m``, and the planner's intermediate waypoints,
    dense and gently turning, the largest radius up to ``pass_radius_m`` whose chord keeps the
    UAV radius plus ``clearance_margin_m`` off every obstacle (or as much as the plan had there)
    and stays within ``max_corner_cut_m`` of the planned path.
    ``min_acceptance_radius_m`` is the floor (also for tight fixed points). Without a map, or
    with ``min_acceptance_radius_m`` None, every waypoint gets ``acceptance_radius_m``."""
    n = len(path.waypoints)
    acc = profile.acceptance_radius_m
    radii = np.full(n, acc)
    if corridor_map is None or profile.min_acceptance_radius_m is None:
        return radii
    w = path.waypoints
    uav_r = float(path.meta.get("uav_radius") or DEFAULT_UAV_RADIUS_M)
    lo = profile.min_acceptance_radius_m
    fixed = sorted(int(i) for i in path.fixed_index)
    room = np.asarray(corridor_map.clearance(w, method="linear"), dtype=np.float64) - uav_r
    radii[fixed] = np.clip(room[fixed], lo, acc)
    hi = max(profile.pass_radius_m if profile.pass_radius_m is not None else acc, acc)
    if hi <= lo or n < 3:
        return radii
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    s_w = np.concatenate([[0.0], np.cumsum(seg)])
    candidates = np.unique(np.clip(np.linspace(hi, lo, 8), lo, hi))[::-1]
    for i in range(n):
        if i in fixed:
            continue
        k = int(np.searchsorted(fixed, i))
        s_lo, s_hi = s_w[fixed[k - 1]], s_w[fixed[k]]  # the chord never reaches past a fixed point
        radii[i] = lo
        for r in candidates:
            a_s, b_s = max(s_w[i] - r, s_lo), min(s_w[i] + r, s_hi)
            a, b = point_at(w, s_w, a_s), point_at(w, s_w, b_s)
            m = max(int(np.ceil(np.linalg.norm(b - a) / 0.05)), 1)
            chord = a + (b - a) * (np.arange(m + 1) / m)[:, None]
            j0, j1 = int(np.searchsorted(s_w, a_s, "right")) - 1, int(np.searchsorted(s_w, b_s, "left"))
            poly = w[max(j0, 0):min(j1, n - 1) + 1]
            span = np.concatenate([a[None], poly, b[None]])
            if np.min(corridor_map.clearance(chord, method="linear")) < _clearance_to_keep(corridor_map, span, uav_r, profile):
                continue
            if segment_distances(chord, poly[:-1], poly[1:]).min(axis=1).max() > profile.max_corner_cut_m:
                continue
            radii[i] = r
            break
    return radii


def segment_speeds(path: PlannedPath, profile: Profile, corridor_map: CorridorMap | None = None) -> np.ndarray:
    """Cruise speed of every segment (waypoint i to i + 1): ``profile.tight_speed_m_s`` where the
    planned segment passes closer to obstacles than the UAV radius + ``tight_clearance_m``, the
    cruise speed elsewhere. PX4 SIH's worst tracking errors come where it brakes into a hold or
    turns; in scene 3's 1.2 m gaps at 1 m/s the flown track came 0.11 m from a wall (0.29 m at
    0.5 m/s, same plan), while straight open sections track as well at cruise speed."""
    n = len(path.waypoints) - 1
    speeds = np.full(max(n, 0), profile.cruise_speed_m_s)
    if corridor_map is None or profile.tight_speed_m_s is None or n < 1:
        return speeds
    uav_r = float(path.meta.get("uav_radius") or DEFAULT_UAV_RADIUS_M)
    for i in range(n):
        c = float(np.min(corridor_map.clearance(polyline_samples(path.waypoints[i:i + 2]), method="linear")))
        if c < uav_r + profile.tight_clearance_m:
            speeds[i] = min(profile.tight_speed_m_s, profile.cruise_speed_m_s)
    return speeds


def _clearance_to_keep(corridor_map: CorridorMap, span: np.ndarray, uav_r: float, profile: Profile) -> float:
    """The clearance a chord PX4 flies instead of the planned ``span`` must keep: the UAV radius
    plus ``profile.clearance_margin_m`` (PX4's tracking error comes on top of the chord), but
    never more than the plan itself had along the span (a chord cannot be asked to do better
    than the path it replaces)."""
    planned = float(np.min(corridor_map.clearance(polyline_samples(span), method="linear")))
    return max(uav_r, min(planned, uav_r + profile.clearance_margin_m)) - 1e-3


def build_mission(plan: Any, profile: Profile | None = None, home: GeoPoint | dict[str, Any] | None = None, *,
                  corridor_map: CorridorMap | None = None, ground_z: float | None = None, georeference: GeoPoint | dict[str, Any] | None = None,
                  anchor_tolerance_m: float = 1.0, flat_ground: bool = False) -> Mission:
    """Planned path (``path.json`` dict, ``PlanResult`` or ``PlannedPath``) -> ``Mission``.

    ``home``: the vehicle's reported home (lat, lon, alt AMSL). ``corridor_map`` (a ``mapping.Map``) gives
    the floor under the start; else ``ground_z`` (map z of the floor); else the floor is taken
    ``profile.takeoff_alt_m`` below the start. ``georeference``: lat/lon/alt of the map origin, to
    fly the map's own georeference (home must then be within ``anchor_tolerance_m`` of the floor
    under the start point, horizontally and vertically).

    ``flat_ground``: the vehicle's ground is a plane at its home altitude (PX4 SIH, the built-in
    vehicle): home is then anchored on the lowest floor under the route (see ``anchor_floor``),
    so that no item lies below the vehicle's ground. ``profile.simplify_tolerance_m`` drops
    waypoints where the path is straight (``flight.simplify``)."""
    profile = profile or Profile()
    path = plan if isinstance(plan, PlannedPath) else PlannedPath.from_json(plan)
    path = simplified_path(path, profile, corridor_map)
    if home is None:
        raise MissionError("no home position: the vehicle must report one before the mission can be anchored")
    home = home if isinstance(home, GeoPoint) else GeoPoint.from_dict(home)
    geo = None if georeference is None else (georeference if isinstance(georeference, GeoPoint) else GeoPoint.from_dict(georeference))
    start = path.start
    if ground_z is not None:
        start_floor_z = float(ground_z)
    elif corridor_map is not None:
        start_floor_z = floor_below(corridor_map, start)
    elif profile.takeoff_alt_m is not None:
        start_floor_z = float(start[2] - profile.takeoff_alt_m)
    else:
        raise MissionError("cannot tell where the floor under the start point is: give the map, ground_z or profile.takeoff_alt_m")
    start_height = float(start[2] - start_floor_z)
    if start_height < 0.3:
        raise MissionError(f"the start point is {start_height:.2f} m above the floor (z {start_floor_z:.2f}); need at least 0.3 m to take off")
    floor_z, anchor = anchor_floor(path, start_floor_z, corridor_map, flat_ground)
    takeoff_alt = float(start[2] - floor_z)
    if profile.takeoff_alt_m is not None and floor_z == start_floor_z:
        takeoff_alt = float(profile.takeoff_alt_m)
    home_map = np.array([start[0], start[1], floor_z])

    if geo is None:
        lat, lon, _ = enu_to_geodetic(home, path.waypoints - home_map)
    else:
        lat, lon, _ = enu_to_geodetic(geo, path.waypoints)
        exp_lat, exp_lon, exp_alt = enu_to_geodetic(geo, home_map)
        d = geodetic_to_enu(GeoPoint(float(exp_lat), float(exp_lon), float(exp_alt)), home.lat, home.lon, home.alt)
        dh, dv = float(np.hypot(d[0], d[1])), float(d[2])
        if dh > anchor_tolerance_m or abs(dv) > anchor_tolerance_m:
            raise AnchorMismatch(
                f"vehicle home ({home.lat:.7f}, {home.lon:.7f}, {home.alt:.2f} m) is {dh:.2f} m horizontally and "
                f"{dv:+.2f} m vertically from the floor under the start point in the map's georeference "
                f"({float(exp_lat):.7f}, {float(exp_lon):.7f}, {float(exp_alt):.2f} m); tolerance {anchor_tolerance_m} m. "
                "Move the vehicle to the start point or fly without the fixed georeference.")
    rel_alt = path.waypoints[:, 2] - floor_z
    if flat_ground and float(rel_alt.min()) < MIN_HEIGHT_ABOVE_FLAT_GROUND_M:
        i = int(np.argmin(rel_alt))
        raise MissionError(f"waypoint {i} ({path.waypoints[i].round(2).tolist()}) is {rel_alt[i]:.2f} m above the "
                           f"simulator's flat ground at home altitude; it needs {MIN_HEIGHT_ABOVE_FLAT_GROUND_M} m")
    radii = acceptance_radii(path, profile, corridor_map)

    nan = float("nan")
    items = [make_item(0, MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, deg_to_e7(home.lat), deg_to_e7(home.lon),
                       takeoff_alt, param4=nan, current=1),
             make_item(1, MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, param1=1.0, param2=profile.cruise_speed_m_s, param3=-1.0)]
    seqs = []
    speeds = segment_speeds(path, profile, corridor_map)
    current_speed = profile.cruise_speed_m_s
    for i in range(len(path.waypoints)):
        kind = path.kind(i)
        hold = profile.takeoff_hold_s if kind == "start" else (profile.hold_s if kind in ("inspection", "end") else 0.0)
        seqs.append(len(items))
        items.append(make_item(len(items), MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, deg_to_e7(lat[i]),
                               deg_to_e7(lon[i]), float(rel_alt[i]), param1=hold, param2=round(float(radii[i]), 3),
                               param4=nan))
        if i < len(speeds) and speeds[i] != current_speed:   # applies from this waypoint to the next
            current_speed = float(speeds[i])
            items.append(make_item(len(items), MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, param1=1.0,
                                   param2=current_speed, param3=-1.0))
    if profile.final_action == "land":
        # z: the floor under the end point relative to home (PX4 ignores it and lands on its
        # land detector; a vehicle without terrain data takes it as the ground there)
        land_z = 0.0
        if corridor_map is not None:
            try:
                land_z = floor_below(corridor_map, path.end) - floor_z
            except MissionError:
                land_z = 0.0
        items.append(make_item(len(items), MAV_CMD_NAV_LAND, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, deg_to_e7(lat[-1]),
                               deg_to_e7(lon[-1]), float(land_z), param4=nan))
    else:
        items.append(make_item(len(items), MAV_CMD_NAV_LOITER_UNLIM, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, deg_to_e7(lat[-1]),
                               deg_to_e7(lon[-1]), float(rel_alt[-1]), param4=nan))
    return Mission(items, home, path, home_map, seqs, takeoff_alt, profile, geo, anchor)


#: a flat-ground simulator's vehicle sits on its ground below this height: no item may be lower
MIN_HEIGHT_ABOVE_FLAT_GROUND_M = 0.3


def anchor_floor(path: PlannedPath, start_floor_z: float, corridor_map: CorridorMap | None, flat_ground: bool) -> tuple[float, dict[str, Any]]:
    """The map height of the vehicle's home and a record of why (the report shows it).

    A real vehicle stands on the floor under the start point, and so does its home. A simulator
    whose ground is a flat plane at the home altitude (PX4 SIH, the built-in vehicle) cannot fly
    below that plane: scene 1's corridor descends 3 m below its start, and a vehicle anchored on
    the start's floor sits on its "ground" there and never reaches the item. So for such a
    vehicle home goes on the lowest floor under the route, and the takeoff climbs from there to
    the start point; the part of that climb below the start's own floor passes through what the
    map says is the floor slab (virtual, and left out of the clearance check)."""
    record: dict[str, Any] = {"mode": "start-floor", "start_floor_z": float(start_floor_z),
                              "home_z": float(start_floor_z), "note": "home is the floor under the start point"}
    if not flat_ground:
        return float(start_floor_z), record
    floors = [start_floor_z]
    if corridor_map is not None:
        for w in path.waypoints:
            try:
                floors.append(floor_below(corridor_map, w))
            except MissionError:
                pass
    lowest = float(min(floors))
    if lowest >= start_floor_z - 1e-6:
        record["note"] += " (also the lowest floor under the route)"
        return float(start_floor_z), record
    record.update(mode="lowest-floor", home_z=lowest,
                  note=f"the vehicle's ground is flat at its home altitude (simulator without terrain): home is "
                       f"on the lowest floor under the route (z {lowest:.2f}), {start_floor_z - lowest:.2f} m below "
                       f"the start's floor (z {start_floor_z:.2f}); the takeoff climbs {path.start[2] - lowest:.2f} m "
                       "to the start point, and clearance is counted once the climb is above the start's floor")
    return lowest, record


def simplified_path(path: PlannedPath, profile: Profile, corridor_map: CorridorMap | None = None) -> PlannedPath:
    """``path`` with the waypoints dropped where it is straight (``profile.simplify_tolerance_m``;
    None keeps every waypoint); ``meta["simplified"]`` says how many and by how much."""
    tol = profile.simplify_tolerance_m
    if tol is None or len(path.waypoints) < 3 or path.meta.get("simplified"):
        return path

    safety = float(path.meta.get("safety_distance") or DEFAULT_SAFETY_DISTANCE_M)
    w, fixed, kept = simplify_waypoints(path.waypoints, path.fixed_index, tol, corridor_map=corridor_map, safety_distance=safety)
    meta = {**path.meta, "simplified": {"tolerance_m": tol, "waypoints_before": len(path.waypoints),
                                        "waypoints_after": len(w), "kept_index": kept}}
    return PlannedPath(w, fixed, name=path.name, meta=meta)


def mission_from_items(items: Any, home: GeoPoint | dict[str, Any], profile: Profile | None = None, name: str = "mission",
                       altitude_acceptance_m: float | None = 0.8) -> Mission:
    """A ``Mission`` for items flown by someone else (e.g. PX4's ``mission_items.json``). The map
    frame is then home's local ENU frame; the planned path is the takeoff point followed by every
    ``NAV_WAYPOINT``, and every waypoint counts as a fixed point. Cruise speed and acceptance
    radius come from the items; the vertical acceptance is ``altitude_acceptance_m`` (default
    PX4's stock ``NAV_MC_ALT_RAD`` 0.8 m, as the vehicle's own setting is not in the items)."""
    items = normalize_items(items, name)
    home = home if isinstance(home, GeoPoint) else GeoPoint.from_dict(home)
    profile = profile or Profile()
    pos = item_positions(items, home)
    takeoff = [it for it in items if it["command"] == MAV_CMD_NAV_TAKEOFF]
    wps = [it for it in items if it["command"] == MAV_CMD_NAV_WAYPOINT]
    if not wps:
        raise MissionError(f"{name}: no NAV_WAYPOINT items")
    seqs = ([takeoff[0]["seq"]] if takeoff else []) + [it["seq"] for it in wps]
    pts = np.array([pos[s] for s in seqs])
    plan = PlannedPath(pts, list(range(len(pts))), name=name, meta={"from": "mission items"})
    takeoff_alt = float(takeoff[0]["z"]) if takeoff else float(pts[0, 2])
    speeds = [it["param2"] for it in items if it["command"] == MAV_CMD_DO_CHANGE_SPEED and it["param2"] > 0]
    radii = [it["param2"] for it in wps if it["param2"] > 0]
    try:
        prof = profile.with_changes(cruise_speed_m_s=speeds[0] if speeds else None,
                                    acceptance_radius_m=max(radii) if radii else None,
                                    takeoff_alt_m=takeoff_alt if takeoff_alt > 0.3 else None,
                                    altitude_acceptance_m=altitude_acceptance_m)
    except MissionError:
        prof = profile
    return Mission(items, home, plan, np.zeros(3), seqs, takeoff_alt, prof, None)
