"""Replay: recompute the tracking report of a recorded flight from its ``.tlog`` and the plan it
flew, and check it against thresholds, so CI can check recorded flights without a simulator.

The plan may be a ``path.json`` (corridor-path/1: anchored at the home the vehicle reported
before arming, the floor taken from the scene's map), a corridor mission document, a
QGroundControl ``.plan``, or the PX4 recordings' ``mission_items.json`` / ``mission.json``
(the planned path is then the mission items). When the tlog holds the uploaded mission
(MISSION_ITEM_INT exchange), those are the items the report measures against; a tlog mission
that does not match the plan is an error, not a silent mismatch.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flight.errors import FlightError, FlightFileError, MissionError
from flight.files import import_plan
from flight.geo import GeoPoint
from flight.mission import Mission, build_mission, mission_from_items
from flight.mission_items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    item_positions,
    make_item,
    normalize_items,
)
from flight.plan_map import plan_map
from flight.profile import Profile
from flight.report import TrackingAnalysis, analyse
from flight.report_picture import save_report_png
from flight.tlog import TlogFlight, read_tlog
from flight.truth import read_ulog_truth
from mapping.interface import CorridorMap


@dataclass
class ReplayResult:
    report: dict[str, Any]
    passed: bool
    failures: list[str]
    analysis: TrackingAnalysis
    flight: TlogFlight
    mission: Mission
    files: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _load_json(path: Path) -> dict[str, Any] | list[Any]:
    try:
        doc: dict[str, Any] | list[Any] = json.loads(path.read_text())  # the callers check which
        return doc
    except OSError as exc:
        raise FlightFileError(f"cannot read plan {path}: {exc}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FlightFileError(f"{path}: not JSON ({exc})") from exc


def _resolve_map(ref: CorridorMap | str | Path | None, plan_doc: dict[str, Any] | None, base_dir: Path | None = None) -> CorridorMap | None:
    """The plan's map (``flight.plan_map.plan_map``)."""
    return plan_map(ref, plan_doc, base_dir)


def _known_home(home: GeoPoint | None) -> GeoPoint:
    if home is None:
        raise FlightError("the tlog has no HOME_POSITION and the plan gives no home: cannot anchor the mission")
    return home


def _items_from_mission_json(doc: dict[str, Any], name: str) -> list[dict[str, Any]]:
    """The PX4 recordings' ``mission.json`` -> items (takeoff, speed, waypoints)."""
    home = GeoPoint.from_dict(doc["home"])
    items = [make_item(0, MAV_CMD_NAV_TAKEOFF, 6, round(home.lat * 1e7), round(home.lon * 1e7),
                       float(doc.get("takeoff_alt_m", 2.5)), param4=float("nan"), current=1),
             make_item(1, MAV_CMD_DO_CHANGE_SPEED, 2, param1=1.0, param2=float(doc.get("cruise_speed_m_s", 1.0)), param3=-1.0)]
    for n, w in enumerate(doc["waypoints"]):
        try:
            items.append(make_item(len(items), MAV_CMD_NAV_WAYPOINT, 6, round(float(w["lat_deg"]) * 1e7),
                                   round(float(w["lon_deg"]) * 1e7), float(w.get("rel_alt_m", w.get("up_m"))),
                                   param1=float(w.get("hold_s", 0.0)), param2=float(w.get("acceptance_radius_m", 0.0)),
                                   param4=float("nan")))
        except (KeyError, TypeError, ValueError) as exc:
            raise FlightFileError(f"{name}: waypoint {n} lacks lat_deg/lon_deg/rel_alt_m ({exc})") from exc
    return items


def load_mission_for_replay(plan: str | Path | dict[str, Any], flight: TlogFlight, *, corridor_map: CorridorMap | str | Path | None = None,
                            profile: Profile | None = None) -> tuple[Mission, CorridorMap | None, list[str]]:
    """(mission, map, notes) for replaying ``flight`` against ``plan``."""
    notes: list[str] = []
    name = "plan"
    if isinstance(plan, (str, Path)):
        p = Path(plan)
        name = f"{p.parent.name}/{p.name}" if p.parent.name else p.name
        if p.suffix == ".plan":

            mf = import_plan(p)
            plan_home = _known_home(mf.home or flight.home_before_arming or flight.track.home)
            return mission_from_items(mf.items, plan_home, profile, name=p.stem), _resolve_map(corridor_map, None), notes
        doc = _load_json(p)
        sibling = p.with_name("mission_items.json")
    else:
        doc, sibling = plan, None
    home_rec = flight.home_before_arming or flight.track.home
    if home_rec is None and not (isinstance(doc, dict) and "home" in doc):
        raise FlightError("the tlog has no HOME_POSITION and the plan gives no home: cannot anchor the mission")

    if isinstance(doc, dict) and str(doc.get("format", "")).startswith("corridor-mission/"):
        return Mission.from_json(doc), _resolve_map(corridor_map, doc.get("plan", {}).get("meta")), notes
    if isinstance(doc, list) or (isinstance(doc, dict) and "items" in doc and "waypoints" not in doc):
        items = normalize_items(doc, name)
        home: GeoPoint | None = home_rec
        mj = p.with_name("mission.json") if isinstance(plan, (str, Path)) else None
        if mj is not None and mj.is_file():
            mdoc = _load_json(mj)
            if not isinstance(mdoc, dict) or "home" not in mdoc:
                raise FlightFileError(f"{mj.name}: no 'home' object")
            home = GeoPoint.from_dict(mdoc["home"])
            notes.append("home from mission.json next to the items (the home the items were projected around)")
        return mission_from_items(items, _known_home(home), profile, name=name), _resolve_map(corridor_map, None), notes
    if isinstance(doc, dict) and "waypoints" in doc and "home" in doc and doc["waypoints"] and \
            isinstance(doc["waypoints"][0], dict):
        if sibling is not None and sibling.is_file():
            items = normalize_items(_load_json(sibling), sibling.name)
            notes.append(f"items from {sibling.name} next to {name}")
        else:
            items = _items_from_mission_json(doc, name)
        return mission_from_items(items, GeoPoint.from_dict(doc["home"]), profile, name=doc.get("name", name)), \
            _resolve_map(corridor_map, None), notes
    if isinstance(doc, dict) and "waypoints" in doc:
        m = _resolve_map(corridor_map, doc, Path(plan).parent if isinstance(plan, (str, Path)) else None)
        if m is None:
            notes.append("no map for the plan: floor under the start assumed at the start's height minus the takeoff altitude")
        prof = profile or Profile()
        if m is None and prof.takeoff_alt_m is None:
            raise FlightError(f"{name}: the plan's map ({doc.get('scene') or doc.get('map')!r}) is not available; "
                              "give --map SCENE|FILE so the floor under the start point is known")
        logged, source = flight.items, "the tlog's mission upload"
        if not logged and sibling is not None and sibling.is_file():
            # a flight folder written by `corridor fly` keeps the uploaded items next to path.json
            logged, source = normalize_items(_load_json(sibling), sibling.name), sibling.name
        flown_home = _known_home(home_rec)
        mission = _mission_as_flown(doc, prof, flown_home, m, logged)
        if logged:
            _check_same_mission(mission, logged, flown_home)
            mission.items = logged
            notes.append(f"items from {source}")
        else:
            notes.append("items rebuilt from the plan with the given (or default) profile")
        return mission, m, notes
    raise FlightFileError(f"{name}: not a plan this tool knows (path.json, mission_items.json, mission.json, .plan)")


def _mission_as_flown(doc: dict[str, Any], prof: Profile, home: GeoPoint, m: CorridorMap | None,
                      logged: list[dict[str, Any]] | None) -> Mission:
    """The plan's mission as it was built for the flight: the flight may have been anchored for a
    flat-ground simulator, and recorded before the straight-path simplification and the slow
    segments existed, so the variant whose items match the logged upload is the one flown (the
    profile's own first)."""
    variants = [(prof, False), (prof, True)]
    # the mission layout before simplification and slow segments (flights recorded before them)
    other = prof.model_copy(update={"simplify_tolerance_m": None, "tight_speed_m_s": None})
    variants += [(other, False), (other, True)]
    built = []
    for p, flat in variants:
        try:
            mission = build_mission(doc, p, home, corridor_map=m, flat_ground=flat)
        except MissionError:
            continue
        if not logged:
            return mission
        try:
            _check_same_mission(mission, logged, home)
            return mission
        except MissionError:
            built.append(mission)
    # none matches: the closest one (same item count) makes the mismatch error say where
    same_count = [b for b in built if logged and len(b.items) == len(logged)]
    return (same_count or built or [build_mission(doc, prof, home, corridor_map=m)])[0]


def _check_same_mission(mission: Mission, logged: list[dict[str, Any]], home: GeoPoint, tol_m: float = 0.5) -> None:
    if len(logged) != len(mission.items):
        raise MissionError(f"the tlog's uploaded mission has {len(logged)} items but the plan gives {len(mission.items)}: "
                           "is this the plan that was flown?")
    a, b = item_positions(mission.items, home), item_positions(logged, home)
    for s, pa in a.items():
        # 3-D: a mission anchored on another floor (flat-ground simulators) differs only in height
        if s not in b or np.linalg.norm(pa - b[s]) > tol_m:
            raise MissionError(f"the tlog's mission item {s} is not where the plan puts it "
                               f"(off by {np.linalg.norm(pa - b.get(s, pa + 1e9)):.2f} m): is this the plan that was flown?")


@dataclass(frozen=True)
class Thresholds:
    """What a replay checks (CI's pass / fail): max and RMS cross-track error (3-D, metres), max
    horizontal cross-track, the flown clearance's minimum (None: the plan's UAV radius) and that
    every inspection point was reached. None: not checked."""

    max_xte: float | None = None
    max_xte_rms: float | None = None
    max_xte_horizontal: float | None = None
    min_clearance: float | None = None
    require_reached: bool = True


def check_report(rep: dict[str, Any], th: Thresholds) -> list[str]:
    """Threshold failures, each saying where."""
    max_xte, max_xte_rms, max_xte_horizontal = th.max_xte, th.max_xte_rms, th.max_xte_horizontal
    min_clearance, require_reached = th.min_clearance, th.require_reached
    out = []
    w = rep["worst"]
    where = (f"at t={w['t_s']:.1f} s on leg {w['leg']} ({w['leg_name']}, mission seq {w['mission_seq']}), "
             f"position ({', '.join(f'{v:.2f}' for v in w['position_map'])})")
    ct = rep["cross_track"]
    if max_xte is not None and ct["max_m"] > max_xte:
        out.append(f"max cross-track error {ct['max_m']:.2f} m exceeds {max_xte} m {where}")
    if max_xte_horizontal is not None and ct["horizontal"]["max_m"] > max_xte_horizontal:
        out.append(f"max horizontal cross-track error {ct['horizontal']['max_m']:.2f} m exceeds {max_xte_horizontal} m")
    if max_xte_rms is not None and ct["rms_m"] > max_xte_rms:
        out.append(f"RMS cross-track error {ct['rms_m']:.2f} m exceeds {max_xte_rms} m")
    if require_reached and rep["inspection_points_missed"]:
        for i in rep["inspection_points_missed"]:
            r = rep["waypoints"][i]
            out.append(f"{r['kind']} point {i} (seq {r['seq']}) not reached within {r['acceptance_radius_m']} m: closest "
                       f"{r['closest_horizontal_m']:.2f} m horizontally at t={r['t_closest_s']:.1f} s")
    cl = rep.get("clearance")
    limit = min_clearance if min_clearance is not None else (cl or {}).get("uav_radius_m")
    if cl is not None and limit is not None and cl["min_m"] <= limit:
        out.append(f"flown track came within {cl['min_m']:.2f} m of an obstacle (limit {limit} m) at t={cl['t_s']:.1f} s, "
                   f"position ({', '.join(f'{v:.2f}' for v in cl['position_map'])})")
    if not rep["window"]["last_waypoint_reached"]:
        out.append("the last waypoint was never reported reached (mission incomplete)")
    return out


def replay_tlog(tlog: str | Path, plan: str | Path | dict[str, Any], *, corridor_map: CorridorMap | str | Path | None = None,
                profile: Profile | None = None, thresholds: Thresholds | None = None, uav_radius: float | None = None,
                mode: str = "progress", out_dir: str | Path | None = None,
                ulog: str | Path | None = None) -> ReplayResult:
    """Recompute the report of a recorded flight and check ``thresholds`` (``check_report``).
    ``ulog``: the flight's PX4 ULog (``px4.ulg`` beside the tlog of a PX4 SITL flight), whose
    estimate and truth give the estimator error as ``corridor fly`` reported it."""
    flight = read_tlog(tlog)
    mission, m, notes = load_mission_for_replay(plan, flight, corridor_map=corridor_map, profile=profile)
    if not flight.items:  # phases depend on which item is the last waypoint
        flight = flight.with_mission(mission.items)
    analysis = analyse(flight.track, mission, corridor_map=m, uav_radius=uav_radius, mode=mode,
                       ulog_truth=read_ulog_truth(ulog, flight.arm_boot_ms))
    rep = analysis.report
    rep["source"] = {"tlog": str(tlog), "ulog": str(ulog) if ulog is not None else None, "plan": str(plan) if not isinstance(plan, dict) else "(dict)", "notes": notes}
    th = thresholds or Thresholds()
    failures = check_report(rep, th)
    rep["thresholds"] = {"max_xte_m": th.max_xte, "max_xte_rms_m": th.max_xte_rms,
                         "max_xte_horizontal_m": th.max_xte_horizontal, "min_clearance_m": th.min_clearance,
                         "require_reached": th.require_reached}
    rep["passed"] = not failures
    rep["failures"] = failures
    files = {}
    if out_dir is not None:
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        (d / "report.json").write_text(json.dumps(rep, indent=1))
        flight.track.to_csv(d / "track.csv")
        save_report_png(analysis, d / "report.png", corridor_map=m, threshold_m=th.max_xte)
        files = {"report": str(d / "report.json"), "track": str(d / "track.csv"), "png": str(d / "report.png")}
    return ReplayResult(rep, not failures, failures, analysis, flight, mission, files, notes)
