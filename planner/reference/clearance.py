"""The clearance the reference search reads: exact per-segment minimum over the voxels crossed.

A ``ClearanceSource`` is anything with a voxel grid (``origin``, ``resolution``) and a
nearest-voxel ``clearance``: a dense map (its whole distance field) or a leg of the route
(``LegClearance``: the leg's own field, the one its cost reads, border included; a dense leg's
``DenseLegSpace`` also gives its grid to the dense search). One clearance: a reference path is
measured on its leg's field, so a path the reference calls clear is clear under the leg's cost
(the cost's samples lie in the voxels the exact segment check reads).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from mapping.interface import ClearanceMethod


class ClearanceSource(Protocol):
    """What the search and the shortcutting read: a voxel grid and its nearest-voxel clearance."""

    @property
    def origin(self) -> np.ndarray: ...

    @property
    def resolution(self) -> float: ...

    def clearance(self, points: np.ndarray, method: ClearanceMethod = "nearest") -> np.ndarray: ...


class LegClearance:
    """A leg's region as a ``ClearanceSource``: clearance is the leg's own field (its region's
    border is an obstacle), exactly what the leg's cost sees."""

    def __init__(self, leg) -> None:
        self.leg = leg
        self.resolution = float(leg.resolution)
        self.origin = leg.origin
        self.name = f"leg {leg.index}"

    def clearance(self, points: np.ndarray, method: ClearanceMethod = "nearest") -> np.ndarray:  # noqa: ARG002 (the interface's signature)
        return self.leg.clearance(points)


class DenseLegSpace(LegClearance):
    """A dense leg's region as the dense search reads a map: its centre-distance grid (the
    leg's own field, border folded in), shape, origin and clearance."""

    def __init__(self, leg) -> None:
        super().__init__(leg)
        self._field = leg.dense_field()
        self.shape = tuple(int(v) for v in self._field.shape)

    def distance_grid(self) -> np.ndarray:
        return self._field


def segment_min_clearance(m: ClearanceSource, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact minimum of the nearest-voxel clearance over every voxel each segment a[k]-b[k]
    ((K, 3) each) passes through: the segment is cut at every voxel-boundary crossing and the
    clearance read at each piece's midpoint and at both ends (no sampling step that could clip a
    voxel corner between samples)."""
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    K = len(a)
    o, res = m.origin, m.resolution
    ia = np.floor((a - o) / res).astype(np.int64)
    ib = np.floor((b - o) / res).astype(np.int64)
    d = b - a
    ts = [np.zeros(K), np.ones(K)]
    segs = [np.arange(K), np.arange(K)]
    for ax in range(3):
        n = np.abs(ib[:, ax] - ia[:, ax])
        if not n.any():
            continue
        seg = np.repeat(np.arange(K), n)
        first = np.concatenate([[0], np.cumsum(n)[:-1]])
        rank = np.arange(n.sum()) - np.repeat(first, n)  # 0 .. n-1 within the segment
        up = (ib[seg, ax] > ia[seg, ax])
        plane_idx = np.where(up, ia[seg, ax] + 1 + rank, ia[seg, ax] - rank)
        plane = o[ax] + plane_idx * res
        ts.append(np.clip((plane - a[seg, ax]) / d[seg, ax], 0.0, 1.0))
        segs.append(seg)
    t = np.concatenate(ts)
    seg = np.concatenate(segs)
    order = np.lexsort((t, seg))
    t, seg = t[order], seg[order]
    same = seg[1:] == seg[:-1]
    tm = 0.5 * (t[1:] + t[:-1])[same]
    sm = seg[1:][same]
    tt = np.concatenate([tm, np.zeros(K), np.ones(K)])
    ss = np.concatenate([sm, np.arange(K), np.arange(K)])
    pts = a[ss] + d[ss] * tt[:, None]
    pts[-K:] = b  # the end points exactly
    clear = m.clearance(pts, "nearest")
    out = np.full(K, np.inf)
    np.minimum.at(out, ss, clear)
    return out
