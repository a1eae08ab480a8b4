"""``fly_plan``: a planned path (``path.json``) -> the vehicle (built-in, a fresh PX4 SITL, or a
URL) -> mission anchored at its home -> fly it -> the tracking report, with every file an
operator wants in ``out_dir``: ``report.json``, ``track.csv``, ``flight.tlog``,
``mission.plan``, ``mission_items.json``, ``report.png`` (and ``px4.log`` / ``px4.ulg`` from a
PX4 SITL started here).

A flight that ends early (stopped by the operator, stalled, link lost, time limit) still gets its
report of what was flown (``report["completed"]`` False, ``report["end"]`` says why); a stop is
a normal end (``report["aborted"]``), the other ends raise their ``FlightError`` after the
report is written, with ``exc.report`` set.
"""
from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from flight.clearance_gate import Accept, ClearanceCheck, check_clearance, require_accepted
from flight.client import FlightResult, StopEvent, Timeouts, fly_mission
from flight.errors import FlightError, FlightStalled, LocalisationLost
from flight.files import export_plan
from flight.geo import GeoPoint
from flight.identity import VehicleIdentity
from flight.mission import Mission, PlannedPath, build_mission
from flight.mission_items import items_to_json
from flight.odometry import FeedProcess
from flight.odometry_model import OdometryErrorModel
from flight.plan_map import plan_map
from flight.profile import Profile
from flight.report import analyse
from flight.report_picture import save_report_png
from flight.tlog import read_tlog
from flight.track import Track
from flight.truth import read_ulog_truth
from flight.vehicles import Vehicle, VehicleSpec, open_vehicle
from mapping.defaults import DEFAULT_UAV_RADIUS_M
from mapping.interface import CorridorMap
from mapping.jsonable import json_safe

#: the targets of a corridor flight on PX4 SITL (issue figures): max and RMS cross-track
TARGET_MAX_XTE_M = 0.6
TARGET_RMS_XTE_M = 0.3


def flight_timeout(mission: Mission, profile: Profile) -> float:
    """A generous vehicle-time limit: 4x the path at cruise speed, plus holds, takeoff, landing."""
    w = mission.plan.waypoints
    length = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())
    holds = float(sum(it["param1"] for it in mission.items if it["command"] == 16 and math.isfinite(it["param1"])))
    return 120.0 + 4.0 * length / max(profile.cruise_speed_m_s, 0.1) + 2.0 * holds + 10.0 * mission.takeoff_alt


def _recorded_track(tlog: Path, mission: Mission, live: Track) -> tuple[Track, str, float | None]:
    """The track the report is built from: the one in the flight's own ``.tlog`` (every
    position message in stream order, each with the MISSION_CURRENT before it), so that
    ``corridor fly`` and ``corridor replay`` of the same flight give the same report. The
    live MAVSDK track is the fallback when the log cannot be read or holds fewer samples. The
    third value is the arming time on PX4's clock (boot seconds; None for the live track)."""

    try:
        flown = read_tlog(tlog, items=mission.items)
    except (FlightError, OSError, ValueError) as exc:
        return live, f"live telemetry (tlog unreadable: {exc})", None
    if len(flown.track) < len(live):
        return live, f"live telemetry (the tlog has {len(flown.track)} samples, the link {len(live)})", None
    return flown.track, "tlog", flown.arm_boot_ms / 1000.0


def targets(rep: dict[str, Any]) -> dict[str, Any]:
    """Which of a corridor flight's targets the report meets."""
    ct, clear = rep["cross_track"], rep.get("clearance") or {}
    t = {"completed": bool(rep.get("completed", True)),
         "inspection_points_reached": bool(rep["inspection_points_reached"]),
         "max_xte_m": ct["max_m"], "max_xte_limit_m": TARGET_MAX_XTE_M,
         "max_xte_ok": ct["max_m"] is not None and ct["max_m"] <= TARGET_MAX_XTE_M,
         "rms_xte_m": ct["rms_m"], "rms_xte_limit_m": TARGET_RMS_XTE_M,
         "rms_xte_ok": ct["rms_m"] is not None and ct["rms_m"] <= TARGET_RMS_XTE_M,
         "clearance_ok": clear.get("ok")}
    t["all_met"] = bool(t["completed"] and t["inspection_points_reached"] and t["max_xte_ok"] and t["rms_xte_ok"]
                        and t["clearance_ok"] is not False)
    return t


def plan_warnings(check: ClearanceCheck | None) -> list[str]:
    """The places the operator accepted below UAV radius + tracking margin (the plan's own
    clearance figures, ``planner.safety``): the flown track may come within the UAV radius there."""
    if check is None or not check.accepted:
        return []
    return [f"flown with {len(check.accepted)} accepted place(s) closer to obstacles than UAV radius + tracking "
            f"margin = {check.required_m:.2f} m (plan's lowest clearance {check.min_clearance_m:.2f} m); the flown "
            f"track may come within the UAV radius there: " + "; ".join(check.describe(check.accepted))]


def clearance_check(path: PlannedPath, plan: dict[str, Any], corridor_map: CorridorMap | None, profile: Profile, accept: Accept,
                    odometry: OdometryErrorModel | None = None) -> ClearanceCheck | None:
    """The plan's low-clearance places on ``corridor_map`` (None without a map: nothing to check against);
    ``odometry``: a GPS-denied flight's error model (None with GPS)."""
    if corridor_map is None:
        return None
    r = float(plan.get("uav_radius") or path.meta.get("uav_radius") or DEFAULT_UAV_RADIUS_M)
    return check_clearance(corridor_map, path.waypoints, path.waypoints[path.fixed_index], r, profile, accept, odometry)


def fly_plan(plan: dict[str, Any], vehicle_spec: VehicleSpec, profile: Profile | None, out_dir: str | Path,
             progress: Callable[[dict[str, Any]], None] | None = None, corridor_map: CorridorMap | None = None, *,
             timeouts: Timeouts | None = None, max_flight_s: float | None = None, stop_event: StopEvent | None = None,
             accept_places: Accept = ()) -> dict[str, Any]:
    """Fly ``plan`` on the vehicle of ``vehicle_spec`` (``flight.vehicles.VehicleSpec``) and
    return the tracking report (a dict; also written to ``out_dir``).

    ``stop_event`` (``is_set()``): land now and end with the partial report. ``max_flight_s``
    caps ``flight_timeout``. With a map, a plan that keeps less than UAV radius +
    ``profile.tracking_margin_m`` (+ the drift margin of a GPS-denied flight's error model) from
    obstacles at a place whose segment is not in ``accept_places`` raises ``LowClearanceRefused``
    before any vehicle is opened (``flight.clearance_gate``). A GPS-denied flight whose feed is
    lost lands the vehicle and ends with ``LocalisationLost``."""
    profile = profile or Profile()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = PlannedPath.from_json(plan)
    if corridor_map is None:
        corridor_map = plan_map(None, plan if isinstance(plan, dict) else {})
    check = clearance_check(path, plan if isinstance(plan, dict) else {}, corridor_map, profile, accept_places,
                            vehicle_spec.error_model())
    if check is not None:
        require_accepted(check)
    note = progress or (lambda _ev: None)
    holder: dict[str, Mission] = {}
    with open_vehicle(vehicle_spec) as vehicle:
        note({"event": "vehicle", "url": vehicle.url, "kind": vehicle.kind, "builtin": vehicle.kind == "builtin",
              "speedup": vehicle_spec.speedup, "noise": vehicle_spec.noise, "description": vehicle.description})

        def make_mission(home: GeoPoint, identity: VehicleIdentity) -> Mission:
            flat, why = ground_of(vehicle, identity)
            holder["mission"] = build_mission(path, profile, home, corridor_map=corridor_map, flat_ground=flat)
            holder["mission"].anchor["ground"] = {"flat_ground": flat, "why": why}
            return holder["mission"]

        # the limit needs the mission, which needs the home: estimate with a provisional home
        limit = flight_timeout(build_mission(path, profile, GeoPoint(0.0, 0.0, 0.0), corridor_map=corridor_map,
                                             flat_ground=bool(vehicle.flat_ground)), profile)
        to = timeouts or Timeouts(flight=limit if max_flight_s is None else min(limit, float(max_flight_s)))
        tlog = out / "flight.tlog"
        failure: FlightError | None = None
        try:
            res = fly_mission(make_mission, vehicle.url, params=profile.px4_params(), tlog_path=tlog, timeouts=to,
                              progress=note, stop_event=stop_event, stall_s=profile.stall_s, require_gps=vehicle_spec.gps != "off")
        except FlightError as exc:
            if "mission" not in holder or exc.track is None or not len(exc.track):
                raise
            failure, res = exc, None
        finally:
            logs = vehicle.collect_logs(str(out))
            localisation = _localisation(vehicle.odometry)
    if localisation is not None and localisation.get("failsafe"):
        # the feed's fail-safe is why the flight ended, whatever the client saw after it
        then = f"; then {type(failure).__name__}: {failure}" if failure is not None else ""
        track = res.track if res is not None else failure.track if failure is not None else None
        failure = LocalisationLost(f"localisation lost: {localisation['failsafe']['why']}{then}", track)
    mission: Mission = holder["mission"]
    rep = write_report(out, mission, vehicle, logs, res=res, failure=failure, corridor_map=corridor_map, plan=plan, speedup=vehicle_spec.speedup,
                       noise=vehicle_spec.noise, check=check, localisation=localisation)
    if failure is not None:
        failure.report = rep
        hint = _flat_ground_hint(mission, vehicle, failure)
        if hint:
            failure.args = (f"{failure}; {hint}",)
        raise failure
    return rep


def ground_of(vehicle: Vehicle, identity: VehicleIdentity) -> tuple[bool, str]:
    """Whether the vehicle's ground is a flat plane at its home altitude, and why: what the
    operator said (``--flat-ground``), what the product knows of the vehicles it starts, else
    what a URL vehicle's parameters say (``flight.identity``): PX4 SIH is anchored like the
    ``px4-sitl`` vehicle, anything else stands on the real floor under the start."""
    if vehicle.flat_ground is not None:
        ground = "flat ground at home altitude" if vehicle.flat_ground else "the real floor under the start"
        source = {"url": "given for this flight (--flat-ground)", "builtin": "the built-in vehicle, a simulator",
                  "px4-sitl": "the px4-sitl vehicle, PX4 SIH"}.get(vehicle.kind, vehicle.kind)
        return bool(vehicle.flat_ground), f"{source}: {ground}"
    if identity.px4_sih:
        return True, (f"the vehicle is {identity.describe()}: SIH has no terrain, its ground is flat at the home "
                      "altitude; anchored like the px4-sitl vehicle")
    return False, f"the vehicle is {identity.describe()}: it stands on the real floor under the start"


def _localisation(feed: FeedProcess | None) -> dict[str, Any] | None:
    """Stop the vehicle's feed and take its record (what it sent, dropouts, fail-safe)."""
    if feed is None:
        return None
    feed.stop()
    return feed.summary()


def _localisation_figures(truth: dict[str, Any]) -> dict[str, Any]:
    """The localisation section's estimator error and true track: read from the report's
    ``truth`` section (``flight.report``: SIH's truth at the flight's own tlog samples, the
    estimator error defined once in ``flight.truth.estimator_error``), never computed again."""
    if not truth.get("available"):
        return {"estimator_error": None, "true_track": None, "truth_unavailable": truth.get("why")}
    ct, cl = truth["cross_track"], truth.get("clearance") or {}
    return {"estimator_error": truth["estimator_error"],
            "true_track": {"samples": truth["samples"],
                           "cross_track": {k: ct.get(k) for k in ("max_m", "rms_m", "p95_m")},
                           "clearance": {k: cl.get(k) for k in ("min_m", "uav_radius_m", "ok")} if cl else None}}


def _flat_ground_hint(mission: Mission, vehicle: Vehicle, failure: FlightError) -> str | None:
    """A stall below the start's floor on a vehicle taken to stand on the real floor is what a
    flat-ground simulator (PX4 SIH started by hand) does: say how to fly it."""

    below = float(mission.plan.waypoints[:, 2].min()) < mission.anchor.get("start_floor_z", np.inf)
    flat = bool(mission.anchor.get("ground", {}).get("flat_ground"))
    if isinstance(failure, FlightStalled) and vehicle.kind == "url" and not flat and below:
        return ("the route goes below the start's floor: if this vehicle is a simulator whose ground is flat at "
                "home altitude that did not say so (PX4 SIH is recognised by its parameters), fly it with --flat-ground")
    return None


def _start_figures(events: dict[str, Any]) -> dict[str, Any]:
    """How the start went: the waits for PX4's health report (s), the arm attempts, which vehicle."""
    keys = ("armable_after_params_s", "mission_mode_attempts", "armable_in_mission_mode_s",
            "armable_after_refused_arm_s", "arm_attempts", "vehicle_identity")
    return {k: events[k] for k in keys if k in events}


def write_report(out: Path, mission: Mission, vehicle: Vehicle, logs: dict[str, str], *, res: FlightResult | None = None,
                 failure: FlightError | None = None, corridor_map: CorridorMap | None = None, plan: dict[str, Any] | None = None,
                 speedup: float = 1.0, noise: float = 0.0, check: ClearanceCheck | None = None,
                 localisation: dict[str, Any] | None = None) -> dict[str, Any]:
    """The flight's files and ``report.json`` in ``out``, from its result or from the failure
    that ended it (its partial track): the track re-read from the tlog, the QGroundControl
    ``.plan``, the analysis against ``corridor_map`` (none for a ``.plan`` file flown as it is), targets,
    the clearance check's warnings and the localisation figures. Returns the report."""
    live = res.track if res is not None else failure.track if failure is not None else None
    if live is None:
        raise FlightError("no flight result and no partial track to report on")
    tlog = out / "flight.tlog"
    track, track_source, arm_boot_s = _recorded_track(tlog, mission, live)
    track.to_csv(out / ("track.csv" if failure is None else "track_partial.csv"))
    export_plan(mission, out / "mission.plan")
    (out / "mission_items.json").write_text(json.dumps({"items": items_to_json(mission.items)}, indent=1))
    uav_radius = plan.get("uav_radius") if plan else None
    ulog_truth = read_ulog_truth(logs.get("ulog"), arm_boot_s * 1000.0 if arm_boot_s is not None else None)
    analysis = analyse(track, mission, corridor_map=corridor_map, uav_radius=uav_radius, ulog_truth=ulog_truth)
    png = save_report_png(analysis, out / "report.png", corridor_map=corridor_map, threshold_m=TARGET_MAX_XTE_M)
    rep = dict(analysis.report)
    aborted = bool(res is not None and res.aborted)
    rep["completed"] = failure is None and not aborted
    rep["aborted"] = aborted
    rep["end"] = ("stopped by request: landed where it was" if aborted else
                  f"{type(failure).__name__}: {failure}" if failure is not None else "mission complete")
    rep["targets"] = targets(rep)
    rep["warnings"] = plan_warnings(check)
    rep["clearance_check"] = check.as_dict() if check is not None else None
    rep["anchor"] = mission.anchor
    if localisation is not None:
        rep["localisation"] = {**localisation, **_localisation_figures(rep["truth"])}
    rep["mission"] = {"items": len(mission.items), "waypoints": len(mission.plan.waypoints),
                      "simplified": mission.plan.meta.get("simplified"), "takeoff_alt_m": mission.takeoff_alt}
    statustexts = res.statustexts if res is not None else (track.meta.get("statustexts") or [])
    rep["flight"] = {"url": vehicle.url, "vehicle": vehicle.kind, "vehicle_description": vehicle.description,
                     "track_source": track_source, "live_samples": len(live),
                     "builtin_vehicle": vehicle.kind == "builtin",
                     "speedup": speedup if vehicle.kind == "builtin" else None,
                     "noise": noise if vehicle.kind == "builtin" else None, "home": mission.home.as_dict(),
                     "params_set": res.params_set if res is not None else None,
                     "wall_s": round(res.wall_s, 2) if res is not None else None,
                     "vehicle_s": round(res.vehicle_s, 2) if res is not None else float(track.t[-1]),
                     "mission_mode_attempts": (res.meta.get("events") or {}).get("mission_mode_attempts")
                     if res is not None else None,
                     "start": _start_figures(res.meta.get("events") or {}) if res is not None else None,
                     # the vehicle's clock against the wall clock, slowest 10 s: 1.0 is real time; a
                     # simulator starved of CPU flies a different flight (flight.recorder.clock_rate)
                     "clock_rate_min_10s": res.meta.get("clock_rate_min_10s") if res is not None else None,
                     "statustext": [s for _, _, s in statustexts][-20:]}
    rep["files"] = {"report": str(out / "report.json"), "tlog": str(tlog), "mission_plan": str(out / "mission.plan"),
                    "mission_items": str(out / "mission_items.json"), "png": str(png), **logs,
                    "track": str(out / ("track.csv" if failure is None else "track_partial.csv"))}
    safe: dict[str, Any] = json_safe(rep)  # the same dict, JSON values only
    (out / "report.json").write_text(json.dumps(safe, indent=1))
    return safe
