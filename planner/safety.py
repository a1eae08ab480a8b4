"""Where a path keeps less clearance than required: the places a flight must not go unasked.

One clearance definition for the whole product (issue 15: the flight warning said 0.23 m where
the plan said 0.25 m because it sampled the map's *trilinear* field while the plan reports the
cost's *nearest-voxel* field). The definition is the planner cost's (``planner.problem``):

- clearance at a point = the map's centre distance at the voxel holding the point, minus half a
  voxel (``Map.clearance(method="nearest")``; dense and sparse maps alike), capped by the
  distance to the map's border (unknown space is not safe: the cost's ``region_field`` folds the
  border in the same way), 0 outside the map;
- sampled along each segment ``w_i -> w_i+1`` at ``i * L / n``, ``n = ceil(L / h)`` with the
  cost's spacing h = half a voxel, plus the path's last point.

So ``min(clearance_along(m, path).clearance)`` equals the plan's reported ``min_clearance``
(``RouteProblem.breakdown``) on the same map, except that it also checks the path's end point
(the kernel's last sample is just before it): it can only be lower, never higher.

How far this is from the exact distance to the nearest occupied voxel: the centre distance is
1-Lipschitz, so the nearest-voxel value can overstate the exact clearance by at most half a
voxel diagonal (``NEAREST_BOUND_FACTOR * resolution``, 0.087 m at 0.1 m voxels) and the trilinear
value (flight report's flown-track clearance) agrees with the exact one to a few mm. A caller
that needs a guaranteed bound on the exact distance adds ``nearest_bound(m)`` to its
requirement; the planner's hard constraint and the refusal to fly use the plan's own figure, so
the number a user reads is the number that was checked.

``narrow``: whether the corridor itself has room for the requirement at a place. Around every
sample of the place, rays are cast in the plane perpendicular to the segment (16 directions, up
to ``NARROW_SEARCH_M``) and stop at the first occupied voxel (so they do not count free space on
the far side of a wall); if on some sample the largest clearance any ray sees is below the
requirement, no path could keep it there: the place is narrow. Otherwise the plan could have
kept the requirement (the corridor has a wider cross-section within reach).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mapping.interface import CorridorMap

#: half a voxel diagonal, in voxels: how much a nearest-voxel clearance may overstate the exact one
NEAREST_BOUND_FACTOR = 0.5 * math.sqrt(3.0)
#: how far across the corridor ``narrow`` looks for a cross-section point with the required clearance
NARROW_SEARCH_M = 3.0
_RAYS = 16


@dataclass(frozen=True)
class Place:
    """A stretch of a path that keeps less clearance than required."""

    segment: int  #: index i of the path segment waypoints[i] -> waypoints[i+1]
    start: tuple[float, float, float]  #: first sample below the requirement (map frame, m)
    end: tuple[float, float, float]  #: last sample below the requirement (map frame, m)
    clearance_m: float  #: the lowest clearance along it
    required_m: float
    narrow: bool  #: True: the corridor has no room for required_m there; False: the plan could have kept it

    def as_dict(self) -> dict[str, Any]:
        return {"segment": self.segment, "start": list(self.start), "end": list(self.end),
                "clearance_m": self.clearance_m, "required_m": self.required_m, "narrow": self.narrow}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Place:
        return cls(segment=int(d["segment"]), start=_triple(d["start"]), end=_triple(d["end"]),
                   clearance_m=float(d["clearance_m"]), required_m=float(d["required_m"]), narrow=bool(d["narrow"]))


@dataclass(frozen=True)
class Samples:
    """The points a path's clearance is checked at, with their segment and clearance."""

    points: np.ndarray  # (S, 3)
    segment: np.ndarray  # (S,) int: index of the segment each sample lies on
    clearance: np.ndarray  # (S,) metres


def _triple(v: Any) -> tuple[float, float, float]:  # any iterable of three numbers
    a = [float(x) for x in v]
    return (a[0], a[1], a[2])


def sample_spacing(m: CorridorMap) -> float:
    """The cost's sample spacing on map ``m``: half a voxel."""
    return 0.5 * float(m.resolution)


def nearest_bound(m: CorridorMap) -> float:
    """Metres by which the product's clearance may overstate the exact distance to an obstacle on ``m``."""
    return NEAREST_BOUND_FACTOR * float(m.resolution)


def clearance(m: CorridorMap, points: np.ndarray) -> np.ndarray:
    """The product's clearance (module docstring) at points (..., 3): nearest voxel, minus half a
    voxel, capped by the distance to the map's border, 0 outside."""
    pts = np.asarray(points, dtype=np.float64)
    flat = pts.reshape(-1, 3)
    res = float(m.resolution)
    c = np.asarray(m.clearance(flat, method="nearest"), dtype=np.float64).reshape(-1)
    k = np.floor((flat - np.asarray(m.origin)) * (1.0 / res))
    n = np.asarray(m.shape, dtype=np.float64)
    border = (np.minimum(k, n - 1 - k).min(axis=1) + 0.5) * res  # centre -> border, as region_field
    kept: np.ndarray = np.maximum(np.minimum(c, border), 0.0).reshape(pts.shape[:-1])
    return kept


def clearance_along(m: CorridorMap, waypoints: np.ndarray, spacing: float | None = None) -> Samples:
    """The path's samples (the cost's sampling, see the module docstring) and their clearance."""
    w = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    h = sample_spacing(m) if spacing is None else float(spacing)
    pts, seg = [], []
    for i in range(len(w) - 1):
        d = w[i + 1] - w[i]
        L = float(np.linalg.norm(d))
        n = max(int(math.ceil(L / h)), 1)
        pts.append(w[i] + (np.arange(n) / n)[:, None] * d)
        seg.append(np.full(n, i))
    pts.append(w[-1:])
    seg.append(np.array([max(len(w) - 2, 0)]))
    P = np.concatenate(pts)
    return Samples(points=P, segment=np.concatenate(seg).astype(np.int64), clearance=clearance(m, P))


def min_clearance(m: CorridorMap, waypoints: np.ndarray) -> float:
    """The path's lowest clearance (the plan's ``min_clearance``, its end point included)."""
    return float(clearance_along(m, waypoints).clearance.min())


def low_clearance_places(m: CorridorMap, waypoints: np.ndarray, required_m: float,
                         fixed_points: np.ndarray | None = None) -> list[Place]:
    """Every stretch of the path ``waypoints`` (M, 3) whose clearance is below ``required_m``, one
    ``Place`` per run of consecutive low samples within a segment, in path order.

    ``fixed_points`` (K, 3), optional: the mission's points. One that itself has less than the
    requirement forces every path through it to have less nearby: clearance grows at most one
    metre per metre, so samples within (required - its clearance) + one voxel of it count as
    narrow too."""
    w = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    req = float(required_m)
    s = clearance_along(m, w)
    low = s.clearance < req
    if not low.any():
        return []
    forced = _forced_near_fixed_points(m, s.points, req, fixed_points)
    places = []
    idx = np.flatnonzero(low)
    breaks = np.flatnonzero((np.diff(idx) > 1) | (np.diff(s.segment[idx]) != 0)) + 1
    for run in np.split(idx, breaks):
        seg = int(s.segment[run[0]])
        direction = w[min(seg + 1, len(w) - 1)] - w[seg]
        places.append(Place(segment=seg, start=_triple(s.points[run[0]]), end=_triple(s.points[run[-1]]),
                            clearance_m=float(s.clearance[run].min()), required_m=req,
                            narrow=bool(forced[run].any() or _cross_section_room(m, s.points[run], direction).min() < req)))
    return places


def _forced_near_fixed_points(m: CorridorMap, points: np.ndarray, req: float, fixed_points: np.ndarray | None) -> np.ndarray:
    """(S,) bool: samples that no path through the fixed points could keep ``req`` at (see
    ``low_clearance_places``)."""
    out = np.zeros(len(points), dtype=bool)
    if fixed_points is None:
        return out
    fp = np.asarray(fixed_points, dtype=np.float64).reshape(-1, 3)
    cf = clearance(m, fp)
    res = float(m.resolution)
    for p, c in zip(fp[cf < req], cf[cf < req], strict=True):
        out |= np.linalg.norm(points - p, axis=1) <= (req - c) + res
    return out


def _cross_section_room(m: CorridorMap, points: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Per point (K, 3): the largest clearance seen along rays in the plane perpendicular to
    ``direction`` (up to ``NARROW_SEARCH_M``, each ray stopping at the first occupied voxel)."""
    u = _perpendicular_basis(direction)
    ang = np.arange(_RAYS) * (2 * math.pi / _RAYS)
    dirs = np.cos(ang)[:, None] * u[0] + np.sin(ang)[:, None] * u[1]  # (R, 3)
    step = 0.25 * float(m.resolution)
    t = np.arange(0.0, NARROW_SEARCH_M + step, step)  # (T,)
    out = np.empty(len(points))
    for k, p in enumerate(points):
        q = p[None, None, :] + t[None, :, None] * dirs[:, None, :]  # (R, T, 3)
        c = clearance(m, q)
        blocked = np.cumsum(c <= 0.0, axis=1) > 0  # at or past the first obstacle along the ray
        out[k] = float(np.where(blocked, 0.0, c).max())
    return out


def _perpendicular_basis(direction: np.ndarray) -> np.ndarray:
    """Two unit vectors perpendicular to ``direction`` (and to each other)."""
    d = np.asarray(direction, dtype=np.float64)
    n = float(np.linalg.norm(d))
    d = np.array([1.0, 0.0, 0.0]) if n < 1e-12 else d / n
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    a = np.cross(d, helper)
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(d, a)])
