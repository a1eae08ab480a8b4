"""The API contract: request and response bodies as pydantic models (they generate
``/openapi.json``). Numbers are finite, points are ``[x, y, z]`` metres in the map's ENU frame."""
from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from planner import ALGORITHMS
from planner.algorithms import min_population
from service.problem_details import Problem, responses
from service.store import Status

Finite = Annotated[float, Field(allow_inf_nan=False)]
MAX_COORD_M = 1e6  # a coordinate beyond 1000 km is a typo (and 1e308 overflows the voxel count)
Coord = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_COORD_M, le=MAX_COORD_M)]
Point = Annotated[list[Coord], Field(min_length=3, max_length=3, description="[x, y, z] metres, map frame (ENU)")]
MIN_RESOLUTION_M, MAX_RESOLUTION_M = 0.001, 1.0  # a voxel edge of 1 mm - 1 m (5e-324 passed gt=0, and overflowed)


def _resolution_in_range(v: float) -> float:
    """The message names the whole range (pydantic's ge/le would name one bound)."""
    if not MIN_RESOLUTION_M <= v <= MAX_RESOLUTION_M:
        raise ValueError(f"resolution must be between {MIN_RESOLUTION_M:g} m (1 mm) and {MAX_RESOLUTION_M:g} m, "
                         f"got {v:g}")
    return v


Resolution = Annotated[float, Field(allow_inf_nan=False, description="voxel edge in metres, 1 mm - 1 m",
                                    json_schema_extra={"minimum": MIN_RESOLUTION_M, "maximum": MAX_RESOLUTION_M}),
                       AfterValidator(_resolution_in_range)]
PlanStatus = Status
FlightStatus = Status


def _algorithms() -> tuple[str, ...]:
    try:

        names = tuple(ALGORITHMS)
        return names or ("gspsode",)
    except Exception:  # planner not importable: the request is still validated when it runs
        return ("gspsode",)


ALGORITHM_NAMES = _algorithms()
Algorithm = Literal[ALGORITHM_NAMES]  # type: ignore[valid-type]  # a Literal of names known at import (the registry)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


# -- maps ----------------------------------------------------------------------------------
class Box(Strict):
    min: Point
    max: Point


class BoxesMapRequest(Strict):
    """A map made of solid axis-aligned boxes inside ``bounds``."""

    name: str = Field("boxes", min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.\- ]+$")
    resolution: Resolution = 0.1
    bounds: Annotated[list[Point], Field(min_length=2, max_length=2, description="[[xmin,ymin,zmin],[xmax,ymax,zmax]]")]
    boxes: Annotated[list[Box], Field(min_length=1, max_length=10_000)]


class SceneInfo(BaseModel):
    start: Point
    inspection_points: list[Point]
    end: Point
    safety_distance: float
    uav_radius: float
    description: str = ""


class OctreeInfo(BaseModel):
    model_config = ConfigDict(extra="allow")
    depth: int
    nodes: int
    leaf_nodes: int
    internal_nodes: int


class MapInfo(BaseModel):
    id: str
    name: str
    kind: Literal["scene", "points", "boxes"]
    bounds: list[list[float]] = Field(description="[[xmin,ymin,zmin],[xmax,ymax,zmax]] metres")
    resolution: float
    shape: list[int]
    cells: int
    occupied_cells: int
    octree: OctreeInfo | None = Field(None, description="octree statistics (computed on first GET /maps/{id})")
    scene: SceneInfo | None = Field(None, description="the benchmark mission of a scene map")
    created: float
    dust_points_removed: int | None = Field(None, description="isolated points (dust in the air) the upload's "
                                                              "dust filter removed; null: not a scan, or the filter was off")


class MapList(BaseModel):
    maps: list[MapInfo]


class VoxelsOut(BaseModel):
    id: str
    total_occupied: int
    count: int
    step: int = Field(description="decimation: one centre per step^3 block of voxels")
    voxel_size: float
    centres: list[list[float]]


# -- plans ---------------------------------------------------------------------------------
class PlanRequest(Strict):
    """A planning job. On a scene map, ``start``/``inspection_points``/``end`` default to the
    scene's mission; on any other map ``start`` and ``end`` are required."""

    map_id: str = Field(min_length=1, max_length=80)
    start: Point | None = None
    inspection_points: Annotated[list[Point], Field(max_length=200)] | None = None
    end: Point | None = None
    algorithm: Algorithm = "gspsode"
    population: int = Field(40, ge=2, le=2000, description="at least the algorithm's minimum (gspsode: 8)")
    iterations: int = Field(40, ge=1, le=10_000)
    waypoints: int = Field(25, ge=1, le=500, description="free waypoints per leg (the planner's n_waypoints; the paper's N = 25)")
    weights: dict[str, Finite] | None = Field(None, description="cost weights (planner.CostWeights fields)")
    seed: int = Field(0, ge=0, le=2**32 - 1)
    safety_distance: Finite | None = Field(None, ge=0, le=10)
    uav_radius: Finite | None = Field(None, ge=0, le=5)
    required_clearance: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)] | Literal["none"] | None = Field(
        None, description="clearance (m) the plan keeps wherever the corridor has room, a hard constraint of the cost; "
                          "default: UAV radius + the flight profile's tracking margin (a plan made for flight); "
                          "'none': the paper's cost alone. Where the corridor has no room the result lists the places "
                          "(low_clearance)")
    time_limit_s: Finite | None = Field(None, gt=0, description="fail the job after this long (capped by the server)")

    @field_validator("population")
    @classmethod
    def _population_fits_the_algorithm(cls, v: int, info: ValidationInfo) -> int:
        """The algorithm's own minimum, so a plan it cannot run is refused here, not in a worker."""
        algo = info.data.get("algorithm")
        need = min_population(algo) if algo else None  # algo is a registry name (the Literal checked it)
        if need is not None and v < need:
            raise ValueError(f"{algo} needs a population of at least {need}")
        return v


class PlanSpec(BaseModel):
    """A plan request as the server resolved and stored it (``service.plan_requests``): the
    mission's fixed points filled in from the scene, every default decided. Stored as JSON in
    the plan's row and read back as this model by the job (``service.jobs``), the views and
    ``GET /plans/{id}`` (``request``), so a field is named and typed in one place."""

    model_config = ConfigDict(extra="forbid")
    map_id: str
    scene: str | None = Field(description="the scene's name when the map is a scene, else null")
    fixed_points: list[Point] = Field(min_length=2, description="start, inspection points, end")
    algorithm: str
    population: int
    iterations: int
    waypoints: int
    weights: dict[str, float]
    seed: int
    safety_distance: float
    uav_radius: float
    time_limit_s: float
    required_clearance: float | None = Field(None, description="null: the paper's cost alone (and plans stored "
                                                               "before the field existed)")


class PlanAccepted(BaseModel):
    id: str
    status: PlanStatus


class PlanResultOut(BaseModel):
    """The ``path.json`` document (format ``corridor-path/1``) plus the headline numbers."""

    model_config = ConfigDict(extra="allow")
    waypoints: list[list[float]]
    fixed_index: list[int]
    cost: float | None
    breakdown: dict[str, Any]
    lower_bound: float | None = None
    min_clearance: float | None = None
    reference: list[dict[str, Any]] | None = Field(None, description="per leg, the grid reference path the job "
                                                   "searched (GET /plans/{id}/reference serves it)")
    curve: list[float | None] = []
    evaluations: int | None = None
    wall_s: float | None = None


class PlanOut(BaseModel):
    id: str
    map_id: str
    status: PlanStatus
    progress: float = Field(ge=0, le=1)
    best_cost: float | None = None
    error: str | None = None
    attempts: int = 0
    created: float
    started: float | None = None
    finished: float | None = None
    request: PlanSpec | None = None
    result: PlanResultOut | None = None
    workers: list[int | str] | None = Field(None, description="the workers that ran its legs: process ids (local "
                                            "backend), or \"node id/worker id\" (Ray)")


class PlanList(BaseModel):
    plans: list[PlanOut]
    limit: int = 50
    offset: int = 0


# -- vehicles and flights ------------------------------------------------------------------
class VehicleOut(BaseModel):
    name: str
    kind: Literal["sim", "px4-sitl", "mavlink"]
    url: str
    description: str = ""
    busy: bool = Field(description="a flight is running on it")


class VehicleList(BaseModel):
    vehicles: list[VehicleOut]


class FlightRequest(Strict):
    plan_id: str = Field(min_length=1, max_length=80)
    vehicle: str = Field("sim", min_length=1, max_length=40)
    profile: dict[str, Any] | None = Field(None, description="flight.Profile fields (speed, radii, holds, ...)")
    accept_places: list[Annotated[int, Field(ge=0, le=100_000)]] = Field(
        default_factory=list, max_length=10_000,
        description="segment indices of the plan's low-clearance places (closer to obstacles than UAV radius + the "
                    "vehicle's tracking margin) the operator accepts to fly; a place not listed makes POST /flights "
                    "answer 409 with the places. Recorded in the flight's report (clearance_check)")

    gps: Literal["on", "off"] = Field("on", description="'off' (px4-sitl vehicles): fly GPS-denied on the simulated "
                                                         "LiDAR localisation (docs/gps-denied.md)")
    odometry: dict[str, Any] | None = Field(None, description="with gps 'off': the localisation's error model, "
                                                              "flight.odometry_model.OdometryErrorModel fields "
                                                              "(default: map-based localisation)")


class LowClearancePlace(BaseModel):
    segment: int = Field(description="index i of the plan's path segment waypoints[i] -> waypoints[i+1]")
    start: list[float] = Field(description="[x, y, z] map frame, metres: first point below the requirement")
    end: list[float] = Field(description="[x, y, z]: last point below the requirement")
    clearance_m: float = Field(description="the lowest clearance along it (the plan's own definition)")
    required_m: float = Field(description="UAV radius + the vehicle's tracking margin (+ a drifting odometry's "
                                          "margin, localisation_margin_m)")
    narrow: bool = Field(description="true: the corridor itself has no room for required_m there")


class FlightAccepted(BaseModel):
    id: str
    status: FlightStatus


class FlightOut(BaseModel):
    id: str
    plan_id: str
    vehicle: str
    status: FlightStatus
    progress: dict[str, Any] | None = Field(None, description="mission item, position while flying")
    error: str | None = None
    report: dict[str, Any] | None = Field(None, description="the tracking report when done")
    created: float
    started: float | None = None
    finished: float | None = None
    request: dict[str, Any] | None = None


class ReplayOut(BaseModel):
    id: str
    plan_id: str
    report: dict[str, Any]


class FlightList(BaseModel):
    flights: list[FlightOut]
    limit: int
    offset: int


class ReplayInfo(BaseModel):
    id: str
    plan_id: str
    created: float


class ReplayList(BaseModel):
    replays: list[ReplayInfo]


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    problem: str | None = Field(None, description="why the service is degraded (the worker pool is broken, or a "
                                                  "Ray cluster has fewer CPUs than configured)")
    backend: Literal["local", "ray"]
    workers: int
    queue_depth: int = Field(description="plans queued, not yet running")
    running_plans: int
    running_flights: int
    version: str
    reads_need_token: bool = Field(True, description="GETs other than /health and the docs need the token "
                                                     "(false when CORRIDOR_PUBLIC_READS opens them)")


ErrorOut = Problem
ERRORS = responses(400, 401, 404, 408, 409, 413, 422, 507)




__all__ = [n for n in dir() if not n.startswith("_")]
