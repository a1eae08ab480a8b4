"""Geometry and time series the operator page draws, as public read-only resources (any client
may use them): the grid reference path of a plan, and a flight's flown track in the map frame
with its cross-track error over time.

- ``GET /plans/{id}/reference``: per leg, the reference shortest path the planner's lower bound
  measures (``planner.reference``), as the plan's job stored it, so a planned path can be
  drawn beside it.
- ``GET /plans/{id}/surroundings``: every occupied voxel within a distance of the planned path,
  at full density, with its distance to the path: what the path had to avoid (a column in the
  corridor), which a decimated view of the whole map thins away.
- ``GET /maps/{id}/suggested-mission``: a start and an end inside an uploaded scan's tunnel (the
  roomiest enclosed voxel of its free space near each end of its longest axis), where a bounding box's mid-line
  may run outside it.
- ``GET /flights/{id}/series``: the flown track (map frame) read from the flight's ``.tlog``
  while it flies and after; while flying, each sample's distance to the planned path; once
  done, the cross-track error per sample with its leg, computed exactly as the tracking report
  (``flight.replay``), and the inspection points' closest approach."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Query
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from flight.errors import FlightError
from flight.profile import Profile
from flight.replay import load_mission_for_replay, replay_tlog
from flight.run import TARGET_MAX_XTE_M
from flight.tlog import read_tlog
from planner.reference import route_reference_paths
from service.dependencies import get_maps, get_store
from service.routers.plans import done_plan
from service.schemas import ERRORS, PlanSpec

router = APIRouter()


class LegReferenceOut(BaseModel):
    index: int
    length: float | None = Field(description="metres; None when no path was found")
    clearance_used: float | None = None
    note: str = ""
    path: list[list[float]] = Field(description="[[x, y, z], ...] map frame (ENU) metres")


class ReferenceOut(BaseModel):
    plan_id: str
    length: float | None = Field(description="sum of the legs (None if a leg has no reference path)")
    legs: list[LegReferenceOut]


class SurroundingsOut(BaseModel):
    plan_id: str
    within_m: float
    total: int = Field(description="occupied voxels within within_m of the planned path")
    count: int = Field(description="centres returned (the nearest first when total > max_points)")
    voxel_size: float
    centres: list[list[float]] = Field(description="[[x, y, z], ...] map frame metres")
    distance: list[float] = Field(description="each centre's distance to the planned path, metres")


class SuggestedMissionOut(BaseModel):
    map_id: str
    start: list[float]
    end: list[float]
    clearance: list[float] = Field(description="clearance of start and end, metres")
    note: str = ""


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
    inspection: list[dict] = Field([], description="start, inspection and end points: kind, index, t_closest_s, closest_3d_m")
    note: str = ""


def _decimate(a: np.ndarray, n: int) -> np.ndarray:
    if len(a) <= n:
        return a
    idx = np.unique(np.linspace(0, len(a) - 1, n).round().astype(int))
    return a[idx]


@router.get("/plans/{plan_id}/reference", tags=["plans"], response_model=ReferenceOut, responses=ERRORS,
            summary="the grid reference path of each leg (what the lower bound measures)")
async def plan_reference(plan_id: str, store=Depends(get_store), maps=Depends(get_maps)) -> ReferenceOut:

    row = done_plan(store, plan_id)
    return await run_in_threadpool(_reference, row, maps)


def _reference(row: dict, maps) -> ReferenceOut:
    """The reference paths the plan's job searched and stored with its result; a plan stored
    before results carried them has them searched now (on its stored spec)."""
    stored = (row.get("result") or {}).get("reference")
    if stored is None:
        spec = PlanSpec.model_validate(row["request"])
        try:
            m = maps.load(row["map_id"])
        except KeyError:
            raise HTTPException(404, f"map {row['map_id']!r} of plan {row['id']!r} is gone") from None
        stored = [r.as_dict() for r in route_reference_paths(m, np.asarray(spec.fixed_points, float),
                                                              spec.safety_distance, spec.uav_radius)]
    legs = [LegReferenceOut(index=k, length=r["length"], clearance_used=r["clearance_used"], note=r.get("note") or "",
                            path=np.round(np.asarray(r["path"], float).reshape(-1, 3), 3).tolist())
            for k, r in enumerate(stored)]
    total = None if any(lg.length is None for lg in legs) else float(sum(lg.length for lg in legs if lg.length is not None))
    return ReferenceOut(plan_id=row["id"], length=total, legs=legs)


def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline ``line`` ((N, 3)), metres."""
    best = np.full(len(points), np.inf)
    for a, b in zip(line[:-1], line[1:], strict=False):
        ab = b - a
        u = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + u[:, None] * ab), axis=1))
    return best if len(line) > 1 else np.linalg.norm(points - line[0], axis=1)


@router.get("/plans/{plan_id}/surroundings", tags=["plans"], response_model=SurroundingsOut, responses=ERRORS,
            summary="occupied voxels near the planned path, at full density, with their distance to it")
async def plan_surroundings(plan_id: str, within_m: float = Query(1.0, gt=0, le=5),
                            max_points: int = Query(60_000, ge=1, le=500_000),
                            store=Depends(get_store), maps=Depends(get_maps)) -> SurroundingsOut:
    row = done_plan(store, plan_id)
    return await run_in_threadpool(_surroundings, row, maps, within_m, max_points)


def _surroundings(row: dict, maps, within_m: float, max_points: int) -> SurroundingsOut:
    try:
        g = maps.load(row["map_id"]).grid
    except KeyError:
        raise HTTPException(404, f"map {row['map_id']!r} of plan {row['id']!r} is gone") from None
    line = np.asarray(row["result"]["waypoints"], float)
    lo, hi = line.min(axis=0) - within_m, line.max(axis=0) + within_m
    idx = g.occupied_indices()
    c = g.index_to_world(idx)
    c = c[np.all((c >= lo) & (c <= hi), axis=1)]  # the path's box first: the distance only there
    d = _polyline_distance(c, line)
    near = d <= within_m
    c, d = c[near], d[near]
    order = np.argsort(d, kind="stable")[:max_points]
    return SurroundingsOut(plan_id=row["id"], within_m=within_m, total=int(near.sum()), count=len(order),
                           voxel_size=g.resolution, centres=np.round(c[order], 3).tolist(),
                           distance=np.round(d[order], 3).tolist())


@router.get("/maps/{map_id}/suggested-mission", tags=["maps"], response_model=SuggestedMissionOut,
            responses=ERRORS, summary="a start and an end inside the map's tunnel (for maps without a mission)")
async def suggested_mission(map_id: str, store=Depends(get_store), maps=Depends(get_maps)) -> SuggestedMissionOut:
    if store.get_map(map_id) is None:
        raise HTTPException(404, f"map {map_id!r} not found (GET /maps lists them)")
    m = await run_in_threadpool(maps.load, map_id)
    return await run_in_threadpool(_suggest, map_id, m)


def _enclosed(occ: np.ndarray) -> np.ndarray:
    """Free cells of a cross-section ``occ`` ((A, B) bool) with an occupied cell on each of
    their four sides: inside the tunnel's walls, not in the void around it."""
    def hit_before(a: np.ndarray, axis: int) -> np.ndarray:
        return np.maximum.accumulate(a, axis=axis)

    flip = lambda a, ax: np.flip(a, axis=ax)  # noqa: E731
    return (~occ & hit_before(occ, 0) & flip(hit_before(flip(occ, 0), 0), 0)
            & hit_before(occ, 1) & flip(hit_before(flip(occ, 1), 1), 1))


def _suggest(map_id: str, m) -> SuggestedMissionOut:
    """Per cross-section of the map's longest axis, from a metre in from each end towards the
    middle: the voxels enclosed by walls on their four sides that lie in the map's own free
    space (``components``: a scan's open ends and the void behind its walls are not free,
    ``mapping.enclosure``); of those within 2 m past the first cross-section that has one, the
    one with the most clearance (the map's ``clearance``, what the planner checks); the end in
    the start's piece of free space. A cross-section's own enclosure alone put the start in a
    scan's open mouth, which the planner refused ("not in the map's free space")."""
    g = m.grid
    idx = g.occupied_indices()  # dense and sparse grids alike: one cross-section at a time
    axis = int(np.argmax(g.shape))
    others = [i for i in range(3) if i != axis]
    n = g.shape[axis]

    def best_in(k: int, piece: int | None) -> tuple[np.ndarray, float, int] | None:
        sec = np.zeros([g.shape[i] for i in others], bool)
        cut = idx[idx[:, axis] == k]
        sec[cut[:, others[0]], cut[:, others[1]]] = True
        cells = np.argwhere(_enclosed(sec))
        if not len(cells):
            return None
        cells = np.insert(cells, axis, k, axis=1)
        centres = g.index_to_world(cells)
        comp = m.components(centres)
        free = comp != 0 if piece is None else comp == piece
        if not free.any():
            return None
        centres, comp = centres[free], comp[free]
        room = m.clearance(centres)
        i = int(np.argmax(room))
        return centres[i], float(room[i]), int(comp[i])

    margin = max(1, int(round(1.0 / g.resolution)))  # a metre in from each end where the map is long enough

    def search(ks, piece: int | None = None) -> tuple[np.ndarray, float, int] | None:
        """The roomiest voxel within 2 m past the first cross-section that has one (a scan's
        mouth leaves only its edges free; the middle of the tunnel is a little further in)."""
        best, last = None, None
        for k in ks:
            if last is not None and abs(k - last) > 2 * margin:
                break
            hit = best_in(k, piece)
            if hit is not None and (best is None or hit[1] > best[1]):
                best = hit
            if hit is not None and last is None:
                last = k
        return best

    first = min(margin, n // 4)
    a = search(range(first, n // 2))
    b = None if a is None else search(range(n - 1 - first, n // 2, -1), a[2])
    if a is None or b is None:  # no enclosed free cross-section: the map's centre line, said so
        mid = g.bounds.mean(axis=0)
        lo, hi = mid.copy(), mid.copy()
        lo[axis], hi[axis] = g.bounds[0][axis] + 1, g.bounds[1][axis] - 1
        return SuggestedMissionOut(map_id=map_id, start=lo.round(3).tolist(), end=hi.round(3).tolist(),
                                   clearance=[0.0, 0.0], note="no enclosed cross-section found: the bounding box's "
                                                              "mid-line, check the points")
    return SuggestedMissionOut(map_id=map_id, start=np.round(a[0], 3).tolist(), end=np.round(b[0], 3).tolist(),
                               clearance=[round(a[1], 3), round(b[1], 3)])


@router.get("/flights/{flight_id}/series", tags=["flights"], response_model=SeriesOut, responses=ERRORS,
            summary="flown track (map frame) and cross-track error over time, live while flying")
async def flight_series(flight_id: str, max_points: int = Query(3000, ge=10, le=100_000),
                        store=Depends(get_store), maps=Depends(get_maps)) -> SeriesOut:
    row = store.get_flight(flight_id)
    if row is None:
        raise HTTPException(404, f"flight {flight_id!r} not found")
    return await run_in_threadpool(_series, row, store, maps, max_points)


SERIES_FILE = "series.json"  # a done flight's whole series, computed once; every max_points is decimated from it


def _series(row: dict, store, maps, max_points: int) -> SeriesOut:
    fid, status = row["id"], row["status"]
    d = Path(row["out_dir"]) if row.get("out_dir") else None
    empty = {"flight_id": fid, "status": status, "complete": False, "flown": []}
    if d is None or not (d / "flight.tlog").is_file():
        return SeriesOut(**empty, note="no telemetry recorded yet")
    if status == "done":
        return _decimated(_full_series(row, store, maps, d), max_points)
    plan = _plan_of(row, store)
    return _live_series(row, plan, _map_of(plan, maps), d, max_points)


def _plan_of(row: dict, store) -> dict:
    plan = store.get_plan(row["plan_id"])
    if plan is None:
        raise HTTPException(404, f"flight {row['id']!r}: its plan {row['plan_id']!r} was deleted (purge) before "
                                 "this series was first computed, and the series needs the plan's path; the "
                                 f"flight's report (GET /flights/{row['id']}) and its track and tlog are still there")
    return plan


def _map_of(plan: dict, maps):
    try:
        return maps.load(plan["map_id"])
    except KeyError:
        return None


def _full_series(row: dict, store, maps, d: Path) -> SeriesOut:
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

    def pick(a: list) -> list:
        return [a[i] for i in idx] if a else []

    return full.model_copy(update={"flown": flown.tolist(), "t": pick(full.t), "xte": pick(full.xte),
                                   "window": pick(full.window), "leg": pick(full.leg)})


def _note(what: str, exc: Exception, d: Path) -> str:
    """A message about the flight's files that names them by their base name, never the
    server's folders."""
    from service.problem_details import scrub

    return scrub(f"{what}: {exc}".replace(str(d) + "/", "").replace(str(d), "the flight's folder"))


def _profile(row: dict):

    return Profile.from_json((row.get("request") or {}).get("profile"))


def _done_series(row: dict, plan: dict, m, d: Path, max_points: int | None) -> SeriesOut:

    try:
        res = replay_tlog(d / "flight.tlog", plan["result"], map=m, profile=_profile(row),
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


def _live_series(row: dict, plan: dict, m, d: Path, max_points: int) -> SeriesOut:
    """The track so far, read from the tlog the flight is writing (a partial last message is
    skipped by pymavlink's robust parsing)."""

    base = {"flight_id": row["id"], "status": row["status"], "complete": False}
    try:
        fl = read_tlog(d / "flight.tlog")
        mission, _, _ = load_mission_for_replay(plan["result"], fl, map=m, profile=_profile(row))
    except (FlightError, ValueError, OSError) as exc:
        return SeriesOut(**base, flown=[], note=_note("waiting for telemetry", exc, d))
    tr = fl.track
    air = tr.airborne() if len(tr) else np.zeros(0, bool)
    pts = tr.pos[air] if air.any() else tr.pos[:0]
    flown = mission.local_to_map(pts, home=tr.home) if len(pts) else np.zeros((0, 3))
    t = tr.t[air] if air.any() else tr.t[:0]
    keep = _decimate(np.arange(len(flown)), max_points)
    xte = _polyline_distance(flown[keep], np.asarray(plan["result"]["waypoints"], float)) if len(keep) else np.zeros(0)
    return SeriesOut(**base, flown=np.round(flown[keep], 3).tolist(), t=np.round(t[keep], 3).tolist(),
                     xte=np.round(xte, 4).tolist(), threshold_m=TARGET_MAX_XTE_M,
                     note="live: distance to the planned path" if len(flown) else "not airborne yet")
