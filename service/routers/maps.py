"""``/maps``: the benchmark scenes, uploaded point clouds (multipart) and box maps (JSON).
Parsing is ``service.uploads``'; building a map (voxels, distance field), its octree statistics
and its decimated voxels run on the worker pool (``JobManager.run_task``), never in the API
process."""
from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from service import retention
from service.dependencies import AUTH, JobsDep, MapsDep, SettingsDep, StoreDep
from service.maps import build_boxes_map, build_points_map
from service.problem_details import responses
from service.schemas import ERRORS, MAX_RESOLUTION_M, MIN_RESOLUTION_M, BoxesMapRequest, MapInfo, MapList, VoxelsOut
from service.store import Store, new_id
from service.suggested_mission import SuggestedMissionOut, suggest
from service.uploads import FORMATS, PointsUpload, read_map_request

router = APIRouter(prefix="/maps", tags=["maps"], dependencies=AUTH)

_UPLOAD_DOC = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {"schema": {
                "type": "object", "required": ["file"], "additionalProperties": False,
                "properties": {
                    "file": {"type": "string", "format": "binary", "description": "point cloud: PLY, PCD, XYZ, PTS or NPY"},
                    "resolution": {"type": "number", "minimum": MIN_RESOLUTION_M, "maximum": MAX_RESOLUTION_M,
                                   "default": 0.1, "description": "voxel edge in metres"},
                    "name": {"type": "string", "maxLength": 80, "pattern": "^[A-Za-z0-9_.\\- ]+$"},
                    "format": {"type": "string", "enum": list(FORMATS), "description": "overrides the file name's suffix"},
                    "dust_filter": {"type": "boolean", "default": True,
                                    "description": "remove isolated points (dust) before voxelising; false keeps every point"},
                }}},
            "application/json": {"schema": {"$ref": "#/components/schemas/BoxesMapRequest"}},
        },
    }
}


def map_info(row: dict[str, Any], octree: dict[str, Any] | None = None) -> MapInfo:
    s = row["summary"]
    return MapInfo(id=row["id"], name=row["name"], kind=row["kind"], bounds=s["bounds"], resolution=s["resolution"],
                   shape=s["shape"], cells=s["cells"], occupied_cells=s["occupied_cells"],
                   octree=octree or row.get("octree"), scene=row.get("scene"), created=row["created"],
                   dust_points_removed=s.get("dust_points_removed"))


@router.get("", response_model=MapList, responses=ERRORS, summary="list maps")
def list_maps(store: StoreDep) -> MapList:
    return MapList(maps=[map_info(r) for r in store.list_maps()])


@router.post("", status_code=201, response_model=MapInfo, responses={**ERRORS, **responses(415, 503, 507)},
             openapi_extra=_UPLOAD_DOC, summary="upload a point cloud (multipart) or send boxes (JSON)")
async def create_map(request: Request, settings: SettingsDep, maps: MapsDep, jobs: JobsDep) -> MapInfo:
    req = await read_map_request(request, settings.data_dir / "uploads")
    map_id = new_id("map")
    out = maps.dir / f"{map_id}.npz"
    try:
        if isinstance(req, BoxesMapRequest):
            summary = await run_in_threadpool(
                jobs.run_task, build_boxes_map, [b.model_dump() for b in req.boxes], req.bounds, req.resolution,
                req.name, settings.max_voxels, str(out))
            row = maps.add_file(map_id, out, req.name, "boxes", summary)
        else:
            summary = await run_in_threadpool(jobs.run_task, build_points_map, str(req.path), req.filename, req.fmt,
                                              req.name, req.resolution, settings.max_voxels, str(out), req.dust_filter)
            row = maps.add_file(map_id, out, req.name, "points", summary)
    except BaseException:
        out.unlink(missing_ok=True)  # built but not registered (the store was full): no file without a row
        raise
    finally:
        if isinstance(req, PointsUpload):
            req.discard()
    return map_info(row)


def _get_row(store: Store, map_id: str) -> dict[str, Any]:
    row = store.get_map(map_id)
    if row is None:
        raise HTTPException(404, f"map {map_id!r} not found (GET /maps lists them)")
    return row


@router.get("/{map_id}", response_model=MapInfo, responses=ERRORS, summary="bounds, resolution, occupied cells, octree stats")
def get_map(map_id: str, store: StoreDep, maps: MapsDep, jobs: JobsDep) -> MapInfo:
    row = _get_row(store, map_id)
    try:
        return map_info(row, octree=maps.octree(map_id, run=jobs.run_task))
    except KeyError:  # deleted while its octree was computed
        raise HTTPException(404, f"map {map_id!r} not found (deleted)") from None


@router.delete("/{map_id}", status_code=204, responses=ERRORS, summary="delete an uploaded map and its file")
def delete_map(map_id: str, store: StoreDep, maps: MapsDep) -> Response:

    retention.delete_map(store, maps, map_id)
    return Response(status_code=204)


@router.get("/{map_id}/voxels", response_model=VoxelsOut, responses=ERRORS, summary="decimated occupied-voxel centres")
def get_voxels(map_id: str, store: StoreDep, maps: MapsDep, jobs: JobsDep,
               max_points: int = Query(20_000, ge=1, le=500_000, description="at most this many centres")) -> VoxelsOut:
    _get_row(store, map_id)
    try:
        return VoxelsOut(**maps.voxels(map_id, max_points, run=jobs.run_task))
    except KeyError:  # deleted in between
        raise HTTPException(404, f"map {map_id!r} not found (deleted)") from None


@router.get("/{map_id}/suggested-mission", response_model=SuggestedMissionOut,
            responses=ERRORS, summary="a start and an end inside the map's tunnel (for maps without a mission)")
async def suggested_mission(map_id: str, store: StoreDep, maps: MapsDep) -> SuggestedMissionOut:
    if store.get_map(map_id) is None:
        raise HTTPException(404, f"map {map_id!r} not found (GET /maps lists them)")
    m = await run_in_threadpool(maps.load, map_id)
    return await run_in_threadpool(suggest, map_id, m)
