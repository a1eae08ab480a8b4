"""A flight's flown track in the map frame with its cross-track error over time
(``GET /flights/{id}/series``, ``service.routers.flights``): read from the flight's ``.tlog``
while it flies and after; while flying, each sample's distance to the planned path; once done,
the cross-track error per sample with its leg, computed exactly as the tracking report
(``flight.replay``), and the inspection points' closest approach.

A running flight's page asks every few seconds while its tlog grows: the tlog is followed
(``flight.tlog.TlogFollower``, a few kept per running flight) rather than read whole each time."""
from __future__ import annotations

import json
import threading
from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from fastapi import HTTPException
from pydantic import BaseModel, Field

from flight.errors import FlightError
from flight.polyline import polyline_distance
from flight.profile import Profile
from flight.replay import load_mission_for_replay, replay_tlog
from flight.run import TARGET_MAX_XTE_M
from flight.tlog import TlogFlight, TlogFollower, read_tlog
from mapping.interface import CorridorMap
from service.problem_details import scrub
from service.store import TERMINAL

if TYPE_CHECKING:
    from service.maps import MapRegistry
    from service.store import Store


class SeriesOut(BaseModel):
    flight_id: str
    status: str
    complete: bool = Field(description="the flight is done and the cross-track series is the report's")
    flown: list[list[float]] = Field(description="airborne track, map frame, decimated to max_points")
    t: list[float] = Field([], description="mission-window sample times, s since arming")
    xte: list[float] = Field([], description="3-D cross-track error per sample, metres (while flying: the distance "
                                             "to the planned path; once done: the report's)")
    window: list[list[float]] = Field([], description="map-frame position of each xte sample (for colouring the track by error)")
    leg: list[int] = Field([], description="leg index per sample")
    threshold_m: float | None = Field(None, description="the report's max cross-track target")
    inspection: list[dict[str, Any]] = Field([], description="start, inspection and end points: kind, index, "
                                                         "t_closest_s, closest_3d_m")
    note: str = ""


def _decimate(a: np.ndarray, n: int) -> np.ndarray:
    if len(a) <= n:
        return a
    idx = np.unique(np.linspace(0, len(a) - 1, n).round().astype(int))
    picked: np.ndarray = a[idx]
    return picked


SERIES_FILE = "series.json"  # a done flight's whole series, computed once; every max_points is decimated from it


def series(row: dict[str, Any], store: Store, maps: MapRegistry, max_points: int) -> SeriesOut:
    fid, status = row["id"], row["status"]
    d = Path(row["out_dir"]) if row.get("out_dir") else None
    empty = {"flight_id": fid, "status": status, "complete": False, "flown": []}
    if d is None or not (d / "flight.tlog").is_file():
        return SeriesOut(**empty, note="no telemetry recorded yet")
    if status in TERMINAL:
        _FOLLOWERS.drop(d / "flight.tlog")
    if status == "done":
        return _decimated(_full_series(row, store, maps, d), max_points)
    plan = _plan_of(row, store)
    return _live_series(row, plan, _map_of(plan, maps), d, max_points)


def _plan_of(row: dict[str, Any], store: Store) -> dict[str, Any]:
    plan = store.get_plan(row["plan_id"])
    if plan is None:
        raise HTTPException(404, f"flight {row['id']!r}: its plan {row['plan_id']!r} was deleted (purge) before "
                                 "this series was first computed, and the series needs the plan's path; the "
                                 f"flight's report (GET /flights/{row['id']}) and its track and tlog are still there")
    return plan


def _map_of(plan: dict[str, Any], maps: MapRegistry) -> CorridorMap | None:
    try:
        return maps.load(plan["map_id"])
    except KeyError:
        return None


def _full_series(row: dict[str, Any], store: Store, maps: MapRegistry, d: Path) -> SeriesOut:
    """The done flight's series at full length, from the flight's own folder once computed (so
    it outlives its plan); computed from the tlog and the plan the first time."""
    cache = d / SERIES_FILE
    if cache.is_file():
        return SeriesOut(**json.loads(cache.read_text()))
    plan = _plan_of(row, store)
    out = _done_series(row, plan, _map_of(plan, maps), d, None)
    if out.complete:
        _keep(cache, out.model_dump_json())
    return out


def _keep(path: Path, text: str) -> None:
    """Write a cache file whole or not at all (a full disk: computed again next time)."""
    tmp = path.with_name(path.name + ".part")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)


def _decimated(full: SeriesOut, max_points: int) -> SeriesOut:
    """``full`` with at most ``max_points`` track points and samples (the same samples in every
    per-sample list)."""
    n = len(full.t)
    if len(full.flown) <= max_points and n <= max_points:
        return full
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(int)) if n > max_points else np.arange(n)
    flown = _decimate(np.asarray(full.flown, float).reshape(-1, 3), max_points)

    def pick(a: list[Any]) -> list[Any]:
        return [a[i] for i in idx] if a else []

    return full.model_copy(update={"flown": flown.tolist(), "t": pick(full.t), "xte": pick(full.xte),
                                   "window": pick(full.window), "leg": pick(full.leg)})


def _note(what: str, exc: Exception, d: Path) -> str:
    """A message about the flight's files that names them by their base name, never the
    server's folders."""
    return scrub(f"{what}: {exc}".replace(str(d) + "/", "").replace(str(d), "the flight's folder"))


def _profile(row: dict[str, Any]) -> Profile:

    return Profile.from_json((row.get("request") or {}).get("profile"))


def _done_series(row: dict[str, Any], plan: dict[str, Any], m: CorridorMap | None, d: Path,
                 max_points: int | None) -> SeriesOut:

    try:
        res = replay_tlog(d / "flight.tlog", plan["result"], corridor_map=m, profile=_profile(row),
                          uav_radius=plan["result"].get("uav_radius"))
    except (FlightError, ValueError) as exc:
        return SeriesOut(flight_id=row["id"], status=row["status"], complete=False, flown=[],
                         note=_note("cannot read the flight's telemetry log", exc, d))
    a = res.analysis
    idx = np.arange(len(a.t))
    max_points = max_points or max(len(idx), len(a.flown_map), 1)
    if len(idx) > max_points:
        idx = np.unique(np.linspace(0, len(idx) - 1, max_points).round().astype(int))
    insp = [{"index": w["index"], "kind": w["kind"], "t_closest_s": w["t_closest_s"], "closest_3d_m": w["closest_3d_m"],
             "within_acceptance": w["within_acceptance"]}
            for w in res.report["waypoints"] if w["kind"] in ("start", "inspection", "end")]
    return SeriesOut(flight_id=row["id"], status=row["status"], complete=True,
                     flown=np.round(_decimate(a.flown_map, max_points), 3).tolist(),
                     t=np.round(a.t[idx], 3).tolist(), xte=np.round(a.xte[idx], 4).tolist(),
                     window=np.round(a.window_map[idx], 3).tolist() if a.window_map is not None else [],
                     leg=a.leg[idx].astype(int).tolist(), threshold_m=TARGET_MAX_XTE_M, inspection=insp)


class _Followers:
    """The tlog followers of the flights being watched, by tlog path: at most ``kept`` (the
    least recently asked dropped first), one caller at a time per follower (the endpoint runs
    in a thread pool; two pages may ask at once), dropped when the flight ends."""

    def __init__(self, kept: int) -> None:
        self.kept = kept
        self._lock = threading.Lock()
        self._by_path: OrderedDict[Path, tuple[threading.Lock, TlogFollower]] = OrderedDict()

    def flight(self, path: Path) -> TlogFlight:
        with self._lock:
            entry = self._by_path.pop(path, None) or (threading.Lock(), TlogFollower(path))
            self._by_path[path] = entry
            while len(self._by_path) > self.kept:
                self._by_path.popitem(last=False)
        lock, follower = entry
        with lock:
            return follower.flight()

    def drop(self, path: Path) -> None:
        with self._lock:
            self._by_path.pop(path, None)


_FOLLOWERS = _Followers(kept=4)  # running flights watched at once (each keeps its streams in memory)


def _live_series(row: dict[str, Any], plan: dict[str, Any], m: CorridorMap | None, d: Path,
                 max_points: int) -> SeriesOut:
    """The track so far, read from the tlog the flight is writing (followed: a partial last
    record is left for the next read); a failed or cancelled flight's, whole."""

    base = {"flight_id": row["id"], "status": row["status"], "complete": False}
    try:
        tlog = d / "flight.tlog"
        fl = read_tlog(tlog) if row["status"] in TERMINAL else _FOLLOWERS.flight(tlog)
        mission, _, _ = load_mission_for_replay(plan["result"], fl, corridor_map=m, profile=_profile(row))
    except (FlightError, ValueError, OSError) as exc:
        return SeriesOut(**base, flown=[], note=_note("waiting for telemetry", exc, d))
    tr = fl.track
    air = tr.airborne() if len(tr) else np.zeros(0, bool)
    pts = tr.pos[air] if air.any() else tr.pos[:0]
    flown = mission.local_to_map(pts, home=tr.home) if len(pts) else np.zeros((0, 3))
    t = tr.t[air] if air.any() else tr.t[:0]
    keep = _decimate(np.arange(len(flown)), max_points)
    xte = polyline_distance(flown[keep], np.asarray(plan["result"]["waypoints"], float)) if len(keep) else np.zeros(0)
    return SeriesOut(**base, flown=np.round(flown[keep], 3).tolist(), t=np.round(t[keep], 3).tolist(),
                     xte=np.round(xte, 4).tolist(), threshold_m=TARGET_MAX_XTE_M,
                     note="live: distance to the planned path" if len(flown) else "not airborne yet")
