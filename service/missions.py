"""``GET /plans/{id}/mission``: a finished plan as MAVLink mission items, a QGroundControl
``.plan`` or WPL 110. The flight profile's fields are query parameters (``flight.profile.Profile`` is
the source of truth; its nested ``extra_params`` is left to ``POST /flights``)."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, Literal

from fastapi import HTTPException
from fastapi.responses import JSONResponse, PlainTextResponse
from pydantic import BaseModel, ConfigDict, Field, create_model

from flight.files import export_plan, export_wpl
from flight.geo import PX4_SITL_HOME, GeoPoint
from flight.mission import Mission, build_mission, map_home
from flight.mission_items import items_to_json
from flight.profile import Profile

if TYPE_CHECKING:
    from service.maps import MapRegistry

MissionFormat = Literal["mavlink", "plan", "wpl"]

def _profile_query_model() -> type[BaseModel]:
    fields: dict[str, Any] = {"format": (MissionFormat, Field(
        "mavlink", description="mavlink (items JSON) | plan (QGroundControl) | wpl (QGC WPL 110)"))}
    for name, f in Profile.model_fields.items():
        if name == "extra_params":
            continue
        ann: Any = Annotated[(f.annotation, *f.metadata)] if f.metadata else f.annotation  # keep gt/le bounds
        fields[name] = (ann | None, Field(None, description=f.description))
    fields["home_lat"] = (float | None, Field(None, ge=-90, le=90, allow_inf_nan=False,
                                                 description="vehicle home latitude, degrees (default: the map's georeference, else PX4 SITL's home)"))
    fields["home_lon"] = (float | None, Field(None, ge=-180, le=180, allow_inf_nan=False, description="home longitude, degrees"))
    fields["home_alt"] = (float | None, Field(None, ge=-1000, le=10000, allow_inf_nan=False, description="home altitude AMSL, metres"))
    return create_model("ProfileQuery", __config__=ConfigDict(extra="forbid"), **fields)


if TYPE_CHECKING:
    class MissionQuery(BaseModel):
        """What mypy sees of the model built at import: the field read by name here."""

        format: MissionFormat
else:
    MissionQuery = _profile_query_model()


def _checked_numbers(q: BaseModel) -> dict[str, Any]:

    out: dict[str, Any] = {}
    for k, v in q.model_dump().items():
        if isinstance(v, float) and not math.isfinite(v):
            raise HTTPException(422, [{"loc": ["query", k], "msg": "must be a finite number", "type": "finite_number"}])
        out[k] = v
    return out


def build_for_plan(plan_row: dict[str, Any], q: BaseModel, maps: MapRegistry | None = None) -> tuple[Mission, Profile]:
    """(Mission, profile) for a done plan with the query's profile and home."""

    vals = _checked_numbers(q)
    vals.pop("format", None)
    home_q = {k: vals.pop(k) for k in ("home_lat", "home_lon", "home_alt")}
    profile = Profile.create(**{k: v for k, v in vals.items() if v is not None})
    doc = plan_row["result"]
    m = None
    if maps is not None:
        try:
            m = maps.load(plan_row["map_id"])
        except KeyError:
            m = None
    geo = None
    if home_q["home_lat"] is not None or home_q["home_lon"] is not None:
        if home_q["home_lat"] is None or home_q["home_lon"] is None:
            raise HTTPException(400, "home_lat and home_lon must be given together")
        home = GeoPoint(home_q["home_lat"], home_q["home_lon"], home_q["home_alt"] or 0.0)
    else:
        georef_home, geo = map_home(m, doc)  # the map's georeference, when it has one
        home = georef_home or PX4_SITL_HOME
    return build_mission(doc, profile, home, corridor_map=m, georeference=geo), profile


def mission_response(plan_row: dict[str, Any], q: MissionQuery,
                     maps: MapRegistry | None = None) -> JSONResponse | PlainTextResponse:

    mission, _ = build_for_plan(plan_row, q, maps)
    fmt = q.format
    name = f"{plan_row['id']}"
    if fmt == "mavlink":
        return JSONResponse({"plan_id": plan_row["id"], "home": mission.home.as_dict(), "items": items_to_json(mission.items)})
    if fmt == "plan":
        doc = export_plan(mission)
        return JSONResponse(doc, headers={"Content-Disposition": f'attachment; filename="{name}.plan"'})
    text = export_wpl(mission)
    return PlainTextResponse(text, headers={"Content-Disposition": f'attachment; filename="{name}.waypoints"'})
