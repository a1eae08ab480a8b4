"""Tracking report: how well a flown ``Track`` followed its ``Mission``'s planned path.

Everything is measured in the vehicle's frame (ENU metres relative to the home set at arming),
where the planned points are the uploaded items as the vehicle places them (lat/lon projected
with PX4's projection around the EKF origin when the track knows it, heights relative to home).
The planned polyline is: the point on the ground under the takeoff point, the takeoff point,
then every waypoint (the definition of the PX4 recordings' ``summary.json``).

Cross-track distance (``mode="progress"``, the default): each sample is matched to one segment
of the polyline, with segment indices that never decrease along the flight (dynamic
programming, minimum total distance), within one leg of the mission items the vehicle was
flying to (MISSION_CURRENT) within 2 s of the sample, so a path that passes near itself is not
matched to the wrong leg. ``mode="summary"`` uses the plain minimum over all segments, as ``summary.json``
does. PX4's own test metric (``test/mavsdk_tests`` ``check_tracks_mission``: distance to the line
through the previous and the active mission item) is reported next to it.

Windows: ``mission`` = arming to the last waypoint reported reached (phases takeoff + mission);
closest approaches use arming to the land command.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flight.errors import FlightError
from flight.geo import GeoPoint
from flight.mission import Mission
from flight.mission_items import MAV_CMD_NAV_TAKEOFF, item_positions
from flight.polyline import point_line_distance, segment_distances
from flight.track import Track
from flight.truth import UlogTruth, estimator_error
from mapping.interface import CorridorMap


# ---- matching the track to the planned segments ---------------------------------------------
def monotone_match(d: np.ndarray) -> np.ndarray:
    """Segment index per sample, non-decreasing in time, minimising the summed distance."""
    T, S = d.shape
    back = np.empty((T, S), dtype=np.int32)
    cost = d[0].copy()
    back[0] = np.arange(S)
    ar = np.arange(S)
    for t in range(1, T):
        # best predecessor s' <= s: running minimum of the cost and where it is attained
        best = np.minimum.accumulate(cost)
        back[t] = np.maximum.accumulate(np.where(cost <= best, ar, 0))
        cost = best + d[t]
        cost -= cost.min()  # keep the numbers small over long tracks
    seg = np.empty(T, dtype=np.int64)
    seg[-1] = int(np.argmin(cost))
    for t in range(T - 1, 0, -1):
        seg[t - 1] = back[t, seg[t]]
    return seg


def _seq_window(t: np.ndarray, active: np.ndarray, vertex_seq: list[int], n_seg: int, lag_s: float) -> np.ndarray:
    """(T, S) bool: segments a sample may be matched to, given the mission items the vehicle was
    flying to within ``lag_s`` seconds of it (telemetry of the active item can lag the position
    by a few waypoints on a dense path): for each such item, the leg into its waypoint, the leg
    before (the item switches on entering the acceptance radius, before the corner) and the leg
    after. Samples with no known item (or past the end) may match any segment."""
    vs = np.asarray(vertex_seq)
    T = active.size
    out = np.ones((T, n_seg), dtype=bool)
    known = (active >= 0) & (active <= vs.max())
    if not known.any():
        return out
    # vertex being flown to: first vertex (>= 1) whose seq >= the active item
    target = np.full(T, -1)
    target[known] = np.searchsorted(np.maximum.accumulate(vs[1:]), active[known], side="left") + 1
    tk, gk = t[known], np.maximum.accumulate(target[known])
    lo = np.searchsorted(tk, t[known] - lag_s, side="left")
    hi = np.searchsorted(tk, t[known] + lag_s, side="right") - 1
    j = np.arange(n_seg)[None, :]
    out[known] = (j >= gk[lo][:, None] - 2) & (j <= gk[hi][:, None])
    return out


def _stats(x: np.ndarray) -> dict[str, Any]:
    if x.size == 0:
        return {"max_m": None, "rms_m": None, "p95_m": None, "mean_m": None}
    return {"max_m": float(np.max(x)), "rms_m": float(np.sqrt(np.mean(x * x))),
            "p95_m": float(np.percentile(x, 95)), "mean_m": float(np.mean(x))}


# ---- analysis -----------------------------------------------------------------------------
@dataclass
class TrackingAnalysis:
    """The report (``report``, a JSON-ready dict) plus the series its PNG is drawn from."""

    report: dict[str, Any]
    t: np.ndarray                 # window sample times
    xte: np.ndarray               # 3-D cross-track per window sample
    xte_h: np.ndarray             # horizontal cross-track per window sample
    leg: np.ndarray               # leg index per window sample
    flown_map: np.ndarray         # (T, 3) whole airborne track in the map frame
    planned_map: np.ndarray       # (V, 3) planned polyline in the map frame
    waypoints_map: np.ndarray     # (N, 3)
    fixed_index: list[int] = field(default_factory=list)
    px4_t: np.ndarray | None = None
    px4_metric: np.ndarray | None = None
    window_map: np.ndarray | None = None   # (len(t), 3) the window samples in the map frame (xte's positions)


def analyse(track: Track, mission: Mission, *, corridor_map: CorridorMap | None = None, uav_radius: float | None = None,
            mode: str = "progress", lag_s: float = 2.0, ulog_truth: UlogTruth | None = None) -> TrackingAnalysis:
    """Compute the tracking report of ``track`` flown for ``mission`` (see module doc).
    ``lag_s``: in progress mode, a sample may match the legs of the mission items active within
    this many seconds of it. ``ulog_truth``: PX4's own log of estimate and truth, the estimator
    error's source when the flight has one (``flight.truth.UlogTruth``)."""
    air = _check_track(track, mode)
    home = track.home or mission.home
    use_origin = track.origin is not None and track.home_offset is not None
    pos_items = (item_positions(mission.items, home, origin=track.origin, home_offset=track.home_offset)
                 if use_origin else item_positions(mission.items, home))
    line = _planned_polyline(mission, pos_items)
    x = _cross_track(track, line, mode, lag_s)

    def to_map(p: np.ndarray) -> np.ndarray:
        return mission.local_to_map(p, home=track.home)

    P_map, wps_map = to_map(x.P), to_map(line.waypoints)
    names = _leg_names(mission, line.fixed_v, line.vertex_of)
    wp_rows = _waypoint_rows(track, mission, line.waypoints, wps_map)
    missed = [r["index"] for r in wp_rows if r["kind"] in ("start", "inspection", "end") and not r["within_acceptance"]]
    ev = track.meta.get("events", {}) if isinstance(track.meta, dict) else {}
    px4_t, px4_d = _px4_metric(track, mission, pos_items)
    rep = {
        "format": "corridor-flight-report/1",
        "mode": mode,
        "plan": mission.plan.name,
        "frame": "map ENU" if corridor_map is not None or mission.plan.meta.get("from") != "mission items" else "home ENU",
        "window": {"name": "mission", "definition": "arming to the last waypoint reported reached",
                   "t_start_s": float(x.t[0]), "t_end_s": float(x.t[-1]), "samples": int(len(x.t)),
                   "last_waypoint_reached": "last_waypoint_reached" in ev},
        "cross_track": {**_stats(x.xte), "horizontal": _stats(x.xte_h), "altitude_error": _altitude_stats(x.alt_err)},
        "worst": _worst_sample(track, x, names, P_map),
        "legs": _leg_rows(x, names, len(line.fixed_v) - 1),
        "waypoints": wp_rows,
        "inspection_points_reached": not missed,
        "inspection_points_missed": missed,
        **_times(track, air, x.t, ev),
        "flown_length_m": track.flown_length(air),
        "flown_length_mission_m": float(np.linalg.norm(np.diff(x.P, axis=0), axis=1).sum()) if len(x.P) > 1 else 0.0,
        "planned_length_m": float(np.linalg.norm(np.diff(line.vertices, axis=0), axis=1).sum()),
        "clearance": _track_clearance(track, mission, corridor_map, uav_radius, air) if corridor_map is not None else None,
        "px4_metric": _px4_figures(px4_t, px4_d),
        "samples": {"total": len(track), "airborne": int(air.sum()),
                    "rate_hz": float((len(x.t) - 1) / (x.t[-1] - x.t[0])) if len(x.t) > 1 and x.t[-1] > x.t[0] else None},
        "frame_note": "PX4 local frame (EKF origin)" if use_origin else "projection around home",
        "truth": _unless_unusable(_truth_figures, track, mission, corridor_map, uav_radius, line, mode, lag_s, ulog_truth),
        "frames": _unless_unusable(_frame_figures, track, mission, home, use_origin, mode, lag_s),
    }
    return TrackingAnalysis(rep, x.t, x.xte, x.xte_h, x.leg, to_map(track.pos[air]), to_map(line.vertices), wps_map,
                            list(mission.plan.fixed_index), px4_t, px4_d, window_map=P_map)


def _unless_unusable(figures: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
    """A series' figures, or why there are none (a series with no sample in the mission window)."""
    try:
        return figures(*args)
    except FlightError as exc:
        return {"available": False, "why": str(exc)}


def _series_track(track: Track, series: np.ndarray) -> Track:
    """``track`` with its positions replaced by ``series`` (truth, global), rows without a value dropped."""
    ok = np.isfinite(series).all(axis=1)
    return dataclasses.replace(track, pos=series, truth=None, global_pos=None).select(ok)


def _truth_figures(track: Track, mission: Mission, corridor_map: CorridorMap | None, uav_radius: float | None, line: _Polyline, mode: str,
                   lag_s: float, ulog_truth: UlogTruth | None) -> dict[str, Any]:
    """The true track's cross-track and flown clearance beside the estimate's, and the estimator
    error (estimate - truth, ``flight.truth``'s frame) over the airborne samples: from PX4's ULog
    when there is one (both stamped when sampled), else from the tlog's series."""
    if track.truth is None:
        return {"available": False,
                "why": "no ground truth in this flight's telemetry (HIL_STATE_QUATERNION): a real vehicle, or a "
                       "recording made before the truth was recorded"}
    true = _series_track(track, track.truth)
    x = _cross_track(true, line, mode, lag_s)
    air = track.airborne() & np.isfinite(track.truth).all(axis=1)
    return {"available": True, "source": "HIL_STATE_QUATERNION (the simulator's ground truth)",
            "frame": "ENU relative to where the vehicle really stood at arming",
            "samples": int(air.sum()),
            "cross_track": {**_stats(x.xte), "horizontal": _stats(x.xte_h), "altitude_error": _altitude_stats(x.alt_err)},
            "worst": {"t_s": float(x.t[int(np.argmax(x.xte))]), "xte_m": float(x.xte.max()),
                      "position_local": x.P[int(np.argmax(x.xte))].round(3).tolist()},
            "clearance": _track_clearance(true, mission, corridor_map, uav_radius, true.airborne()) if corridor_map is not None else None,
            "estimator_error": _estimator_error(track, track.truth, air, ulog_truth)}


def _estimator_error(track: Track, truth: np.ndarray, air: np.ndarray, ulog_truth: UlogTruth | None) -> dict[str, Any]:
    """``estimator_error`` at the track's airborne instants, and which log it was read from."""
    if ulog_truth is not None:
        est, true = ulog_truth.relative_at(track.t[air])
        return {**estimator_error(est, true, track.t[air]), "source": ulog_truth.source}
    return {**estimator_error(track.pos[air], truth[air], track.t[air]),
            "source": "the tlog: LOCAL_POSITION_NED - HIL_STATE_QUATERNION (truth timed by the message before it)"}


def _frame_figures(track: Track, mission: Mission, home: GeoPoint, use_origin: bool, mode: str, lag_s: float) -> dict[str, Any]:
    """Which frame the report measures, why, and the cross-track in the other one: PX4's global
    estimate (GLOBAL_POSITION_INT, what a ground station on the GCS link alone sees) against the
    items projected around home, and how far the two estimates differ."""
    measured = ("PX4's local frame: LOCAL_POSITION_NED relative to its home (HOME_POSITION x/y/z), the items "
                "projected around the EKF origin (GPS_GLOBAL_ORIGIN) as PX4 places them" if use_origin else
                "PX4's local frame: LOCAL_POSITION_NED relative to its home (HOME_POSITION x/y/z), the items "
                "projected around home (no GPS_GLOBAL_ORIGIN in the telemetry)")
    out: dict[str, Any] = {"measured": measured,
                 "why": "PX4's position controller flies its local frame: the local setpoints and the local "
                        "estimate are what it tracks, so the local frame shows the tracking itself; the global "
                        "estimate is the same estimate through the EKF's origin and projection, with its own offsets"}
    if track.global_pos is None:
        out["global"] = {"available": False, "why": "no GLOBAL_POSITION_INT beside the local track"}
        return out
    line = _planned_polyline(mission, item_positions(mission.items, home))
    g = _series_track(track, track.global_pos)
    x = _cross_track(g, line, mode, lag_s)
    air = track.airborne() & np.isfinite(track.global_pos).all(axis=1)
    diff = track.global_pos[air] - track.pos[air]
    out["global"] = {"available": True,
                     "source": "GLOBAL_POSITION_INT projected around home's latitude / longitude, relative altitude",
                     "cross_track": {**_stats(x.xte), "horizontal": _stats(x.xte_h)},
                     "global_minus_local": {name: {"median_m": float(np.median(diff[:, i])),
                                                   "max_abs_m": float(np.abs(diff[:, i]).max())}
                                            for i, name in enumerate(("east", "north", "up"))}}
    return out


def _check_track(track: Track, mode: str) -> np.ndarray:
    """The airborne mask, after refusing what cannot be reported on."""
    if mode not in ("progress", "summary"):
        raise FlightError(f"report mode must be 'progress' or 'summary', not {mode!r}")
    if len(track) == 0:
        raise FlightError("the track is empty: nothing to report")
    air = track.airborne()
    if not air.any():
        raise FlightError("the track has no samples between arming and disarm (was the vehicle ever armed?)")
    return air


@dataclass
class _Polyline:
    """The planned polyline as the vehicle places it: ground under the takeoff point, the
    takeoff point, then every waypoint (coincident points merged)."""

    waypoints: np.ndarray  # (N, 3) the mission's waypoints
    vertices: np.ndarray  # (V, 3)
    vertex_of: list[int]  # vertex of waypoint i
    vertex_seq: list[int]  # mission seq flown towards at each vertex
    fixed_v: list[int]  # vertices that bound the legs
    seg_leg: np.ndarray  # leg of every segment


def _planned_polyline(mission: Mission, pos_items: dict[int, np.ndarray]) -> _Polyline:
    wps = np.array([pos_items[s] for s in mission.waypoint_seq])
    takeoff_seq = next((it["seq"] for it in mission.items if it["command"] == MAV_CMD_NAV_TAKEOFF), None)
    takeoff = pos_items[takeoff_seq] if takeoff_seq is not None else wps[0]
    verts, vertex_of = [np.array([takeoff[0], takeoff[1], 0.0]), takeoff], []
    for w in wps:
        if np.linalg.norm(w - verts[-1]) > 1e-3:
            verts.append(w)
        vertex_of.append(len(verts) - 1)
    V = np.array(verts)
    # a merged vertex takes the later item's seq
    vertex_seq = [takeoff_seq if takeoff_seq is not None else mission.waypoint_seq[0]] * 2 + [0] * (len(V) - 2)
    for i, v in enumerate(vertex_of):
        vertex_seq[v] = max(vertex_seq[v], mission.waypoint_seq[i]) if v < 2 else mission.waypoint_seq[i]
    if len(V) < 2:
        raise FlightError("the planned path has no extent")
    # legs: between fixed vertices (ground, then the plan's fixed points)
    fixed_v = sorted({0, 1} | {vertex_of[i] for i in mission.plan.fixed_index})
    if fixed_v[-1] != len(V) - 1:
        fixed_v.append(len(V) - 1)
    seg_leg = np.searchsorted(np.array(fixed_v), np.arange(len(V) - 1), side="right") - 1
    return _Polyline(wps, V, vertex_of, vertex_seq, fixed_v, seg_leg)


@dataclass
class _CrossTrack:
    """The mission window's samples and their distances to the planned polyline."""

    win: np.ndarray  # mask of the window in the track
    t: np.ndarray
    P: np.ndarray  # (T, 3) positions
    seg: np.ndarray  # matched segment
    xte: np.ndarray  # 3-D cross-track
    xte_h: np.ndarray  # horizontal cross-track
    alt_err: np.ndarray  # height above the matched segment's closest point
    leg: np.ndarray


def _cross_track(track: Track, line: _Polyline, mode: str, lag_s: float) -> _CrossTrack:
    A, B = line.vertices[:-1], line.vertices[1:]
    win = track.mask("takeoff", "mission")
    if not win.any():
        raise FlightError("the track has no samples in the mission window (arming to the last waypoint)")
    t, P = track.t[win], track.pos[win]
    d3 = segment_distances(P, A, B)
    dh = segment_distances(P, A, B, horizontal=True)
    if mode == "progress":
        allowed = _seq_window(t, track.mission_seq[win], line.vertex_seq, len(A), lag_s)
        seg = monotone_match(np.where(allowed, d3, np.inf))
        # the distance is to the nearest segment the sample may belong to, not to the matched one:
        # the monotone match decides the leg, but where it switches segments a little late its
        # own segment's distance would jump (0.6 m in one sample on scene 3)
        xte = np.where(allowed, d3, np.inf).min(axis=1)
        xte_h = np.where(allowed, dh, np.inf).min(axis=1)
    else:
        seg = np.argmin(d3, axis=1)
        xte, xte_h = d3.min(axis=1), dh.min(axis=1)
    ab = B[seg] - A[seg]  # altitude error at the 3-D closest point of the matched segment
    L2 = np.einsum("ij,ij->i", ab, ab)
    u = np.clip(np.einsum("ij,ij->i", P - A[seg], ab) / np.where(L2 > 1e-12, L2, 1.0), 0, 1)
    alt_err = P[:, 2] - (A[seg, 2] + u * ab[:, 2])
    return _CrossTrack(win, t, P, seg, xte, xte_h, alt_err, line.seg_leg[seg])


def _altitude_stats(alt_err: np.ndarray) -> dict[str, Any]:
    return {"max_abs_m": float(np.abs(alt_err).max()), "rms_m": float(np.sqrt(np.mean(alt_err ** 2))),
            "min_m": float(alt_err.min()), "max_m": float(alt_err.max())}


def _worst_sample(track: Track, x: _CrossTrack, names: list[str], P_map: np.ndarray) -> dict[str, Any]:
    i = int(np.argmax(x.xte))
    return {"t_s": float(x.t[i]), "xte_m": float(x.xte[i]), "xte_horizontal_m": float(x.xte_h[i]),
            "leg": int(x.leg[i]), "leg_name": names[int(x.leg[i])], "segment": int(x.seg[i]),
            "mission_seq": int(track.mission_seq[x.win][i]), "position_map": P_map[i].round(3).tolist(),
            "position_local": x.P[i].round(3).tolist()}


def _leg_rows(x: _CrossTrack, names: list[str], n_legs: int) -> list[dict[str, Any]]:
    rows = []
    for k in range(n_legs):
        m = x.leg == k
        rows.append({"index": k, "name": names[k], "samples": int(m.sum()),
                     "t_start_s": float(x.t[m][0]) if m.any() else None, "t_end_s": float(x.t[m][-1]) if m.any() else None,
                     **_stats(x.xte[m]), "horizontal_max_m": float(x.xte_h[m].max()) if m.any() else None})
    return rows


def _waypoint_rows(track: Track, mission: Mission, wps: np.ndarray, wps_map: np.ndarray) -> list[dict[str, Any]]:
    """Per waypoint: the closest approach from arming to the land command, whether the vehicle
    was inside its acceptance (radius, altitude), when, and whether the vehicle reported it."""
    ca = track.mask("takeoff", "mission", "loiter")
    Pc, tc = track.pos[ca], track.t[ca]
    radii, holds = mission.acceptance_radius(), mission.hold()
    alt_tol = float(mission.profile.altitude_acceptance_m)
    later_reached = sorted(track.reached)
    rows = []
    for i, w in enumerate(wps):
        dd = np.linalg.norm(Pc - w, axis=1)
        ddh = np.linalg.norm(Pc[:, :2] - w[:2], axis=1)
        dz = Pc[:, 2] - w[2]
        j = int(np.argmin(dd)) if len(dd) else None
        inside = (ddh <= radii[i]) & (np.abs(dz) <= alt_tol)
        seq = mission.waypoint_seq[i]
        rows.append({
            "index": i, "seq": int(seq), "kind": mission.plan.kind(i), "planned_map": wps_map[i].round(3).tolist(),
            "acceptance_radius_m": float(radii[i]), "hold_s": float(holds[i]),
            "closest_3d_m": float(dd[j]) if j is not None else None,
            "closest_horizontal_m": float(ddh.min()) if len(ddh) else None,
            "t_closest_s": float(tc[j]) if j is not None else None,
            "vertical_offset_at_closest_m": float(dz[j]) if j is not None else None,
            "within_acceptance": bool(inside.any()),
            "first_inside_t_s": float(tc[np.argmax(inside)]) if inside.any() else None,
            "reported_reached_t_s": track.reached.get(int(seq)),
            "passed": bool(any(s >= seq for s in later_reached)),
        })
    return rows


def _times(track: Track, air: np.ndarray, t: np.ndarray, ev: dict[str, Any]) -> dict[str, Any]:
    t_air = track.t[air]
    flight = float(ev.get("disarm", t_air[-1]) - 0.0) if "disarm" in ev else float(t_air[-1] - min(0.0, t_air[0]))
    mission = float(t[-1] - max(0.0, t[0])) if "last_waypoint_reached" not in ev else float(ev["last_waypoint_reached"])
    return {"flight_time_s": flight, "mission_time_s": mission}


def _track_clearance(track: Track, mission: Mission, corridor_map: CorridorMap, uav_radius: float | None, air: np.ndarray) -> dict[str, Any]:
    """Clearance of the flown track from the moment the climb passes half the takeoff altitude
    to the land command (on the floor, before and after, the distance to it is ~0 by nature)."""
    up_ok = np.flatnonzero(air & (track.pos[:, 2] >= clearance_start_height(mission)))
    cw = track.mask("takeoff", "mission", "loiter")
    if up_ok.size:
        cw[: up_ok[0]] = False
    cw_pts = mission.local_to_map(track.pos[cw], home=track.home)
    if not len(cw_pts):
        raise FlightError("the track never climbed to half the takeoff altitude: no clearance to report")
    cl = np.asarray(corridor_map.clearance(cw_pts, method="linear"), dtype=np.float64)
    inside_map = np.asarray(corridor_map.contains(cw_pts), dtype=bool)
    k = int(np.argmin(cl))
    r = uav_radius if uav_radius is not None else mission.plan.meta.get("uav_radius")
    return {"min_m": float(cl[k]), "t_s": float(track.t[cw][k]), "position_map": cw_pts[k].round(3).tolist(),
            "window": "climb past half the start point's height above its floor to the land command",
            "samples_outside_map": int((~inside_map).sum()),
            "uav_radius_m": None if r is None else float(r),
            "margin_m": None if r is None else float(cl[k] - float(r)),
            "ok": None if r is None else bool(cl[k] > float(r))}


def _px4_figures(px4_t: np.ndarray, px4_d: np.ndarray) -> dict[str, Any]:
    """PX4's own test metric: distance to the line prev item -> active item while 0 < current < total."""
    return {**_stats(px4_d), "samples": int(px4_d.size),
            "worst_t_s": float(px4_t[np.argmax(px4_d)]) if px4_d.size else None,
            "definition": "PX4 test/mavsdk_tests check_tracks_mission: 3-D distance to the line through the "
                          "previous and the active mission item, while 0 < current < total"}


def clearance_start_height(mission: Mission) -> float:
    """Height above home from which the flown track's clearance counts: half way up from the
    start point's own floor to the start point. On the floor the distance to it is ~0 by
    nature; with home anchored on a lower floor (``Mission.anchor``, flat-ground simulators) the
    climb below the start's floor is virtual (it passes through the slab)."""
    start_floor = mission.anchor.get("start_floor_z") if mission.anchor else None
    if start_floor is None:
        return 0.5 * mission.takeoff_alt
    floor_local = float(start_floor) - float(mission.home_map[2])
    return floor_local + 0.5 * (float(mission.plan.start[2]) - float(start_floor))


def _leg_names(mission: Mission, fixed_v: list[int], vertex_of: list[int]) -> list[str]:
    vname = {0: "ground", 1: "takeoff point"}
    for i in mission.plan.fixed_index:
        kind = mission.plan.kind(i)
        vname[vertex_of[i]] = {"start": "start", "end": "end"}.get(kind, f"waypoint {i}" if kind == "waypoint" else f"point {i}")
    if mission.plan.meta.get("from") == "mission items":
        for i, v in enumerate(vertex_of):
            vname[v] = "takeoff point" if i == 0 else f"WP{i}"
    return [f"{vname.get(a, f'vertex {a}')} -> {vname.get(b, f'vertex {b}')}" for a, b in zip(fixed_v, fixed_v[1:], strict=False)]


def _px4_metric(track: Track, mission: Mission, pos_items: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    total = len(mission.items)
    m = track.mask("takeoff", "mission") & (track.mission_seq > 0) & (track.mission_seq < total)
    idx = np.flatnonzero(m)
    pos_seqs = sorted(pos_items)
    prev_of = {}
    for s in range(total):
        prev = [q for q in pos_seqs if q < s]
        if s in pos_items and prev:
            prev_of[s] = prev[-1]
    keep = [i for i in idx if int(track.mission_seq[i]) in prev_of]
    if not keep:
        return np.zeros(0), np.zeros(0)
    keep_idx = np.array(keep)
    cur = track.mission_seq[keep_idx]
    a = np.array([pos_items[prev_of[int(s)]] for s in cur])
    b = np.array([pos_items[int(s)] for s in cur])
    return track.t[keep_idx], point_line_distance(track.pos[keep_idx], a, b)


def tracking_report(track: Track, mission: Mission, *, corridor_map: CorridorMap | None = None, uav_radius: float | None = None,
                    mode: str = "progress") -> dict[str, Any]:
    """The tracking report as a JSON-ready dict (see ``analyse``)."""
    return analyse(track, mission, corridor_map=corridor_map, uav_radius=uav_radius, mode=mode).report


def summary_figures(track: Track, mission: Mission) -> dict[str, Any]:
    """The figures of ``summary.json``'s ``deviation_from_planned_path.mission_window``, computed
    its way (plain minimum over the planned polyline), for comparison with PX4's recordings."""
    rep = analyse(track, mission, mode="summary").report
    ct = rep["cross_track"]
    return {"samples": rep["window"]["samples"],
            "horizontal_max_m": ct["horizontal"]["max_m"], "horizontal_rms_m": ct["horizontal"]["rms_m"],
            "horizontal_mean_m": ct["horizontal"]["mean_m"], "3d_max_m": ct["max_m"], "3d_rms_m": ct["rms_m"],
            "altitude_error_max_abs_m": ct["altitude_error"]["max_abs_m"], "altitude_error_rms_m": ct["altitude_error"]["rms_m"]}
