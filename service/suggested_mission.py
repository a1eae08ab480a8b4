"""A start and an end inside an uploaded scan's tunnel (``GET /maps/{id}/suggested-mission``,
``service.routers.maps``): the roomiest enclosed voxel of its free space near each end of its
longest axis, where a bounding box's mid-line may run outside it."""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from pydantic import BaseModel, Field

from mapping.grid import OnGrid
from mapping.interface import CorridorMap


class SuggestedMissionOut(BaseModel):
    map_id: str
    start: list[float]
    end: list[float]
    clearance: list[float] = Field(description="clearance of start and end, metres")
    note: str = ""


def _enclosed(occ: np.ndarray) -> np.ndarray:
    """Free cells of a cross-section ``occ`` ((A, B) bool) with an occupied cell on each of
    their four sides: inside the tunnel's walls, not in the void around it."""
    def hit_before(a: np.ndarray, axis: int) -> np.ndarray:
        return np.maximum.accumulate(a, axis=axis)

    def flip(a: np.ndarray, ax: int) -> np.ndarray:
        return np.flip(a, axis=ax)

    enclosed: np.ndarray = (~occ & hit_before(occ, 0) & flip(hit_before(flip(occ, 0), 0), 0)
                            & hit_before(occ, 1) & flip(hit_before(flip(occ, 1), 1), 1))
    return enclosed


def suggest(map_id: str, m: CorridorMap) -> SuggestedMissionOut:
    """Per cross-section of the map's longest axis, from a metre in from each end towards the
    middle: the voxels enclosed by walls on their four sides that lie in the map's own free
    space (``components``: a scan's open ends and the void behind its walls are not free,
    ``mapping.enclosure``); of those within 2 m past the first cross-section that has one, the
    one with the most clearance (the map's ``clearance``, what the planner checks); the end in
    the start's piece of free space. A cross-section's own enclosure alone put the start in a
    scan's open mouth, which the planner refused ("not in the map's free space")."""
    if not isinstance(m, OnGrid):  # both map kinds are (``Map``, ``SparseMap``); the protocol names no grid
        raise TypeError(f"map {map_id!r}: a {type(m).__name__} has no grid to take cross-sections of")
    g = m.grid
    idx = m.occupied_indices()  # dense and sparse grids alike (the grid's): one cross-section at a time
    axis = int(np.argmax(g.shape))
    others = [i for i in range(3) if i != axis]
    n = g.shape[axis]

    def best_in(k: int, piece: int | None) -> tuple[np.ndarray, float, int] | None:
        sec = np.zeros([g.shape[i] for i in others], bool)
        cut = idx[idx[:, axis] == k]
        sec[cut[:, others[0]], cut[:, others[1]]] = True
        cells = np.argwhere(_enclosed(sec))
        if not len(cells):
            return None
        cells = np.insert(cells, axis, k, axis=1)
        centres = g.index_to_world(cells)
        comp = m.components(centres)
        free = comp != 0 if piece is None else comp == piece
        if not free.any():
            return None
        centres, comp = centres[free], comp[free]
        room = m.clearance(centres)
        i = int(np.argmax(room))
        return centres[i], float(room[i]), int(comp[i])

    margin = max(1, int(round(1.0 / g.resolution)))  # a metre in from each end where the map is long enough

    def search(ks: Iterable[int], piece: int | None = None) -> tuple[np.ndarray, float, int] | None:
        """The roomiest voxel within 2 m past the first cross-section that has one (a scan's
        mouth leaves only its edges free; the middle of the tunnel is a little further in)."""
        best, last = None, None
        for k in ks:
            if last is not None and abs(k - last) > 2 * margin:
                break
            hit = best_in(k, piece)
            if hit is not None and (best is None or hit[1] > best[1]):
                best = hit
            if hit is not None and last is None:
                last = k
        return best

    first = min(margin, n // 4)
    a = search(range(first, n // 2))
    b = None if a is None else search(range(n - 1 - first, n // 2, -1), a[2])
    if a is None or b is None:  # no enclosed free cross-section: the map's centre line, said so
        mid = g.bounds.mean(axis=0)
        lo, hi = mid.copy(), mid.copy()
        lo[axis], hi[axis] = g.bounds[0][axis] + 1, g.bounds[1][axis] - 1
        return SuggestedMissionOut(map_id=map_id, start=lo.round(3).tolist(), end=hi.round(3).tolist(),
                                   clearance=[0.0, 0.0], note="no enclosed cross-section found: the bounding box's "
                                                              "mid-line, check the points")
    return SuggestedMissionOut(map_id=map_id, start=np.round(a[0], 3).tolist(), end=np.round(b[0], 3).tolist(),
                               clearance=[round(a[1], 3), round(b[1], 3)])
