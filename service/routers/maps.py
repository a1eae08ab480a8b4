"""``/maps``: the benchmark scenes, uploaded point clouds (multipart) and box maps (JSON)."""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import ValidationError
from starlette.datastructures import UploadFile

from mapping import Map, MapError
from mapping.loaders import POINT_CLOUD_SUFFIXES, load_points
from service.dependencies import get_maps, get_settings, get_store, require_token
from service.schemas import ERRORS, BoxesMapRequest, MapInfo, MapList, VoxelsOut
from service.store import new_id

router = APIRouter(prefix="/maps", tags=["maps"])

FORMATS = sorted({v for v in POINT_CLOUD_SUFFIXES.values()})

_UPLOAD_DOC = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {"schema": {
                "type": "object", "required": ["file"],
                "properties": {
                    "file": {"type": "string", "format": "binary", "description": "point cloud: PLY, PCD, XYZ, PTS or NPY"},
                    "resolution": {"type": "number", "exclusiveMinimum": 0, "maximum": 10, "default": 0.1,
                                   "description": "voxel edge in metres"},
                    "name": {"type": "string", "maxLength": 80},
                    "format": {"type": "string", "enum": FORMATS, "description": "overrides the file name's suffix"},
                }}},
            "application/json": {"schema": {"$ref": "#/components/schemas/BoxesMapRequest"}},
        },
    }
}


def map_info(row: dict, octree: dict | None = None) -> MapInfo:
    s = row["summary"]
    return MapInfo(id=row["id"], name=row["name"], kind=row["kind"], bounds=s["bounds"], resolution=s["resolution"],
                   shape=s["shape"], cells=s["cells"], occupied_cells=s["occupied_cells"],
                   octree=octree or row.get("octree"), scene=row.get("scene"), created=row["created"])


@router.get("", response_model=MapList, summary="list maps")
def list_maps(store=Depends(get_store)) -> MapList:
    return MapList(maps=[map_info(r) for r in store.list_maps()])


@router.post("", status_code=201, response_model=MapInfo, responses={**ERRORS, 415: ERRORS[400]}, openapi_extra=_UPLOAD_DOC,
             dependencies=[Depends(require_token)], summary="upload a point cloud (multipart) or send boxes (JSON)")
async def create_map(request: Request, settings=Depends(get_settings), maps=Depends(get_maps)) -> MapInfo:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > settings.max_upload_bytes:
        raise HTTPException(413, f"upload of {int(length):,} bytes is over the limit of {settings.max_upload_bytes:,} bytes")
    if ctype == "application/json":
        body = await request.body()
        if len(body) > settings.max_upload_bytes:
            raise HTTPException(413, f"body of {len(body):,} bytes is over the limit of {settings.max_upload_bytes:,} bytes")
        try:
            req = BoxesMapRequest.model_validate_json(body)
        except ValidationError as exc:
            raise HTTPException(422, json.loads(exc.json(include_url=False, include_context=False))) from None
        row = await run_in_threadpool(_boxes_map, req, settings, maps)
        return map_info(row)
    if ctype != "multipart/form-data":
        raise HTTPException(415, f"POST /maps takes multipart/form-data (a point-cloud file) or application/json "
                                 f"(boxes), got content type {ctype or 'none'!r}")
    try:
        form = await request.form(max_files=1, max_fields=8)
    except Exception as exc:  # malformed multipart
        raise HTTPException(400, f"could not read the multipart form: {exc}") from None
    try:
        upload = form.get("file")
        if not isinstance(upload, UploadFile):
            raise HTTPException(422, [{"loc": ["body", "file"], "msg": "a point-cloud file is required in form field 'file'",
                                       "type": "missing"}])
        resolution = _form_float(form.get("resolution"), "resolution", 0.1)
        if not 0 < resolution <= 10:
            raise HTTPException(422, [{"loc": ["body", "resolution"], "msg": "must be > 0 and <= 10 metres",
                                       "type": "value_error", "input": resolution}])
        fmt = form.get("format") or None
        if fmt is not None and (not isinstance(fmt, str) or fmt.lower().lstrip(".") not in FORMATS):
            raise HTTPException(422, [{"loc": ["body", "format"], "msg": f"must be one of {FORMATS}", "type": "enum"}])
        fname = Path(upload.filename or "upload").name
        name = str(form.get("name") or Path(fname).stem or "upload")[:80]
        suffix = Path(fname).suffix.lower()
        if fmt is None and suffix not in POINT_CLOUD_SUFFIXES:
            raise HTTPException(400, f"file {fname!r}: unknown point-cloud format {suffix or '(no suffix)'}; "
                                     f"use one of {', '.join(sorted(POINT_CLOUD_SUFFIXES))} or send 'format'")
        tmpdir = settings.data_dir / "uploads"
        tmpdir.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=tmpdir, suffix=suffix or f".{fmt}", delete=False) as fh:
            size = 0
            while chunk := await upload.read(1 << 20):
                size += len(chunk)
                if size > settings.max_upload_bytes:
                    fh.close()
                    Path(fh.name).unlink(missing_ok=True)
                    raise HTTPException(413, f"file {fname!r} is over the limit of {settings.max_upload_bytes:,} bytes")
                fh.write(chunk)
            tmp = Path(fh.name)
        try:
            row = await run_in_threadpool(_points_map, tmp, fname, fmt, name, resolution, settings, maps)
        finally:
            tmp.unlink(missing_ok=True)
        return map_info(row)
    finally:
        await form.close()


def _form_float(v, field: str, default: float) -> float:
    if v is None or v == "":
        return default
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise HTTPException(422, [{"loc": ["body", field], "msg": "must be a number", "type": "float_parsing",
                                   "input": str(v)[:40]}]) from None
    if not np.isfinite(f):
        raise HTTPException(422, [{"loc": ["body", field], "msg": "must be a finite number", "type": "finite_number"}])
    return f


def _check_cells(lo: np.ndarray, hi: np.ndarray, res: float, limit: int, what: str) -> None:
    shape = np.maximum(np.ceil((hi - np.floor(lo / res) * res) / res - 1e-9), 1)
    cells = float(np.prod(shape))
    if cells > limit:
        raise HTTPException(413, f"{what}: {np.round(hi - lo, 2).tolist()} m at {res} m resolution needs "
                                 f"{int(cells):,} voxels, over the server's limit of {limit:,}; use a coarser "
                                 "resolution or crop the cloud")


def _points_map(tmp: Path, fname: str, fmt: str | None, name: str, resolution: float, settings, maps) -> dict:
    try:
        pts = load_points(tmp, fmt)
    except MapError as exc:
        raise MapError(str(exc).replace(tmp.name, fname)) from None
    _check_cells(pts.min(axis=0) - resolution, pts.max(axis=0) + resolution, resolution, settings.max_voxels,
                 f"file {fname!r}")
    m = Map.from_points(pts, resolution, name=name, max_cells=settings.max_voxels)
    return maps.add(new_id("map"), m, "points")


def _boxes_map(req: BoxesMapRequest, settings, maps) -> dict:
    b = np.asarray(req.bounds, float)
    if np.any(b[1] <= b[0]):
        raise MapError(f"bounds: max must be > min on every axis, got {b.tolist()}")
    _check_cells(b[0], b[1], req.resolution, settings.max_voxels, "boxes map")
    m = Map.from_boxes([bx.model_dump() for bx in req.boxes], b, req.resolution, name=req.name,
                       max_cells=settings.max_voxels)
    return maps.add(new_id("map"), m, "boxes")


def _get_row(store, map_id: str) -> dict:
    row = store.get_map(map_id)
    if row is None:
        raise HTTPException(404, f"map {map_id!r} not found (GET /maps lists them)")
    return row


@router.get("/{map_id}", response_model=MapInfo, responses=ERRORS, summary="bounds, resolution, occupied cells, octree stats")
def get_map(map_id: str, store=Depends(get_store), maps=Depends(get_maps)) -> MapInfo:
    row = _get_row(store, map_id)
    return map_info(row, octree=maps.octree(map_id))


@router.get("/{map_id}/voxels", response_model=VoxelsOut, responses=ERRORS, summary="decimated occupied-voxel centres")
def get_voxels(map_id: str, max_points: int = Query(20_000, ge=1, le=500_000, description="at most this many centres"),
               store=Depends(get_store), maps=Depends(get_maps)) -> VoxelsOut:
    _get_row(store, map_id)
    return VoxelsOut(**maps.voxels(map_id, max_points))
