"""``/replays``: score a recorded flight (a ``.tlog``) against a done plan, no vehicle needed:
any plan of this service, on any of its maps (scene, uploaded or boxes: the service hands the
plan's map to the replay). A replay that fails leaves nothing behind."""
from __future__ import annotations

import shutil
import struct
from pathlib import Path
from typing import Any

from fastapi import APIRouter, File, Form, HTTPException, Query, Response, UploadFile
from fastapi.concurrency import run_in_threadpool

from flight.errors import FlightError, TlogError
from flight.replay import replay_tlog
from service import retention
from service.dependencies import AUTH, JobsDep, MapsDep, SettingsDep, StoreDep
from service.diskspace import is_disk_full
from service.flight_runner import public_doc, report_dict
from service.schemas import ERRORS, ReplayInfo, ReplayList, ReplayOut
from service.store import Status, new_id
from service.workers import worker_map

router = APIRouter(prefix="/replays", tags=["replays"], dependencies=AUTH)


@router.post("", status_code=201, response_model=ReplayOut, responses=ERRORS,
             summary="tracking report of a .tlog against a plan")
async def create_replay(settings: SettingsDep, store: StoreDep, maps: MapsDep, jobs: JobsDep,
                        tlog: UploadFile = File(..., description="MAVLink telemetry log (.tlog)"),
                        plan_id: str = Form(..., min_length=1, max_length=80)) -> ReplayOut:
    """The log is parsed and scored on the worker pool (a 50 MB log is two minutes of CPU, which
    the API process must not spend), within ``replay_time_limit_s``."""
    plan = store.get_plan(plan_id)
    if plan is None:
        raise HTTPException(404, f"plan_id: plan {plan_id!r} not found")
    if plan["status"] != Status.done:
        raise HTTPException(409, f"plan_id: plan {plan_id!r} is {plan['status']}, not done")
    if jobs.disk is not None:  # the app's job manager always has it (its lifespan)
        jobs.disk.check_room(tlog.size or 0, "tlog")
    rid = new_id("replay")
    out = settings.data_dir / "replays" / rid
    out.mkdir(parents=True, exist_ok=True)
    try:
        dst = out / "flight.tlog"
        with open(dst, "wb") as fh:
            await run_in_threadpool(shutil.copyfileobj, tlog.file, fh, 1 << 20)
        check_tlog_start(dst)
        map_path = maps.path(plan["map_id"])  # None: the map was deleted, the report goes without clearances
        report = await run_in_threadpool(jobs.run_task, replay_task, str(dst), plan["result"], str(out),
                                         str(map_path) if map_path else None, timeout_s=settings.replay_time_limit_s)
        store.add_replay(rid, plan_id, report, str(out))
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)  # a failed replay keeps nothing
        raise
    return ReplayOut(id=rid, plan_id=plan_id, report=report)


MAVLINK_MAGIC = (0xFE, 0xFD)  # MAVLink 1 and 2 start-of-frame


def check_tlog_start(path: Path, window: int = 65536) -> None:
    """A tlog is 8-byte timestamps each followed by a MAVLink frame: a file without a single
    start-of-frame byte in its first 64 KB is not one (pymavlink would scan a megabyte of zeros
    for ten seconds to say so)."""
    with open(path, "rb") as fh:
        head = fh.read(window)
    if not head:
        raise HTTPException(400, "tlog: the uploaded file is empty")
    if not any(b in MAVLINK_MAGIC for b in head[8:]):
        raise HTTPException(400, f"tlog: not a MAVLink telemetry log (no MAVLink frame in its first {window // 1024} KB)")


def replay_task(tlog: str, plan_doc: dict[str, Any], out: str, map_path: str | None) -> dict[str, Any]:
    """(worker task) the tracking report of the log at ``tlog`` against the plan; errors name
    the upload ("tlog"), never the server's folder."""

    try:
        m = worker_map(map_path) if map_path else None
    except (OSError, ValueError, KeyError):  # deleted meanwhile: no clearances
        m = None
    try:
        rep = replay_tlog(Path(tlog), plan_doc, out_dir=Path(out), corridor_map=m)
    except FlightError as exc:
        raise type(exc)(str(exc).replace(tlog, "tlog").replace(out, "")) from None
    except (ValueError, OSError, KeyError, IndexError, struct.error) as exc:
        if isinstance(exc, OSError) and is_disk_full(exc):
            raise
        raise TlogError(f"tlog: not a readable MAVLink telemetry log for this plan ({type(exc).__name__})") from None
    doc = report_dict(rep.report)
    doc.get("source", {}).pop("tlog", None)  # a server path
    public: dict[str, Any] = public_doc(doc, {out: "", str(Path(out).resolve()): ""})
    return public


@router.get("", response_model=ReplayList, responses=ERRORS, summary="replays, newest first")
def list_replays(store: StoreDep, limit: int = Query(50, ge=1, le=500), offset: int = Query(0, ge=0, le=10**9),
                 plan_id: str | None = Query(None, max_length=80)) -> ReplayList:
    return ReplayList(replays=[ReplayInfo(**{k: r[k] for k in ("id", "plan_id", "created")})
                               for r in store.list_replays(limit, offset, plan_id)])


@router.get("/{replay_id}", response_model=ReplayOut, responses=ERRORS, summary="a replay's tracking report")
def get_replay(replay_id: str, store: StoreDep) -> ReplayOut:
    row = store.get_replay(replay_id)
    if row is None:
        raise HTTPException(404, f"replay {replay_id!r} not found")
    return ReplayOut(id=row["id"], plan_id=row["plan_id"], report=row["report"])


@router.delete("/{replay_id}", status_code=204, responses=ERRORS, summary="delete a replay and its files")
def delete_replay(replay_id: str, store: StoreDep, settings: SettingsDep) -> Response:

    retention.delete_replay(store, Path(settings.data_dir), replay_id)
    return Response(status_code=204)
