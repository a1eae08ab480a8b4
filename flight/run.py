"""``fly_plan``: a planned path (``path.json``) -> mission anchored at the vehicle's home -> fly it
(on the vehicle at ``url``, or on the built-in one started here when ``url`` is None) -> the
tracking report, with every file an operator wants in ``out_dir``: ``report.json``,
``track.csv``, ``flight.tlog``, ``mission.plan``, ``mission_items.json``, ``report.png``.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable

from flight.client import Timeouts, fly_mission
from flight.errors import FlightError
from flight.files import export_plan
from flight.mission import Mission, PlannedPath, build_mission, items_to_json
from flight.profile import Profile
from flight.report import analyse, save_report_png
from planner.result import json_safe

#: the issue's targets for a corridor flight (noise off)
TARGET_MAX_XTE_M = 0.5


def _load_map(plan: dict):
    name = plan.get("scene") or plan.get("map")
    if not name:
        return None
    from mapping import load_scene
    from mapping.scenes import resolve_scene_path

    if not resolve_scene_path(name):
        return None
    return load_scene(name).map


def flight_timeout(mission: Mission, profile: Profile) -> float:
    """A generous vehicle-time limit: 4x the path at cruise speed, plus holds, takeoff, landing."""
    import numpy as np

    w = mission.plan.waypoints
    length = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())
    holds = float(sum(it["param1"] for it in mission.items if it["command"] == 16 and math.isfinite(it["param1"])))
    return 120.0 + 4.0 * length / max(profile.cruise_speed_m_s, 0.1) + 2.0 * holds + 10.0 * mission.takeoff_alt


def _recorded_track(tlog: Path, mission: Mission, live):
    """The track the report is built from: the one in the flight's own ``.tlog`` (every
    position message in stream order, each with the MISSION_CURRENT before it), so that
    ``corridor fly`` and ``corridor replay`` of the same flight give the same report. The
    live MAVSDK track is the fallback when the log cannot be read or holds fewer samples."""
    from flight.tlog import read_tlog

    try:
        logged = read_tlog(tlog, items=mission.items).track
    except (FlightError, OSError, ValueError) as exc:
        return live, f"live telemetry (tlog unreadable: {exc})"
    if len(logged) < len(live):
        return live, f"live telemetry (the tlog has {len(logged)} samples, the link {len(live)})"
    return logged, "tlog"


def fly_plan(plan: dict, url: str | None, profile: Profile | None, out_dir: str | Path,
             progress: Callable[[dict], None] | None = None, map=None, *, speedup: float = 1.0,
             noise: float = 0.0, seed: int = 0, timeouts: Timeouts | None = None,
             vehicle_options: dict | None = None, max_flight_s: float | None = None) -> dict:
    """Fly ``plan`` and return the tracking report (a dict; also written to ``out_dir``).
    ``max_flight_s`` caps the generous vehicle-time limit ``flight_timeout`` gives (when
    ``timeouts`` is not given)."""
    profile = profile or Profile()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = PlannedPath.from_json(plan)
    if map is None:
        map = _load_map(plan if isinstance(plan, dict) else {})
    uav_radius = plan.get("uav_radius") if isinstance(plan, dict) else None
    holder: dict = {}

    def make_mission(home) -> Mission:
        m = build_mission(path, profile, home, map=map)
        holder["mission"] = m
        return m

    def note(ev: dict) -> None:
        if progress is not None:
            progress(ev)

    handle = None
    if url is None:
        from flight.sim import launch_vehicle

        handle = launch_vehicle(speedup=speedup, noise=noise, seed=seed, **(vehicle_options or {}))
        url = handle.url
        note({"event": "vehicle", "url": url, "builtin": True, "speedup": speedup, "noise": noise})
    tlog = out / "flight.tlog"
    try:
        # the limit needs the mission, which needs the home: estimate with a provisional home
        from flight.geo import GeoPoint

        est = build_mission(path, profile, GeoPoint(0.0, 0.0, 0.0), map=map)
        limit = flight_timeout(est, profile)
        to = timeouts or Timeouts(flight=limit if max_flight_s is None else min(limit, float(max_flight_s)))
        try:
            res = fly_mission(make_mission, url, params=profile.px4_params(), tlog_path=tlog, timeouts=to,
                              progress=note)
        except FlightError as exc:
            tr = getattr(exc, "track", None)
            if tr is not None and len(tr):
                tr.to_csv(out / "track_partial.csv")
            raise
    finally:
        if handle is not None:
            handle.stop()
    mission: Mission = holder["mission"]
    track, track_source = _recorded_track(tlog, mission, res.track)
    track.to_csv(out / "track.csv")
    export_plan(mission, out / "mission.plan")
    (out / "mission_items.json").write_text(json.dumps({"items": items_to_json(mission.items)}, indent=1))
    analysis = analyse(track, mission, map=map, uav_radius=uav_radius)
    png = save_report_png(analysis, out / "report.png", map=map)
    rep = dict(analysis.report)
    max_xte = rep["cross_track"]["max_m"]
    clear = rep.get("clearance") or {}
    rep["targets"] = {
        "inspection_points_reached": bool(rep["inspection_points_reached"]),
        "max_xte_m": max_xte, "max_xte_limit_m": TARGET_MAX_XTE_M, "max_xte_ok": bool(max_xte < TARGET_MAX_XTE_M),
        "clearance_ok": clear.get("ok"),
    }
    rep["targets"]["all_met"] = bool(rep["targets"]["inspection_points_reached"] and rep["targets"]["max_xte_ok"]
                                     and rep["targets"]["clearance_ok"] is not False)
    rep["flight"] = {"url": url, "track_source": track_source, "live_samples": len(res.track), "builtin_vehicle": handle is not None, "speedup": speedup if handle else None,
                     "noise": noise if handle else None, "home": mission.home.as_dict(),
                     "params_set": res.params_set, "download_matches_upload": res.download_matches,
                     "wall_s": round(res.wall_s, 2), "vehicle_s": round(res.vehicle_s, 2),
                     "statustext": [s for _, _, s in res.statustexts][-20:]}
    rep["files"] = {"report": str(out / "report.json"), "track": str(out / "track.csv"), "tlog": str(tlog),
                    "mission_plan": str(out / "mission.plan"), "mission_items": str(out / "mission_items.json"),
                    "png": str(png)}
    rep = json_safe(rep)
    (out / "report.json").write_text(json.dumps(rep, indent=1))
    return rep
