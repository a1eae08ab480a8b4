"""``PlanResult``: a planned route and the ``path.json`` document (format ``corridor-path/1``).

``path.json`` holds the joined path (start, every leg's waypoints, inspection points, end) in
metres ENU, the map/scene it was planned on, the fixed points and their indices in the path,
the cost and its breakdown, the reference lower bound and the run's convergence curve. It is
what ``corridor plan`` writes, ``corridor fly``/``replay`` read and the service stores.

``cost`` is F of the joined path (``breakdown["cost"]``: dense sampling, the true turn at each
fixed point counted once). ``cost_legs`` is the sum of the legs' objectives, what the
algorithms minimised (each leg charges the turn at its ends against the neighbouring chords,
so a turn at an inspection point appears on both legs); ``curve[-1]`` equals it. Documents
written before ``cost_legs`` existed carried the sum of the legs in ``cost``; reading one
gives ``cost_legs = cost``.

``required_clearance`` (None, or the clearance a plan made for flight keeps wherever the corridor
has room: UAV radius + the vehicle's tracking margin) and ``low_clearance``: every stretch of the
path below it, one ``planner.safety.Place`` per stretch (``narrow``: the corridor has no room
for it there), measured with the same clearance as ``breakdown["min_clearance"]``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mapping.jsonable import json_safe
from planner.errors import PlanError
from planner.safety import Place

FORMAT = "corridor-path/1"
_BREAKDOWN_KEYS = ("F1", "F2", "F3", "min_clearance", "feasible", "length")


@dataclass
class PlanResult:
    path: np.ndarray  # (M, 3) metres ENU, start ... end
    fixed_index: list[int]  # index in path of each fixed point
    fixed_points: np.ndarray  # (K + 2, 3)
    cost: float  # F of the joined path
    breakdown: dict[str, Any]
    curve: list[float]
    evaluations: int
    wall_s: float  # wall time of the optimisation (legs), without the lower bound
    algorithm: str = "gspsode"
    seed: int | None = 0
    map: str = "map"
    scene: str | None = None
    safety_distance: float = 0.5
    uav_radius: float = 0.25
    lower_bound: float | None = None
    leg_lower_bounds: list[float | None] | None = None  # per leg; None for a leg without a reference path
    #: per leg, the grid reference path whose length is its lower bound (``LegReference.as_dict``),
    #: None when the lower bound was not computed
    reference: list[dict[str, Any]] | None = None
    legs: list[dict[str, Any]] = field(default_factory=list)  # per leg: cost, evaluations, wall_s, feasible
    stopped: bool = False
    settings: dict[str, Any] = field(default_factory=dict)  # population, iterations, n_waypoints, weights, init
    cost_legs: float | None = None  # sum of the legs' objectives (what the optimisers minimised)
    required_clearance: float | None = None  # clearance kept wherever the corridor has room (a plan for flight)
    low_clearance: list[Place] = field(default_factory=list)  # stretches below required_clearance
    #: the map file the plan was planned on, when it is not a scene (relative to the path.json's
    #: folder or absolute): what ``corridor fly`` / ``mission export`` / ``replay`` load
    map_file: str | None = None

    @property
    def feasible(self) -> bool:
        return bool(self.breakdown.get("feasible", False))

    @property
    def length(self) -> float:
        return float(self.breakdown.get("length", float("nan")))

    def summary(self) -> dict[str, Any]:
        """The ``corridor plan --json`` summary."""
        return {"cost": self.cost, "cost_legs": self.cost_legs, "breakdown": self.breakdown, "feasible": self.feasible,
                "length": self.length, "lower_bound": self.lower_bound,
                "min_clearance": self.breakdown.get("min_clearance"), "evaluations": self.evaluations,
                "wall_s": self.wall_s}

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "map": self.map, "scene": self.scene, "frame": "ENU",
                "algorithm": self.algorithm, "seed": self.seed,
                "fixed_points": np.asarray(self.fixed_points, float).tolist(),
                "fixed_index": [int(i) for i in self.fixed_index],
                "waypoints": np.asarray(self.path, float).tolist(), "cost": float(self.cost),
                "cost_legs": None if self.cost_legs is None else float(self.cost_legs),
                "breakdown": json_safe(self.breakdown), "lower_bound": self.lower_bound,
                "leg_lower_bounds": self.leg_lower_bounds,
                "min_clearance": json_safe(self.breakdown.get("min_clearance")),
                **({"reference": json_safe(self.reference)} if self.reference is not None else {}),
                "safety_distance": self.safety_distance, "uav_radius": self.uav_radius,
                "curve": [float(c) for c in self.curve], "evaluations": int(self.evaluations),
                "wall_s": float(self.wall_s), "legs": json_safe(self.legs), "stopped": self.stopped,
                "settings": json_safe(self.settings), "required_clearance": self.required_clearance,
                "low_clearance": [p.as_dict() for p in self.low_clearance],
                **({"map_file": self.map_file} if self.map_file else {})}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PlanResult:
        """Read a ``path.json`` document as a plan result: ``read_path_points``' rules, and the
        result's own fields (format, fixed points, cost, breakdown) required; PlanError saying
        which field is wrong."""
        if not isinstance(d, dict):
            raise PlanError(f"path document must be a JSON object, got {type(d).__name__}")
        if d.get("format") != FORMAT:  # a plan result names its format; a hand-written path may not
            raise PlanError(f"not a path document: format is {d.get('format')!r}, expected {FORMAT!r}")
        for key in ("fixed_points", "fixed_index", "cost", "breakdown"):
            if key not in d:
                raise PlanError(f"path document: missing field {key!r}")
        path, idx = read_path_points(d)
        fixed = _points(d["fixed_points"], "fixed_points")
        if len(idx) != len(fixed):
            raise PlanError("path document: fixed_index must list one index into waypoints per fixed point")
        if not np.allclose(path[idx], fixed, atol=1e-6):
            raise PlanError("path document: waypoints at fixed_index differ from fixed_points")
        bd = d["breakdown"]
        if not isinstance(bd, dict) or any(k not in bd for k in _BREAKDOWN_KEYS):
            raise PlanError(f"path document: breakdown must hold {', '.join(_BREAKDOWN_KEYS)}")
        return cls(path=path, fixed_index=list(idx), fixed_points=fixed, cost=float(d["cost"]),
                   breakdown=dict(bd), curve=[float(c) for c in d.get("curve", [])],
                   evaluations=int(d.get("evaluations", 0)), wall_s=float(d.get("wall_s", 0.0)),
                   algorithm=str(d.get("algorithm", "")), seed=d.get("seed"), map=str(d.get("map", "map")),
                   scene=d.get("scene"), safety_distance=float(d.get("safety_distance", 0.5)),
                   uav_radius=float(d.get("uav_radius", 0.25)), lower_bound=d.get("lower_bound"),
                   leg_lower_bounds=d.get("leg_lower_bounds"), reference=d.get("reference"),
                   legs=list(d.get("legs", [])),
                   stopped=bool(d.get("stopped", False)), settings=dict(d.get("settings", {})),
                   cost_legs=float(d["cost_legs"]) if d.get("cost_legs") is not None else float(d["cost"]),
                   required_clearance=_optional_float(d.get("required_clearance"), "required_clearance"),
                   low_clearance=_places(d.get("low_clearance", [])),
                   map_file=str(d["map_file"]) if d.get("map_file") else None)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_json(), indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> PlanResult:
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise PlanError(f"{path}: cannot read path file ({exc})") from exc
        return cls.from_json(d)


def read_path_points(d: object, name: str = "path document") -> tuple[np.ndarray, list[int]]:
    """The waypoints and fixed indices of a ``corridor-path/1`` document: the one reader of them,
    shared by ``PlanResult.from_json`` and ``flight.mission.PlannedPath`` (which flies, exports
    and replays a path). What a path to fly needs, no more: ``format`` may be absent (a
    hand-written or exported path) but is ``corridor-path/1`` when given; ``frame`` absent or ENU
    (any case); ``waypoints`` at least two finite [x, y, z]; ``fixed_index`` (default: the first
    and the last waypoint) strictly increasing indices into them. PlanError naming the field."""
    if not isinstance(d, dict):
        raise PlanError(f"{name}: a path document must be a JSON object, got {type(d).__name__}")
    if "waypoints" not in d:
        raise PlanError(f"{name}: no 'waypoints' (is this a corridor path.json?)")
    if d.get("format", FORMAT) != FORMAT:
        raise PlanError(f"{name}: format {d.get('format')!r} is not {FORMAT}")
    if str(d.get("frame", "ENU")).upper() != "ENU":
        raise PlanError(f"{name}: frame {d.get('frame')!r} is not ENU")
    try:
        w = np.asarray(d["waypoints"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PlanError(f"{name}: waypoints are not numbers: {exc}") from exc
    if w.ndim != 2 or w.shape[1] != 3 or len(w) < 2:
        raise PlanError(f"{name}: waypoints must be a list of at least 2 [x, y, z] points, got shape {w.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(w), axis=1))
    if bad.size:
        raise PlanError(f"{name}: waypoint {int(bad[0])} is not finite: {w[bad[0]].tolist()}")
    return w, _fixed_index(d.get("fixed_index"), len(w), name)


def _fixed_index(v: object, n: int, name: str) -> list[int]:
    if v is None:
        return [0, n - 1]
    if not isinstance(v, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in v):
        raise PlanError(f"{name}: fixed_index must be a list of integers, got {v!r}")
    if any(i < 0 or i >= n for i in v):
        raise PlanError(f"{name}: fixed_index {v} has entries outside 0..{n - 1}")
    if any(b <= a for a, b in zip(v, v[1:], strict=False)):
        raise PlanError(f"{name}: fixed_index {v} must be strictly increasing")
    return list(v)


def _optional_float(v: object, name: str) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise PlanError(f"path document: {name} must be a number of metres or null, got {v!r}")
    return float(v)


def _places(v: object) -> list[Place]:
    if not isinstance(v, list):
        raise PlanError("path document: low_clearance must be a list of places")
    try:
        return [Place.from_dict(p) for p in v]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise PlanError(f"path document: low_clearance entries need segment, start, end, clearance_m, "
                        f"required_m, narrow ({exc})") from exc


def _points(v: object, name: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PlanError(f"path document: {name} must be a list of [x, y, z] ({exc})") from exc
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < 2 or not np.isfinite(a).all():
        raise PlanError(f"path document: {name} must be at least two finite [x, y, z], got shape {a.shape}")
    return a
