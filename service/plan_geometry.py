"""The geometry the operator page draws beside a finished plan (``GET /plans/{id}/reference`` and
``/surroundings``, ``service.routers.plans``):

- per leg, the reference shortest path the planner's lower bound measures (``planner.reference``),
  as the plan's job stored it, so a planned path can be drawn beside it;
- every occupied voxel within a distance of the planned path, at full density, with its distance
  to the path: what the path had to avoid (a column in the corridor), which a decimated view of
  the whole map thins away."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from fastapi import HTTPException
from pydantic import BaseModel, Field

from flight.polyline import polyline_distance
from mapping.grid import OnGrid
from service.schemas import PlanSpec

if TYPE_CHECKING:
    from service.maps import MapRegistry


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


def reference(row: dict[str, Any], maps: MapRegistry) -> ReferenceOut:
    """The reference paths the plan's job searched and stored with its result; a plan stored
    before results carried them has them searched now (on its stored spec)."""
    stored = (row.get("result") or {}).get("reference")
    if stored is None:
        spec = PlanSpec.model_validate(row["request"])
        try:
            m = maps.load(row["map_id"])
        except KeyError:
            raise HTTPException(404, f"map {row['map_id']!r} of plan {row['id']!r} is gone") from None
        from planner.reference import route_reference_paths  # lazy: heavy (scipy), for old plans only

        stored = [r.as_dict() for r in route_reference_paths(m, np.asarray(spec.fixed_points, float),
                                                              spec.safety_distance, spec.uav_radius)]
    legs = [LegReferenceOut(index=k, length=r["length"], clearance_used=r["clearance_used"], note=r.get("note") or "",
                            path=np.round(np.asarray(r["path"], float).reshape(-1, 3), 3).tolist())
            for k, r in enumerate(stored)]
    total = None if any(lg.length is None for lg in legs) else float(sum(lg.length for lg in legs if lg.length is not None))
    return ReferenceOut(plan_id=row["id"], length=total, legs=legs)


def surroundings(row: dict[str, Any], maps: MapRegistry, within_m: float, max_points: int) -> SurroundingsOut:
    try:
        m = maps.load(row["map_id"])
    except KeyError:
        raise HTTPException(404, f"map {row['map_id']!r} of plan {row['id']!r} is gone") from None
    if not isinstance(m, OnGrid):  # both map kinds are (``Map``, ``SparseMap``); the protocol names no grid
        raise TypeError(f"map {row['map_id']!r}: a {type(m).__name__} has no grid to read voxels from")
    g = m.grid
    line = np.asarray(row["result"]["waypoints"], float)
    lo, hi = line.min(axis=0) - within_m, line.max(axis=0) + within_m
    idx = m.occupied_indices()  # the grid's
    c = g.index_to_world(idx)
    c = c[np.all((c >= lo) & (c <= hi), axis=1)]  # the path's box first: the distance only there
    d = polyline_distance(c, line)
    near = d <= within_m
    c, d = c[near], d[near]
    order = np.argsort(d, kind="stable")[:max_points]
    return SurroundingsOut(plan_id=row["id"], within_m=within_m, total=int(near.sum()), count=len(order),
                           voxel_size=g.resolution, centres=np.round(c[order], 3).tolist(),
                           distance=np.round(d[order], 3).tolist())
