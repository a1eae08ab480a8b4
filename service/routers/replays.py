"""``/replays``: score a recorded flight (a ``.tlog``) against a done plan, no vehicle needed:
any plan of this service, on any of its maps (scene, uploaded or boxes: the service hands the
plan's map to the replay). A replay that fails leaves nothing behind."""
from __future__ import annotations

import shutil
from pathlib import Path

from fastapi import APIRouter, File, Form, HTTPException, Query, Response, UploadFile
from fastapi.concurrency import run_in_threadpool

from service.dependencies import AUTH, MapsDep, SettingsDep, StoreDep
from service.schemas import ERRORS, ReplayInfo, ReplayList, ReplayOut
from service.store import Status, new_id

router = APIRouter(prefix="/replays", tags=["replays"], dependencies=AUTH)


@router.post("", status_code=201, response_model=ReplayOut, responses=ERRORS,
             summary="tracking report of a .tlog against a plan")
async def create_replay(settings: SettingsDep, store: StoreDep, maps: MapsDep,
                        tlog: UploadFile = File(..., description="MAVLink telemetry log (.tlog)"),
                        plan_id: str = Form(..., min_length=1, max_length=80)) -> ReplayOut:
    plan = store.get_plan(plan_id)
    if plan is None:
        raise HTTPException(404, f"plan_id: plan {plan_id!r} not found")
    if plan["status"] != Status.done:
        raise HTTPException(409, f"plan_id: plan {plan_id!r} is {plan['status']}, not done")
    rid = new_id("replay")
    out = settings.data_dir / "replays" / rid
    out.mkdir(parents=True, exist_ok=True)
    try:
        dst = out / "flight.tlog"
        with open(dst, "wb") as fh:
            await run_in_threadpool(shutil.copyfileobj, tlog.file, fh, 1 << 20)
        if dst.stat().st_size == 0:
            raise HTTPException(400, "tlog: the uploaded file is empty")
        try:
            m = maps.load(plan["map_id"])
        except KeyError:  # the map was deleted: the report goes without clearances
            m = None
        report = await run_in_threadpool(_replay, dst, plan["result"], out, m)
        store.add_replay(rid, plan_id, report, str(out))
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)  # a failed replay keeps nothing
        raise
    return ReplayOut(id=rid, plan_id=plan_id, report=report)


def _replay(tlog: Path, plan_doc: dict, out: Path, m) -> dict:
    from flight.errors import FlightError
    from flight.replay import replay_tlog

    from service.flight_runner import report_dict

    try:
        rep = replay_tlog(tlog, plan_doc, out_dir=out, map=m)
    except FlightError as exc:  # name the upload, not the server's folder
        raise type(exc)(str(exc).replace(str(tlog), "tlog").replace(str(out), "")) from None
    except (ValueError, OSError, KeyError, IndexError) as exc:
        raise HTTPException(400, f"tlog: not a readable MAVLink telemetry log for this plan ({type(exc).__name__})") from None
    doc = report_dict(rep.report)
    doc.get("source", {}).pop("tlog", None)  # a server path
    return doc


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
    from service.retention import delete_replay as purge

    purge(store, Path(settings.data_dir), replay_id)
    return Response(status_code=204)
