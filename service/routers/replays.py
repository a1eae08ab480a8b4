"""``/replays``: score a recorded flight (a ``.tlog``) against a done plan, no vehicle needed."""
from __future__ import annotations

import tempfile
from pathlib import Path

from fastapi import APIRouter, Depends, File, Form, HTTPException, UploadFile
from fastapi.concurrency import run_in_threadpool

from service.dependencies import get_settings, get_store, require_token
from service.schemas import ERRORS, ReplayOut
from service.store import new_id

router = APIRouter(prefix="/replays", tags=["replays"])


@router.post("", status_code=201, response_model=ReplayOut, responses=ERRORS, dependencies=[Depends(require_token)],
             summary="tracking report of a .tlog against a plan")
async def create_replay(tlog: UploadFile = File(..., description="MAVLink telemetry log (.tlog)"),
                        plan_id: str = Form(..., min_length=1, max_length=80),
                        settings=Depends(get_settings), store=Depends(get_store)) -> ReplayOut:
    plan = store.get_plan(plan_id)
    if plan is None:
        raise HTTPException(404, f"plan_id: plan {plan_id!r} not found")
    if plan["status"] != "done":
        raise HTTPException(409, f"plan_id: plan {plan_id!r} is {plan['status']}, not done")
    rid = new_id("replay")
    out = settings.data_dir / "replays" / rid
    out.mkdir(parents=True, exist_ok=True)
    dst = out / "flight.tlog"
    size = 0
    with open(dst, "wb") as fh:
        while chunk := await tlog.read(1 << 20):
            size += len(chunk)
            if size > settings.max_upload_bytes:
                fh.close()
                dst.unlink(missing_ok=True)
                raise HTTPException(413, f"tlog is over the limit of {settings.max_upload_bytes:,} bytes")
            fh.write(chunk)
    if size == 0:
        raise HTTPException(400, "tlog: the uploaded file is empty")
    report = await run_in_threadpool(_replay, dst, plan["result"], out)
    store.add_replay(rid, plan_id, report, str(out))
    return ReplayOut(id=rid, plan_id=plan_id, report=report)


def _replay(tlog: Path, plan_doc: dict, out: Path) -> dict:
    from flight.replay import replay_tlog

    from service.flight_runner import report_dict

    rep = replay_tlog(tlog, plan_doc, out_dir=out)
    return report_dict(rep)
