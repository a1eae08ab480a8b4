"""The map a plan was planned on, from what the user gives and what the plan names.

One resolver for every command that flies, exports or replays a plan (``corridor fly``,
``corridor mission export``, ``corridor replay``): an explicit map (a ``CorridorMap``, a scene
name or a map / point-cloud file) wins; else the plan's ``map_file`` (written by ``corridor
plan`` for a map file or scan, relative to the plan's folder), else its ``scene``, else its
``map`` when that is a file. A plan from the service names a map id: then there is no map here
and the caller falls back to the profile's takeoff altitude."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from flight.errors import FlightError
from mapping import Map, MapError, load_scene
from mapping.interface import CorridorMap
from mapping.scenes import resolve_scene_path


def load_map_ref(ref: str | Path) -> CorridorMap:
    """A scene name or a map file (``.npz`` map, or a point cloud voxelised at 0.1 m)."""

    try:
        if resolve_scene_path(str(ref)) is not None:
            return load_scene(str(ref)).map
        if Path(ref).is_file():
            return Map.from_file(ref)
    except MapError as exc:
        raise FlightError(f"cannot load the map {str(ref)!r}: {exc}") from exc
    raise FlightError(f"map {str(ref)!r} is neither a scene name nor a map file")


def plan_map(ref: CorridorMap | str | Path | None, plan: dict[str, Any] | None,
             base_dir: str | Path | None = None) -> CorridorMap | None:
    """The plan's map (see the module docstring); None when neither names one available here."""
    if ref is not None:
        return load_map_ref(ref) if isinstance(ref, (str, Path)) else ref
    if not plan:
        return None
    mf = plan.get("map_file")
    if mf:
        p = Path(str(mf))
        if not p.is_absolute() and base_dir is not None:
            p = Path(base_dir) / p
        if not p.is_file():
            raise FlightError(f"the plan's map file {str(mf)!r} is missing (looked at {p}); give --map SCENE|FILE")
        return load_map_ref(p)

    for c in (plan.get("scene"), plan.get("map")):
        if c and (resolve_scene_path(str(c)) is not None or Path(str(c)).is_file()):
            return load_map_ref(str(c))
    return None
