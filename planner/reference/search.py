"""The graph search: exact Dijkstra over the 26-connected graph of a ``FreeCells`` source.

Edges join 26-adjacent free cells with their Euclidean length; ``scipy.sparse.csgraph.dijkstra``
runs all of one search's sources in one call, in compiled code (the graph of a whole scene is at
most ~1 M nodes). A fixed point enters the graph at its own cell if free, else at the nearest
free cell within three cells that it sees in a straight clear line (``attach``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from planner.reference.cells import FreeCells
from planner.reference.clearance import ClearanceSource, segment_min_clearance

# 13 "forward" offsets of the 26-neighbourhood (the other 13 are their negatives).
_OFFSETS = np.array([(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                     if (dx, dy, dz) > (0, 0, 0)], dtype=np.int64)

#: why a search found no polyline
NO_ATTACH = "an end point has no clear cell"
NOT_CONNECTED = "end points not connected"


@dataclass
class Ends:
    """One search's end points and the clearance each must see its attaching cell with."""

    a: np.ndarray
    b: np.ndarray
    need_a: float
    need_b: float


def shortest_polylines(cells: FreeCells, clear: ClearanceSource, ends: list[Ends]) -> list[np.ndarray | str]:
    """Per ``Ends``: the grid polyline a -> cell centres -> b of the shortest path, or why there
    is none (``NO_ATTACH``, ``NOT_CONNECTED``)."""
    if not len(cells):
        return [NO_ATTACH] * len(ends)
    matrix = graph(cells)
    src = [attach(clear, cells, e.a, e.need_a) for e in ends]
    dst = [attach(clear, cells, e.b, e.need_b) for e in ends]
    out: list[np.ndarray | str] = [NO_ATTACH] * len(ends)
    run = [i for i in range(len(ends)) if src[i] >= 0 and dst[i] >= 0]
    if not run:
        return out
    dist, pred = dijkstra(matrix, directed=False, indices=[src[i] for i in run], return_predecessors=True)
    for row, i in enumerate(run):
        if not np.isfinite(dist[row, dst[i]]):
            out[i] = NOT_CONNECTED
            continue
        chain = [dst[i]]
        while chain[-1] != src[i]:
            chain.append(int(pred[row, chain[-1]]))
        out[i] = np.vstack([ends[i].a, cells.centres(cells.cells[chain[::-1]]), ends[i].b])
    return out


def graph(cells: FreeCells) -> csr_matrix:
    """CSR adjacency of the free cells: 26-neighbours, weight the centres' distance."""
    rows, cols, wts = [], [], []
    for off in _OFFSETS:
        r, c = cells.neighbour_pairs(off)
        rows.append(r)
        cols.append(c)
        wts.append(np.full(len(r), cells.h * float(np.linalg.norm(off))))
    n = len(cells)
    return coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()


def attach(clear: ClearanceSource, cells: FreeCells, p: np.ndarray, need: float, radius: int = 3) -> int:
    """Graph node for a fixed point: its own coarse cell if free, else the nearest free cell within
    ``radius`` cells that the point sees in a straight line of clearance ``need``; -1 if none."""
    c = np.floor((p - cells.origin) / cells.h).astype(np.int64)
    rng = np.arange(-radius, radius + 1)
    cand = c + np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), -1).reshape(-1, 3)
    nodes = cells.node(cand)
    cand, nodes = cand[nodes >= 0], nodes[nodes >= 0]
    if not len(nodes):
        return -1
    centres = cells.centres(cand)
    order = np.argsort(np.linalg.norm(centres - p, axis=1), kind="stable")
    mc = segment_min_clearance(clear, np.repeat(p[None], len(order), 0), centres[order])
    good = np.flatnonzero(mc >= need)
    return int(nodes[order[good[0]]]) if len(good) else -1
