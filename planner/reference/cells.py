"""Free-cell sources of the graph search: which coarse cells keep a clearance, and their lookup.

The search runs on cells of ``coarsen``^3 voxels; a cell is free when *every* voxel in it keeps
the threshold (block minimum of the clearance), so a segment between two 26-adjacent free cell
centres stays clear. Two sources hold the same cells in the same (lexicographic) order:

* ``DenseCells``: a dense centre-distance grid (a map's whole field, or a crop of it), with only
  the 26-connected components that hold the given seed points kept (``scipy.ndimage.label``):
  the solid volume between tunnels, which a surface scan leaves "free", never enters the graph.
* ``BrickCells``: a bricked leg field (a sparse map's leg: 8^3 bricks where there is free
  space), every free cell of its bricks.

Both can relax the threshold near given points (an end point that is itself closer than the
threshold: the UAV radius within a few safety distances of it, the rest keeps the threshold).
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from planner.encoding import _jit

#: (point (3,), radius metres) pairs within which a cell needs only the relaxed threshold
Relax = list[tuple[np.ndarray, float]]
#: (lo, hi) fine voxel index corners of a crop of a grid
Box = tuple[np.ndarray, np.ndarray]


class FreeCells:
    """Free coarse cells of one search: edge ``h`` metres, grid ``origin`` (cell (0, 0, 0)'s
    corner), ``cells`` (n, 3) coarse indices in lexicographic order (node i is cells[i])."""

    def __init__(self, coarsen: int, h: float, origin: np.ndarray, cells: np.ndarray) -> None:
        self.coarsen = int(coarsen)
        self.h = float(h)
        self.origin = origin
        self.cells = cells

    def __len__(self) -> int:
        return len(self.cells)

    def centres(self, cells: np.ndarray) -> np.ndarray:
        """Metres of the centres of coarse cells (K, 3)."""
        centres: np.ndarray = self.origin + (cells + 0.5) * self.h
        return centres

    def node(self, cells: np.ndarray) -> np.ndarray:
        """Node index of each coarse cell (K, 3); -1 where the cell is not free (or off the grid)."""
        raise NotImplementedError

    def neighbour_pairs(self, off: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) node pairs with cells[j] = cells[i] + off, i increasing."""
        raise NotImplementedError


class DenseCells(FreeCells):
    """Free cells of a dense grid, looked up through a coarse grid of node indices."""

    def __init__(self, coarsen: int, h: float, origin: np.ndarray, node_of: np.ndarray) -> None:
        super().__init__(coarsen, h, origin, np.argwhere(node_of >= 0))
        self.node_of = node_of
        self.shape = np.asarray(node_of.shape)

    def node(self, cells: np.ndarray) -> np.ndarray:
        ok = np.all((cells >= 0) & (cells < self.shape), axis=1)
        out = np.full(len(cells), -1, dtype=np.int64)
        out[ok] = self.node_of[tuple(cells[ok].T)]
        return out

    def neighbour_pairs(self, off: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        shape = self.node_of.shape
        src = tuple(slice(max(0, -o), s - max(0, o)) for o, s in zip(off, shape, strict=True))
        dst = tuple(slice(max(0, o), s - max(0, -o)) for o, s in zip(off, shape, strict=True))
        a, b = self.node_of[src], self.node_of[dst]
        sel = (a >= 0) & (b >= 0)
        return a[sel], b[sel]


class BrickCells(FreeCells):
    """Free cells of a bricked field, looked up by binary search of their linear indices."""

    def __init__(self, coarsen: int, h: float, origin: np.ndarray, cells: np.ndarray, extent: np.ndarray) -> None:
        self.extent = extent  # the coarse grid's shape (cells per axis)
        ids = (cells[:, 0] * extent[1] + cells[:, 1]) * extent[2] + cells[:, 2]
        order = np.argsort(ids)
        self.ids = ids[order]
        super().__init__(coarsen, h, origin, cells[order])

    def node(self, cells: np.ndarray) -> np.ndarray:
        cs = self.extent
        ok = np.all((cells >= 0) & (cells < cs), axis=1)
        lin = (cells[:, 0] * cs[1] + cells[:, 1]) * cs[2] + cells[:, 2]
        pos = np.minimum(np.searchsorted(self.ids, lin), len(self.ids) - 1)
        return np.where(ok & (self.ids[pos] == lin), pos, -1)

    def neighbour_pairs(self, off: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nb = self.node(self.cells + off)
        sel = nb >= 0
        return np.flatnonzero(sel), nb[sel]


def dense_free_cells(centre_distance: np.ndarray, origin: np.ndarray, resolution: float, thr: float, f: int,
                     seed_points: np.ndarray, box: Box | None = None, relax: Relax | None = None,
                     relaxed_thr: float | None = None) -> DenseCells:
    """Free cells of a dense centre-distance grid (first voxel's corner at ``origin``) at
    clearance ``thr`` in the components that contain the cells within two cells of
    ``seed_points`` (K, 3) metres; ``box`` crops the grid to fine index corners (lo, hi)."""
    bmc = block_min_clearance(centre_distance, resolution, f, box)
    free = bmc >= thr
    h = resolution * f
    origin = origin + (0 if box is None else np.asarray(box[0]) * resolution)
    for p, rad in relax or []:
        free |= (bmc >= relaxed_thr) & _cells_within(origin, h, bmc.shape, p, rad)
    seeds = np.floor((seed_points - origin) / h).astype(np.int64)
    ring = np.stack(np.meshgrid(*(np.arange(-2, 3),) * 3, indexing="ij"), -1).reshape(-1, 3)
    seeds = (seeds[:, None, :] + ring[None]).reshape(-1, 3)
    labels, _ = ndimage.label(free, structure=np.ones((3, 3, 3), bool))
    shape = free.shape
    inside = np.all((seeds >= 0) & (seeds < np.asarray(shape)), axis=1)
    keep_labels = np.unique(labels[tuple(seeds[inside].T)]) if inside.any() else np.array([], int)
    keep_labels = keep_labels[keep_labels > 0]
    mask = np.isin(labels, keep_labels) if len(keep_labels) else np.zeros(shape, bool)
    cells = np.argwhere(mask)
    node_of = np.full(shape, -1, dtype=np.int64)
    node_of[tuple(cells.T)] = np.arange(len(cells))
    return DenseCells(f, h, origin, node_of)


def block_min_clearance(centre_distance: np.ndarray, resolution: float, f: int, box: Box | None = None) -> np.ndarray:
    """Minimum fine-voxel clearance inside each f x f x f block (padding counts as 0 = unsafe);
    ``box``: (lo, hi) fine index corners of the crop to use (default: the whole grid). One
    compiled pass over the grid (``_block_min``): numpy's reshape-and-reduce over the strided
    block axes took 0.2 s on scene3's map per call, and a plan makes several."""
    cd = centre_distance
    half = np.float32(0.5 * resolution)
    if f == 1:
        if box is not None:
            cd = cd[tuple(slice(int(a), int(b)) for a, b in zip(*box, strict=True))]
        fine: np.ndarray = cd.astype(np.float32) - half
        return fine
    # the crop as numpy slicing would take it (clipped to the grid)
    span = [(0, s, 1) if box is None else slice(int(box[0][i]), int(box[1][i])).indices(s)
            for i, s in enumerate(cd.shape)]
    lo = [a for a, _, _ in span]
    n = [max(0, b - a) for a, b, _ in span]
    out = _block_min(cd, lo[0], lo[1], lo[2], n[0], n[1], n[2], int(f))
    # a block that runs past the grid's end holds padding (clearance 0): its minimum is at most 0
    if n[0] % f:
        np.minimum(out[-1], half, out=out[-1])
    if n[1] % f:
        np.minimum(out[:, -1], half, out=out[:, -1])
    if n[2] % f:
        np.minimum(out[:, :, -1], half, out=out[:, :, -1])
    coarse: np.ndarray = out - half
    return coarse


@_jit
def _block_min(cd: np.ndarray, lo0: int, lo1: int, lo2: int, n0: int, n1: int, n2: int, f: int) -> np.ndarray:
    """Minimum of ``cd`` (float32) over each f^3 block of the crop [lo, lo + n) (partial blocks at the far ends)."""
    out = np.full((-(-n0 // f), -(-n1 // f), -(-n2 // f)), np.inf, dtype=np.float32)
    for i in range(n0):
        bi = i // f
        for j in range(n1):
            bj = j // f
            for k in range(n2):
                v = np.float32(cd[lo0 + i, lo1 + j, lo2 + k])
                bk = k // f
                if v < out[bi, bj, bk]:
                    out[bi, bj, bk] = v
    return out


def _cells_within(origin: np.ndarray, h: float, shape: tuple[int, ...], p: np.ndarray, rad: float) -> np.ndarray:
    """Mask of the coarse cells (size ``h``, grid ``shape`` from ``origin``) whose centre lies
    within ``rad`` metres of ``p``."""
    axes = [origin[i] + (np.arange(shape[i]) + 0.5) * h - p[i] for i in range(3)]
    within: np.ndarray = (axes[0][:, None, None] ** 2 + axes[1][None, :, None] ** 2 + axes[2][None, None, :] ** 2) < rad * rad
    return within


def brick_free_cells(table: np.ndarray, blocks: np.ndarray, origin: np.ndarray, resolution: float, thr: float,
                     f: int, brick: int, relax: Relax | None = None, relaxed_thr: float | None = None) -> BrickCells:
    """Free cells of a bricked field (``table`` of slots per brick, -1 = no free voxel;
    ``blocks`` (K, brick, brick, brick) centre distances) at clearance ``thr``."""
    if brick % f:
        raise ValueError(f"coarsen must divide the brick size {brick}")
    q = brick // f
    K = len(blocks)
    h = resolution * f
    cmin = blocks.reshape(K, q, f, q, f, q, f).min(axis=(2, 4, 6)) - np.float32(0.5 * resolution)
    low = thr if not relax or relaxed_thr is None else min(thr, float(relaxed_thr))
    slot, loc = np.nonzero(cmin.reshape(K, -1) >= low)
    brick_at = np.zeros((K, 3), dtype=np.int64)  # brick index of each slot
    used = np.argwhere(table >= 0)
    brick_at[table[tuple(used.T)]] = used
    cells = brick_at[slot] * q + np.stack(np.unravel_index(loc, (q, q, q)), axis=1)
    if relax and low < thr and len(slot):
        centres = origin + (cells + 0.5) * h
        need = np.full(len(slot), thr)
        for p, rad in relax:
            need[np.linalg.norm(centres - p, axis=1) < rad] = low
        cells = cells[cmin.reshape(K, -1)[slot, loc] >= need]
    return BrickCells(f, h, origin, cells.reshape(-1, 3), np.asarray(table.shape, dtype=np.int64) * q)
