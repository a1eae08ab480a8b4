"""The clearance the reference search reads: exact per-segment minimum over the voxels crossed.

A ``ClearanceSource`` is anything with a voxel grid (``origin``, ``resolution``) and a
nearest-voxel ``clearance``: a dense map (its whole distance field) or a leg of the route
(``LegClearance``: the leg's own field, the one its cost reads, border included; a dense leg's
``DenseLegSpace`` also gives its grid to the dense search). One clearance: a reference path is
measured on its leg's field, so a path the reference calls clear is clear under the leg's cost
(the cost's samples lie in the voxels the exact segment check reads).
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from mapping.interface import ClearanceMethod
from planner.encoding import _jit
from planner.problem import LegProblem


class ClearanceSource(Protocol):
    """What the search and the shortcutting read: a voxel grid and its nearest-voxel clearance."""

    @property
    def origin(self) -> np.ndarray: ...

    @property
    def resolution(self) -> float: ...

    def clearance(self, points: np.ndarray, method: ClearanceMethod = "nearest") -> np.ndarray: ...


class DenseSpace(ClearanceSource, Protocol):
    """What the dense search reads besides the clearance: the grid's shape and its centre
    distances (a dense map, or a dense leg's ``DenseLegSpace``)."""

    @property
    def shape(self) -> tuple[int, ...]: ...

    def distance_grid(self) -> np.ndarray | None: ...


class LegClearance:
    """A leg's region as a ``ClearanceSource``: clearance is the leg's own field (its region's
    border is an obstacle), exactly what the leg's cost sees."""

    def __init__(self, leg: LegProblem) -> None:
        self.leg = leg
        self.resolution = float(leg.resolution)
        self.origin = leg.origin
        self.name = f"leg {leg.index}"

    def clearance(self, points: np.ndarray, method: ClearanceMethod = "nearest") -> np.ndarray:  # noqa: ARG002 (the interface's signature)
        return self.leg.clearance(points)


class DenseLegSpace(LegClearance):
    """A dense leg's region as the dense search reads a map: its centre-distance grid (the
    leg's own field, border folded in), shape, origin and clearance."""

    def __init__(self, leg: LegProblem) -> None:
        super().__init__(leg)
        self._field = leg.dense_field()
        self.shape = tuple(int(v) for v in self._field.shape)

    def distance_grid(self) -> np.ndarray:
        return self._field


def segment_min_clearance(m: ClearanceSource, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact minimum of the nearest-voxel clearance over every voxel each segment a[k]-b[k]
    ((K, 3) each) passes through: the segment is cut at every voxel-boundary crossing and the
    clearance read at each piece's midpoint and at both ends (no sampling step that could clip a
    voxel corner between samples). The query points come from one compiled pass
    (``_crossing_points``): the numpy version's dozens of small array operations per call were
    most of the reference search's CPU (its elastic band calls this thousands of times a plan)."""
    a = np.ascontiguousarray(np.atleast_2d(np.asarray(a, dtype=np.float64)))
    b = np.ascontiguousarray(np.atleast_2d(np.asarray(b, dtype=np.float64)))
    K = len(a)
    if K == 0:
        return np.full(0, np.inf)
    pts, starts = _crossing_points(a, b, np.asarray(m.origin, dtype=np.float64), float(m.resolution))
    clear = np.asarray(m.clearance(pts, "nearest"), dtype=np.float64)
    return np.minimum.reduceat(clear, starts)


@_jit
def _crossing_points(a: np.ndarray, b: np.ndarray, o: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray]:
    """The points ``segment_min_clearance`` reads, segment by segment: the midpoints of the
    pieces between consecutive voxel-boundary crossings (and the ends, t = 0 and 1), then both
    end points exactly; and the index of each segment's first point (for ``reduceat``)."""
    K = a.shape[0]
    counts = np.empty(K, dtype=np.int64)
    total = 0
    for k in range(K):
        n = 0
        for ax in range(3):
            n += abs(int(math.floor((b[k, ax] - o[ax]) / res)) - int(math.floor((a[k, ax] - o[ax]) / res)))
        counts[k] = n + 3  # n + 1 pieces, two end points
        total += n + 3
    pts = np.empty((total, 3))
    starts = np.empty(K, dtype=np.int64)
    q = 0
    for k in range(K):
        starts[k] = q
        n = counts[k] - 3
        t = np.empty(n + 2)
        t[0] = 0.0
        t[1] = 1.0
        c = 2
        for ax in range(3):
            ia = int(math.floor((a[k, ax] - o[ax]) / res))
            ib = int(math.floor((b[k, ax] - o[ax]) / res))
            d = b[k, ax] - a[k, ax]
            for r in range(abs(ib - ia)):
                idx = ia + 1 + r if ib > ia else ia - r
                v = ((o[ax] + idx * res) - a[k, ax]) / d
                t[c] = min(max(v, 0.0), 1.0)
                c += 1
        t.sort()
        for i in range(n + 1):
            tm = 0.5 * (t[i + 1] + t[i])
            for ax in range(3):
                pts[q, ax] = a[k, ax] + (b[k, ax] - a[k, ax]) * tm
            q += 1
        for ax in range(3):
            pts[q, ax] = a[k, ax]
            pts[q + 1, ax] = b[k, ax]
        q += 2
    return pts, starts
