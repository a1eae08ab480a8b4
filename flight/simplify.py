"""Fewer waypoints where the planned path is straight, so PX4 flies long smooth segments.

The planner returns N waypoints per leg whatever the leg's shape (150 for scene 1's 74 m). PX4's
FlightTaskAuto plans every waypoint as a corner: it slows for it, switches at its acceptance
circle and re-plans the next segment, so a dense, nearly straight path is flown as a chain of
small corrections. Ramer-Douglas-Peucker per leg (between fixed points, which always stay)
keeps a chord only when

* every dropped waypoint lies within ``tolerance_m`` of it (the flown polyline stays within the
  tolerance of the plan), and
* with a map, the chord keeps at least the clearance the plan had there: the smaller of the
  plan's own minimum over the span it replaces and the safety distance.
"""
from __future__ import annotations

import numpy as np

from flight.polyline import polyline_samples
from mapping.defaults import DEFAULT_SAFETY_DISTANCE_M
from mapping.interface import CorridorMap


def _distances_to_chord(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    L2 = float(ab @ ab)
    u = np.zeros(len(p)) if L2 < 1e-12 else np.clip((p - a) @ ab / L2, 0.0, 1.0)
    d: np.ndarray = np.linalg.norm(p - (a + u[:, None] * ab), axis=1)
    return d


def _chord_keeps_clearance(w: np.ndarray, i: int, j: int, corridor_map: CorridorMap, safety_distance: float) -> bool:
    chord = polyline_samples(w[[i, j]])
    orig = polyline_samples(w[i:j + 1])
    need = min(float(np.min(corridor_map.clearance(orig, method="linear"))), safety_distance) - 1e-3
    return float(np.min(corridor_map.clearance(chord, method="linear"))) >= need


def _simplify_span(w: np.ndarray, i: int, j: int, keep: set[int], tol: float, corridor_map: CorridorMap | None,
                   safety: float) -> None:
    if j - i < 2:
        return
    d = _distances_to_chord(w[i + 1:j], w[i], w[j])
    k = int(np.argmax(d))
    if d[k] <= tol and (corridor_map is None or _chord_keeps_clearance(w, i, j, corridor_map, safety)):
        return
    split = i + 1 + (k if d[k] > tol else (j - i - 2) // 2)
    keep.add(split)
    _simplify_span(w, i, split, keep, tol, corridor_map, safety)
    _simplify_span(w, split, j, keep, tol, corridor_map, safety)


def simplify_waypoints(waypoints: np.ndarray, fixed_index: list[int], tolerance_m: float, *, corridor_map: CorridorMap | None = None,
                       safety_distance: float = DEFAULT_SAFETY_DISTANCE_M) -> tuple[np.ndarray, list[int], list[int]]:
    """(kept waypoints, their fixed_index, kept indices into ``waypoints``)."""
    w = np.asarray(waypoints, dtype=np.float64)
    fixed = sorted({int(i) for i in fixed_index} | {0, len(w) - 1})
    keep = set(fixed)
    for a, b in zip(fixed[:-1], fixed[1:], strict=False):
        _simplify_span(w, a, b, keep, float(tolerance_m), corridor_map, float(safety_distance))
    kept = sorted(keep)
    pos = {old: new for new, old in enumerate(kept)}
    return w[kept], [pos[int(i)] for i in fixed_index], kept
