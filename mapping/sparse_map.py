"""``SparseMap``: a corridor map whose storage grows with the corridor, not its bounding box.

A 1 km corridor with an L-bend has a 700 x 306 x 7.5 m bounding box: 1.6 G voxels at 0.1 m,
almost all of it rock (the void behind the scanned walls). The dense ``Map`` stores and
distance-transforms that whole box. This map keeps only

- the occupied voxels, as sorted linear indices into the bounding box (C order), and
- the reachable free space (the free voxels face-connected to the mission points, the only
  space ``Map.restricted_to`` counts as free), as bricks of ``BRICK``^3 voxels: the sorted
  linear indices of the bricks that hold any reachable voxel and one bool block per brick.

Everything else is an obstacle, exactly as in a restricted dense map (whose distance field
treats ``~reachable`` as blocked). Distances are computed on demand for a region
(``region_bricks``: one leg's box), chunk by chunk, with ``scipy.ndimage.distance_transform_edt``
over each chunk's reachable bricks grown by a halo of ``cap`` metres. Values are therefore
exact up to ``cap`` and ``cap`` beyond it (``min(d, cap)``): the nearest obstacle of a voxel
closer than ``cap`` lies within the halo. The planner only needs clearances up to about the
safety distance (F2, feasibility, the reference path's threshold; larger values only let its
sampler skip further), so ``cap`` (default ``DEFAULT_CAP`` = 2 m, raised to the safety distance
+ 1 m by the planner) changes no cost term and no feasibility verdict; only a reported
``min_clearance`` above ``cap`` reads ``cap``.

Reachable space without a dense box: the bounding box is cut into tiles of ``TILE``^3
voxels; a tile without occupied voxels is one free component; the others are labelled with
``scipy.ndimage.label`` (face connectivity, as the dense map), and labels that touch across tile
faces are joined with ``scipy.sparse.csgraph.connected_components``. Only the components holding
a seed are kept, as bricks.

File format (``.npz``): ``format`` = ``corridor-map-sparse/1``, ``shape``, ``origin``,
``resolution``, ``georef``, ``name`` as in ``corridor-map/1``, ``occupied`` (sorted int64 linear
voxel indices), ``brick_keys`` (sorted int64 linear brick indices over the brick grid
``ceil(shape / BRICK)``), ``brick_comp`` ((K, B, B, B) uint16: per voxel its free-space
component, 1.., or 0 where not reachable; ``components`` reports it, so two mission points in
different pieces of free space are told apart as on a dense map).

Why one module of ~600 lines: the storage layout (occupied voxels as sorted indices, reachable
free space as 8^3 bricks of component labels) is private to this class, and every operation on it (building, the
reachable-space labelling across tiles, per-region distance chunks, the file format) depends
on that layout; splitting them would make it public for no other user.
"""
from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

from mapping.corridor_map import FORMAT_READERS, Map
from mapping.errors import MapError
from mapping.grid import DEFAULT_MAX_CELLS, DEFAULT_RESOLUTION, GridFrame, OnGrid, check_resolution, grid_box
from mapping.interface import ClearanceMethod, LegField, check_method, median_floor
from mapping.interface import checked_georef as _georef
from mapping.loaders import check_points

try:
    import edt as _edt
except ImportError:  # pragma: no cover - a dependency; scipy is the fallback
    _edt = None

FORMAT = "corridor-map-sparse/1"
#: edge of a storage brick, voxels (the planner's bricked leg fields use the same size)
#: log2 of the brick edge: a voxel index ``>> BRICK_SHIFT`` is its brick, ``& BRICK_MASK`` its place
#: in the brick (the kernels of ``planner.problem`` / ``planner.refine`` use the shifts)
BRICK_SHIFT = 3
BRICK = 1 << BRICK_SHIFT
BRICK_MASK = BRICK - 1


def brick_slot_index(ix: Any, iy: Any, iz: Any, bstr: Any) -> Any:  # ints or int arrays; numba compiles it too
    """Index into a flat brick table with strides ``bstr`` (of its first two axes) of the brick
    holding voxel (ix, iy, iz): ints or integer arrays, plain or compiled (numba) alike."""
    return (ix >> BRICK_SHIFT) * bstr[0] + (iy >> BRICK_SHIFT) * bstr[1] + (iz >> BRICK_SHIFT)


def brick_cell_index(slot: Any, ix: Any, iy: Any, iz: Any) -> Any:  # as brick_slot_index
    """Index into the flat (K, BRICK, BRICK, BRICK) blocks of voxel (ix, iy, iz) in brick ``slot``."""
    return ((slot << (3 * BRICK_SHIFT)) + ((ix & BRICK_MASK) << (2 * BRICK_SHIFT))
            + ((iy & BRICK_MASK) << BRICK_SHIFT) + (iz & BRICK_MASK))


#: edge of a labelling tile, voxels (a multiple of BRICK)
TILE = 256
#: edge of a distance chunk, voxels (a multiple of BRICK)
CHUNK = 128
#: the distance chunks ``clearance`` keeps (least recently used out first): only reachable bricks
#: are stored, so the whole 1 km corridor's are ~60 MB; a flight's checks sweep the whole path
#: many times, and a cache of 16 chunks recomputed every chunk on every sweep
CHUNK_CACHE_BYTES = 256 * 1024 * 1024
#: clearance cap, metres (see the module docstring)
DEFAULT_CAP = 2.0


class SparseGrid(GridFrame):
    """The parts of ``OccupancyGrid`` a sparse map can answer (no dense ``occupied`` array)."""

    def __init__(self, shape: tuple[int, int, int] | np.ndarray, origin: np.ndarray, resolution: float,
                 occupied: np.ndarray) -> None:
        self._shape = tuple(int(s) for s in shape)
        self.origin = np.asarray(origin, dtype=np.float64).reshape(3)
        self.resolution = check_resolution(float(resolution))
        self.occupied_ids = np.asarray(occupied, dtype=np.int64)

    @property
    def shape(self) -> tuple[int, int, int]:
        return self._shape  # type: ignore[return-value]

    @property
    def occupied_count(self) -> int:
        return int(self.occupied_ids.size)

    @property
    def nbytes(self) -> int:
        return int(self.occupied_ids.nbytes)

    def linear(self, idx: np.ndarray) -> np.ndarray:
        nx, ny, nz = self.shape
        idx = np.asarray(idx, dtype=np.int64)
        result: np.ndarray = (idx[..., 0] * ny + idx[..., 1]) * nz + idx[..., 2]
        return result

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        """Point lies in an occupied voxel (points outside the grid count as occupied)."""
        pts = np.asarray(points, dtype=np.float64)
        inside = self.contains(pts)
        out = np.ones(pts.shape[:-1], dtype=bool)
        out[inside] = _member(self.occupied_ids, self.linear(self.world_to_index(pts[inside])))
        return out

    def occupied_indices(self) -> np.ndarray:
        return np.stack(np.unravel_index(self.occupied_ids, self.shape), axis=1)

    def projection(self, axis: int, max_pixels: int = 2000) -> np.ndarray:
        """Occupied voxels per column along ``axis`` (a picture's shade), binned so the image
        has at most ``max_pixels`` per side (a 1 km map would be 7000 x 3000 columns)."""
        keep = [k for k in range(3) if k != axis]
        idx = self.occupied_indices()[:, keep]
        f = max(1, int(np.ceil(max(self.shape[k] for k in keep) / max_pixels)))
        dims = tuple(-(-self.shape[k] // f) for k in keep)
        flat = (idx[:, 0] // f) * dims[1] + idx[:, 1] // f
        return np.bincount(flat, minlength=dims[0] * dims[1]).reshape(dims)

    def occupied_centres(self) -> np.ndarray:
        return self.index_to_world(self.occupied_indices())


def _member(sorted_ids: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Bool per q: q is in the sorted array."""
    if sorted_ids.size == 0:
        return np.zeros(np.shape(q), dtype=bool)
    pos = np.minimum(np.searchsorted(sorted_ids, q), sorted_ids.size - 1)
    result: np.ndarray = sorted_ids[pos] == q
    return result


class SparseMap(OnGrid):
    """A restricted corridor map stored sparsely (see the module docstring); implements
    ``mapping.interface.CorridorMap`` (it does not derive from the dense ``Map``: it has no
    whole-map grid, distance field or octree). Always restricted to the free space reachable
    from the seeds it was built with."""

    grid: SparseGrid

    #: a leg's region spans its own stretch of corridor and at most this much more each way
    #: (a 90 m leg's region: 10 m beyond each end instead of 22.5 m)
    leg_margin_cap: float = 10.0

    def __init__(self, grid: SparseGrid, brick_keys: np.ndarray, brick_comp: np.ndarray, name: str = "map",
                 georef: tuple[float, float, float] | None = None, cap: float = DEFAULT_CAP) -> None:
        self.grid = grid
        self.name = name
        self.georef: tuple[float, float, float] | None = _georef(georef)
        self.dust_removed: int | None = None  # built from an occupancy grid, never from a raw scan
        self.brick_keys = np.asarray(brick_keys, dtype=np.int64)
        #: per reachable voxel its free-space component (1..), 0 elsewhere; uint16
        self.brick_comp = np.ascontiguousarray(brick_comp, dtype=np.uint16).reshape(-1, BRICK, BRICK, BRICK)
        self.brick_shape = tuple(int(-(-s // BRICK)) for s in grid.shape)
        self.cap = float(cap)
        self._chunks: OrderedDict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._chunk_bytes = 0

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_points(cls, points: np.ndarray, resolution: float = DEFAULT_RESOLUTION, *,
                    seeds: np.ndarray, bounds: np.ndarray | None = None, padding: float | None = None,
                    name: str = "map", georef: tuple[float, float, float] | None = None,
                    max_cells: int = DEFAULT_MAX_CELLS) -> SparseMap:
        """Voxelise a cloud (as ``mapping.grid.voxelize``: the cloud's box grown by ``padding``,
        or ``bounds``) and keep the free space reachable from ``seeds`` ((K, 3) metres).
        ``max_cells`` limits the reachable voxels (not the box): a scan with a hole leaks into
        the void around it, and that is refused with a clear error."""
        pts = check_points(points)
        res = check_resolution(resolution)
        _, _, origin, shape = grid_box(pts, res, padding=padding, bounds=bounds)
        idx = np.floor((pts - origin) / res).astype(np.int64)
        idx = idx[np.all((idx >= 0) & (idx < shape), axis=1)]
        grid = SparseGrid(shape, origin, res, np.empty(0, np.int64))
        grid.occupied_ids = np.unique(grid.linear(idx))
        return cls.from_occupied(grid, seeds, name=name, georef=georef, max_cells=max_cells)

    @classmethod
    def from_dense(cls, m: Map, seeds: np.ndarray, max_cells: int = DEFAULT_MAX_CELLS) -> SparseMap:
        """The sparse form of a dense map restricted to ``seeds`` (tests compare the two)."""
        g = m.grid
        grid = SparseGrid(g.shape, g.origin, g.resolution, np.flatnonzero(g.occupied.ravel()))
        return cls.from_occupied(grid, seeds, name=m.name, georef=m.georef, max_cells=max_cells)

    @classmethod
    def from_occupied(cls, grid: SparseGrid, seeds: np.ndarray, *, name: str = "map",
                      georef: tuple[float, float, float] | None = None, max_cells: int = DEFAULT_MAX_CELLS) -> SparseMap:
        seeds = np.asarray(seeds, dtype=np.float64).reshape(-1, 3)
        _check_seeds(grid, seeds)
        keys, comp = _reachable_bricks(grid, grid.world_to_index(seeds), max_cells)
        return cls(grid, keys, comp, name=name, georef=georef)

    # -- reachable space ------------------------------------------------------------------
    @property
    def restricted(self) -> bool:
        """Always: a sparse map's bricks are the reachable space."""
        return True

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        return self.grid.is_occupied(points)

    def projection(self, axis: int) -> np.ndarray:
        return self.grid.projection(axis)

    def occupied_indices(self) -> np.ndarray:
        return self.grid.occupied_indices()

    def octree_stats(self) -> None:
        """None: a sparse map is not converted to an octree (its bounding box is too large)."""
        return None

    def distance_grid(self) -> None:
        """None: distances exist per region only (``leg_field``, ``clearance``)."""
        return None

    def floor_below(self, point: np.ndarray) -> float:
        """As ``Map.floor_below``, from the sorted occupied voxel ids: the ids of column (a, b)
        below voxel k are the range [(a ny + b) nz, (a ny + b) nz + k)."""
        g = self.grid
        p = np.asarray(point, dtype=np.float64).reshape(3)
        if not bool(g.contains(p[None])[0]):
            raise MapError(f"point {p.round(3).tolist()} lies outside the map bounds {g.bounds.round(3).tolist()}")
        if bool(g.is_occupied(p[None])[0]):
            raise MapError(f"point {p.round(3).tolist()} lies inside an obstacle")
        i, j, k = (int(v) for v in g.world_to_index(p[None])[0])
        nx, ny, nz = g.shape
        tops = []
        for a in range(max(i - 1, 0), min(i + 2, nx)):
            for b in range(max(j - 1, 0), min(j + 2, ny)):
                base = (a * ny + b) * nz
                pos = int(np.searchsorted(g.occupied_ids, base + k)) - 1  # the last occupied id below k
                if pos >= 0 and g.occupied_ids[pos] >= base:
                    tops.append(float(g.origin[2] + (g.occupied_ids[pos] - base + 1) * g.resolution))
        return median_floor(tops, p)

    def leg_field(self, lo: np.ndarray, hi: np.ndarray, safety_distance: float) -> LegField:
        """The region [lo, hi] snapped outward to whole bricks, clipped to the map, as bricks
        (``region_bricks`` with the border cap), clearance cap at least the safety distance + 1 m."""
        g = self.grid
        shape = np.asarray(g.shape)
        i0 = np.clip(np.floor((np.asarray(lo) - g.origin) / g.resolution + 1e-9).astype(np.int64), 0, shape)
        i0 -= i0 % BRICK
        i1 = np.clip(np.ceil((np.asarray(hi) - g.origin) / g.resolution - 1e-9).astype(np.int64), 0, shape)
        i1 = np.maximum(i1, i0 + 1)
        cap = max(self.cap, float(safety_distance) + 1.0)
        table, blocks = self.region_bricks(i0, i1, cap=cap)
        n = i1 - i0
        return LegField(g.origin + i0 * g.resolution, bricks=(table, blocks, (int(n[0]), int(n[1]), int(n[2]))))

    @property
    def reachable_count(self) -> int:
        return int(np.count_nonzero(self.brick_comp))

    def is_reachable(self, points: np.ndarray) -> np.ndarray:
        return self.components(points) > 0

    def components(self, points: np.ndarray) -> np.ndarray:
        """Free-space component of each point (1..; 0: occupied, unreachable or outside)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(pts), dtype=np.int32)
        inside = self.grid.contains(pts)
        idx = self.grid.world_to_index(pts[inside])
        out[inside] = self._comp_at(idx)
        return out

    def _comp_at(self, idx: np.ndarray) -> np.ndarray:
        b = idx // BRICK
        key = (b[:, 0] * self.brick_shape[1] + b[:, 1]) * self.brick_shape[2] + b[:, 2]
        pos = np.searchsorted(self.brick_keys, key)
        pos_c = np.minimum(pos, max(self.brick_keys.size - 1, 0))
        hit = (self.brick_keys.size > 0) & (self.brick_keys[pos_c] == key) if self.brick_keys.size else np.zeros(len(key), bool)
        loc = idx % BRICK
        out = np.zeros(len(idx), dtype=np.int32)
        if np.any(hit):
            out[hit] = self.brick_comp[pos_c[hit], loc[hit, 0], loc[hit, 1], loc[hit, 2]]
        return out

    def restricted_to(self, seeds: np.ndarray) -> SparseMap:
        seeds = np.asarray(seeds, dtype=np.float64).reshape(-1, 3)
        _check_seeds(self.grid, seeds)
        bad = np.flatnonzero(~self.is_reachable(seeds))
        if len(bad):
            i = int(bad[0])
            raise MapError(f"point {i} {seeds[i].round(3).tolist()} is not in the free space this sparse map "
                           "was built around (rebuild it with that point among its seeds)")
        return self

    def for_mission(self, seeds: np.ndarray) -> SparseMap:  # noqa: ARG002 (the interface's signature)
        return self

    # -- distances ------------------------------------------------------------------------
    def region_mask(self, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
        """Dense bool grid of the reachable voxels in the index box [i0, i1)."""
        i0 = np.asarray(i0, dtype=np.int64)
        i1 = np.asarray(i1, dtype=np.int64)
        out = np.zeros(tuple(int(v) for v in i1 - i0), dtype=bool)
        b0, b1 = i0 // BRICK, -(-i1 // BRICK)
        ax = [np.arange(b0[k], b1[k]) for k in range(3)]
        bs = self.brick_shape
        keys = ((ax[0][:, None, None] * bs[1] + ax[1][None, :, None]) * bs[2] + ax[2][None, None, :]).ravel()
        pos = np.searchsorted(self.brick_keys, keys)
        pos_c = np.minimum(pos, max(self.brick_keys.size - 1, 0))
        hit = np.flatnonzero(self.brick_keys[pos_c] == keys) if self.brick_keys.size else np.zeros(0, np.int64)
        if not len(hit):
            return out
        bc = np.stack(np.unravel_index(keys[hit], bs), axis=1) - b0
        nb = b1 - b0
        full = np.zeros((int(nb[0]), BRICK, int(nb[1]), BRICK, int(nb[2]), BRICK), dtype=bool)
        full[bc[:, 0], :, bc[:, 1], :, bc[:, 2], :] = self.brick_comp[pos_c[hit]] > 0
        full = full.reshape(tuple(int(v) for v in nb * BRICK))
        o = i0 - b0 * BRICK
        return full[o[0]:o[0] + out.shape[0], o[1]:o[1] + out.shape[1], o[2]:o[2] + out.shape[2]].copy()

    def region_bricks(self, i0: np.ndarray, i1: np.ndarray, cap: float | None = None, border: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Centre distance (metres, ``min(d, cap)``) of the index box [i0, i1) as bricks: a
        (ceil((i1 - i0) / BRICK)) int32 table of slots (-1: a brick with no reachable voxel,
        all 0) and (K, BRICK, BRICK, BRICK) float32 blocks. ``i0`` must be brick-aligned.
        ``border``: cap each value by its centre's distance to the box's border plus half a voxel
        (``planner.problem.region_field``'s convention: leaving the region is like meeting an
        obstacle)."""
        cap = self.cap if cap is None else float(cap)
        i0 = np.asarray(i0, dtype=np.int64)
        i1 = np.asarray(i1, dtype=np.int64)
        if np.any(i0 % BRICK):
            raise MapError(f"region corner {i0.tolist()} is not a multiple of the brick size {BRICK}")
        res = self.grid.resolution
        shape = i1 - i0
        nb = -(-shape // BRICK)
        table = np.full(tuple(int(v) for v in nb), -1, dtype=np.int32)
        blocks: list[np.ndarray] = []
        halo = int(np.ceil(cap / res)) + 1
        full = np.asarray(self.grid.shape)
        for c0 in np.stack(np.meshgrid(*[np.arange(i0[k], i1[k], CHUNK) for k in range(3)], indexing="ij"), -1).reshape(-1, 3):
            c1 = np.minimum(c0 + CHUNK, i1)
            act = self._active_box(c0, c1)
            if act is None:
                continue
            a0, a1 = act
            h0, h1 = np.maximum(a0 - halo, 0), np.minimum(a1 + halo, full)
            # the nearest obstacle of a reachable voxel is face-adjacent to a reachable voxel
            # nearer to it, so only the reachable bricks' box (+1 voxel) around the chunk matters
            hb = self._active_box(h0, h1)
            if hb is not None:
                h0, h1 = np.maximum(h0, hb[0] - 1), np.minimum(h1, hb[1] + 1)
            mask = self.region_mask(h0, h1)
            d = _capped_edt(mask, res, cap)[tuple(slice(int(a), int(b)) for a, b in zip(a0 - h0, a1 - h0, strict=True))]
            if border:
                for ax in range(3):
                    k = np.arange(a0[ax], a1[ax]) - i0[ax]
                    n = shape[ax]
                    sh = [1, 1, 1]
                    sh[ax] = -1
                    np.minimum(d, ((np.minimum(k, n - 1 - k) + 1.0) * res).reshape(sh).astype(np.float32), out=d)
            # cut into bricks (a0 is brick-aligned relative to i0; pad the far side)
            pad = [(0, int(-(a1[k] - a0[k]) % BRICK)) for k in range(3)]
            d = np.pad(d, pad)
            X, Y, Z = (s // BRICK for s in d.shape)
            bl = d.reshape(X, BRICK, Y, BRICK, Z, BRICK).transpose(0, 2, 4, 1, 3, 5).reshape(-1, BRICK, BRICK, BRICK)
            keep = np.flatnonzero(bl.reshape(len(bl), -1).max(axis=1) > 0)
            if not len(keep):
                continue
            bc = np.stack(np.unravel_index(keep, (X, Y, Z)), axis=1) + (a0 - i0) // BRICK
            table[tuple(bc.T)] = np.arange(len(keep)) + sum(len(b) for b in blocks)
            blocks.append(bl[keep])
        data = np.concatenate(blocks) if blocks else np.zeros((0, BRICK, BRICK, BRICK), np.float32)
        return table, np.ascontiguousarray(data, dtype=np.float32)

    def _active_box(self, c0: np.ndarray, c1: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Brick-aligned index box of the reachable bricks inside [c0, c1) (clipped to it)."""
        b0, b1 = c0 // BRICK, -(-c1 // BRICK)
        bs = self.brick_shape
        lo_key = (b0[0] * bs[1] + 0) * bs[2]
        hi_key = ((b1[0] - 1) * bs[1] + bs[1] - 1) * bs[2] + bs[2]
        sel = self.brick_keys[np.searchsorted(self.brick_keys, lo_key):np.searchsorted(self.brick_keys, hi_key)]
        if not sel.size:
            return None
        bc = np.stack(np.unravel_index(sel, bs), axis=1)
        bc = bc[np.all((bc >= b0) & (bc < b1), axis=1)]
        if not len(bc):
            return None
        return np.maximum(bc.min(axis=0) * BRICK, c0), np.minimum((bc.max(axis=0) + 1) * BRICK, c1)

    def clearance(self, points: np.ndarray, method: ClearanceMethod = "nearest") -> np.ndarray:
        """Metres from each point to the nearest obstacle (occupied or unreachable voxel), minus
        half a voxel, capped at ``cap``; 0 outside the map. ``nearest``: the value of the voxel
        holding the point; ``linear``: trilinear between voxel centres (as the dense map's
        ``scipy.ndimage.map_coordinates(order=1, mode="nearest")``: indices clamped to the box)."""
        check_method(method)
        pts = np.asarray(points, dtype=np.float64)
        lead = pts.shape[:-1]
        flat = pts.reshape(-1, 3)
        out = np.zeros(len(flat))
        inside = self.grid.contains(flat)
        g = self.grid
        if method == "nearest":
            vals = self._centre_distance(g.world_to_index(flat[inside]))
        else:
            c = (flat[inside] - g.origin) / g.resolution - 0.5
            base = np.floor(c).astype(np.int64)
            frac = c - base
            top = np.asarray(g.shape, dtype=np.int64) - 1
            offs = np.array(list(np.ndindex(2, 2, 2)), dtype=np.int64)  # (8, 3)
            corners = np.clip(base[None] + offs[:, None, :], 0, top)  # (8, M, 3): one lookup for all
            w = np.prod(np.where(offs[:, None, :] == 1, frac[None], 1.0 - frac[None]), axis=2)  # (8, M)
            vals = (w * self._centre_distance(corners.reshape(-1, 3)).reshape(8, -1)).sum(axis=0)
        out[inside] = np.maximum(vals - 0.5 * g.resolution, 0.0)
        return out.reshape(lead)

    def _centre_distance(self, idx: np.ndarray) -> np.ndarray:
        """Capped centre distance (metres) of in-grid voxel indices (M, 3); 0 where not reachable."""
        vals = np.zeros(len(idx))
        if not len(idx):
            return vals
        chunk = idx // CHUNK
        nc = -(-np.asarray(self.grid.shape, dtype=np.int64) // CHUNK)
        key = (chunk[:, 0] * nc[1] + chunk[:, 1]) * nc[2] + chunk[:, 2]
        order = np.argsort(key, kind="stable")
        starts = np.flatnonzero(np.r_[True, key[order][1:] != key[order][:-1]])
        for lo, hi in zip(starts, np.r_[starts[1:], len(order)], strict=False):
            sel = order[lo:hi]
            ck = chunk[sel[0]]
            table, data = self._chunk_field((int(ck[0]), int(ck[1]), int(ck[2])))
            loc = idx[sel] - ck * CHUNK
            slot = table[tuple((loc // BRICK).T)]
            ok = slot >= 0
            r = loc[ok] % BRICK
            v = np.zeros(len(sel))
            v[ok] = data[slot[ok], r[:, 0], r[:, 1], r[:, 2]]
            vals[sel] = v
        return vals

    def _chunk_field(self, ck: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
        hit = self._chunks.get(ck)
        if hit is None:
            c0 = np.asarray(ck, dtype=np.int64) * CHUNK
            c1 = np.minimum(c0 + CHUNK, np.asarray(self.grid.shape))
            hit = self.region_bricks(c0, c1, border=False)
            self._chunks[ck] = hit
            self._chunk_bytes += hit[0].nbytes + hit[1].nbytes
            while self._chunk_bytes > CHUNK_CACHE_BYTES and len(self._chunks) > 1:
                t, d = self._chunks.popitem(last=False)[1]
                self._chunk_bytes -= t.nbytes + d.nbytes
        return hit

    # -- summary and files -----------------------------------------------------------------
    def summary(self, with_octree: bool = True, seeds: np.ndarray | None = None) -> dict[str, Any]:  # noqa: ARG002 (the interface's signature)
        g = self.grid
        return {"name": self.name, "sparse": True, "bounds_m": g.bounds.round(4).tolist(), "resolution_m": g.resolution,
                "shape": list(g.shape), "cells": int(np.prod(g.shape)), "occupied_cells": g.occupied_count,
                "reachable_cells": self.reachable_count, "bricks": int(self.brick_keys.size),
                "memory_bytes": {"occupied_ids": g.nbytes, "bricks": int(self.brick_comp.nbytes + self.brick_keys.nbytes)},
                "georef": list(self.georef) if self.georef else None}

    def save(self, path: str | Path, with_distance: bool = False) -> Path:  # noqa: ARG002 (the interface's signature)
        """Write the sparse file format (``with_distance`` is accepted and ignored: distances are
        computed per region on demand)."""
        path = Path(path)
        g = self.grid
        np.savez_compressed(path, format=np.array(FORMAT), shape=np.asarray(g.shape, dtype=np.int64), origin=g.origin,
                            resolution=np.float64(g.resolution), name=np.array(self.name),
                            georef=np.asarray(self.georef if self.georef else (np.nan,) * 3, dtype=np.float64),
                            occupied=g.occupied_ids, brick_keys=self.brick_keys,
                            brick_comp=self.brick_comp)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def from_npz(cls, z: Any, path: Path) -> SparseMap:  # z: numpy's NpzFile  # noqa: ARG003 (the interface's signature)
        grid = SparseGrid(z["shape"], z["origin"], float(z["resolution"]), z["occupied"])
        return cls(grid, z["brick_keys"], z["brick_comp"], name=str(z["name"]), georef=tuple(z["georef"]))


def _check_seeds(grid: SparseGrid, seeds: np.ndarray) -> None:
    inside = grid.contains(seeds)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise MapError(f"point {i} {seeds[i].round(3).tolist()} is outside the map bounds {grid.bounds.round(3).tolist()}")
    occ = grid.is_occupied(seeds)
    if occ.any():
        i = int(np.flatnonzero(occ)[0])
        raise MapError(f"point {i} {seeds[i].round(3).tolist()} lies in an occupied voxel")


def _capped_edt(mask: np.ndarray, res: float, cap: float) -> np.ndarray:
    """Distance (metres) from each voxel centre to the nearest False voxel centre, capped.

    ``edt`` (seung-lab's exact Euclidean distance transform, float32) when installed, else
    ``scipy.ndimage.distance_transform_edt``: the same distances to float32 rounding."""
    if mask.all():
        return np.full(mask.shape, cap, dtype=np.float32)
    if _edt is not None:
        d = _edt.edt(np.ascontiguousarray(mask), anisotropy=(res, res, res), black_border=False, parallel=1)
        d = np.asarray(d, dtype=np.float32)
    else:  # pragma: no cover - edt is a dependency
        from scipy import ndimage  # lazy: scipy (~0.4 s) where a grid is computed, not to load a map

        d = ndimage.distance_transform_edt(mask, sampling=res).astype(np.float32)
    np.minimum(d, np.float32(cap), out=d)
    result: np.ndarray = d
    return result


def _tile_occupancy(grid: SparseGrid, ids: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    occ = np.zeros(tuple(int(v) for v in t1 - t0), dtype=bool)
    idx = np.stack(np.unravel_index(ids, grid.shape), axis=1) - t0
    occ[tuple(idx.T)] = True
    return occ


def _label_tile(grid: SparseGrid, ids: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> tuple[np.ndarray, int]:
    """Face-connected labels (1..n, 0 = occupied) of the free voxels of tile [t0, t1).

    Only the box around the tile's occupied voxels, grown by one voxel, is labelled with
    ``ndimage.label``; the rest of the tile is free, one component when it is connected (it is
    unless the box spans the tile on two axes and leaves two opposite slabs), which joins every
    label on the box's faces that look into it. A corridor crossing a tile fills a few percent
    of it, so this labels a few percent of the voxels."""
    shape = t1 - t0
    idx = np.stack(np.unravel_index(ids, grid.shape), axis=1) - t0
    b0 = np.maximum(idx.min(axis=0) - 1, 0)
    b1 = np.minimum(idx.max(axis=0) + 2, shape)
    open_sides = [(ax, side) for ax in range(3) for side in (0, 1) if (b0[ax] > 0 if side == 0 else b1[ax] < shape[ax])]
    split = len(open_sides) == 2 and open_sides[0][0] == open_sides[1][0]
    if not open_sides or split:
        b0, b1 = np.zeros(3, np.int64), shape.copy()
    occ = np.zeros(tuple(int(v) for v in b1 - b0), dtype=bool)
    occ[tuple((idx - b0).T)] = True
    from scipy import ndimage  # lazy: scipy (~0.4 s) where a grid is computed, not to load a map

    inner, n = ndimage.label(~occ)
    inner = inner.astype(np.int32, copy=False)
    if not open_sides or split:
        return inner, int(n)
    outer = n + 1
    lut = np.arange(n + 2, dtype=np.int32)
    for ax, side in open_sides:  # labels on a box face that looks into the rest of the tile
        plane = np.take(inner, 0 if side == 0 else -1, axis=ax)
        lut[np.unique(plane[plane > 0])] = outer
    used = np.unique(lut[1:])
    compact = np.zeros(n + 2, dtype=np.int32)
    compact[used] = np.arange(1, len(used) + 1, dtype=np.int32)
    lut = compact[lut]
    lab = np.full(tuple(int(v) for v in shape), lut[outer], dtype=np.int32)
    lab[tuple(slice(int(a), int(b)) for a, b in zip(b0, b1, strict=True))] = lut[inner]
    return lab, len(used)


def _reachable_bricks(grid: SparseGrid, seed_idx: np.ndarray, max_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Bricks of the free space face-connected to the seed voxels (see the module docstring):
    sorted brick keys and (K, B, B, B) uint16 component numbers (0: not reachable)."""
    shape = np.asarray(grid.shape)
    nt = -(-shape // TILE)
    occ_idx = np.stack(np.unravel_index(grid.occupied_ids, grid.shape), axis=1) if grid.occupied_ids.size else np.zeros((0, 3), np.int64)
    tile_of = np.ravel_multi_index(tuple((occ_idx // TILE).T), tuple(nt)) if len(occ_idx) else np.zeros(0, np.int64)
    order = np.argsort(tile_of, kind="stable")
    ids_sorted, tiles_sorted = grid.occupied_ids[order], tile_of[order]
    n_tiles = int(np.prod(nt))
    starts = np.searchsorted(tiles_sorted, np.arange(n_tiles + 1))

    def tile_box(t: int) -> tuple[np.ndarray, np.ndarray]:
        tc = np.asarray(np.unravel_index(t, tuple(nt)))
        t0 = tc * TILE
        return t0, np.minimum(t0 + TILE, shape)

    def void(t: int) -> bool:
        return bool(starts[t] == starts[t + 1])

    def labels_of(t: int) -> tuple[np.ndarray, int]:
        t0, t1 = tile_box(t)
        return _label_tile(grid, ids_sorted[starts[t]:starts[t + 1]], t0, t1)

    # pass 1: label every tile with occupied voxels, keep its faces (a void tile: one label)
    offset = np.zeros(n_tiles + 1, dtype=np.int64)
    faces: dict[tuple[int, int, int], np.ndarray] = {}
    seed_nodes = []
    seed_tiles = np.ravel_multi_index(tuple((seed_idx // TILE).T), tuple(nt))
    for t in range(n_tiles):
        if void(t):
            offset[t + 1] = offset[t] + 1
            if np.any(seed_tiles == t):
                seed_nodes.append(offset[t])
            continue
        lab, n = labels_of(t)
        offset[t + 1] = offset[t] + n
        for ax in range(3):
            faces[(t, ax, 0)] = np.take(lab, 0, axis=ax).copy()
            faces[(t, ax, 1)] = np.take(lab, -1, axis=ax).copy()
        t0, _ = tile_box(t)
        for si in np.flatnonzero(seed_tiles == t):
            v = int(lab[tuple(seed_idx[si] - t0)])
            if v > 0:
                seed_nodes.append(offset[t] + v - 1)
        del lab

    def face(t: int, ax: int, side: int) -> np.ndarray:
        if void(t):
            t0, t1 = tile_box(t)
            return np.ones(tuple(int(v) for k, v in enumerate(t1 - t0) if k != ax), dtype=np.int32)
        return faces[(t, ax, side)]

    # join labels across tile faces
    rows, cols = [], []
    for t in range(n_tiles):
        tc = np.asarray(np.unravel_index(t, tuple(nt)))
        for ax in range(3):
            if tc[ax] + 1 >= nt[ax]:
                continue
            nc = tc.copy()
            nc[ax] += 1
            u = int(np.ravel_multi_index(tuple(nc), tuple(nt)))
            if void(t) and void(u):
                rows.append(np.array([offset[t]]))
                cols.append(np.array([offset[u]]))
                continue
            a, b = face(t, ax, 1), face(u, ax, 0)
            both = (a > 0) & (b > 0)
            if both.any():
                code = np.unique(a[both].astype(np.int64) << 32 | b[both].astype(np.int64))
                rows.append(offset[t] + (code >> 32) - 1)
                cols.append(offset[u] + (code & 0xFFFFFFFF) - 1)
    n_nodes = int(offset[-1])
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    from scipy.sparse import coo_matrix  # lazy: scipy where a sparse map is built, not to load one
    from scipy.sparse.csgraph import connected_components  # lazy, with scipy.sparse above

    _, comp = connected_components(coo_matrix((np.ones(len(r)), (r, c)), shape=(n_nodes, n_nodes)), directed=False)
    kept = np.unique(comp[np.asarray(seed_nodes, dtype=np.int64)])
    keep = np.isin(comp, kept)
    comp_id = (np.searchsorted(kept, comp) + 1).astype(np.uint16)  # 1.. per kept component
    # pass 2: the kept labels of each tile, as bricks
    keys_out, masks_out = [], []
    total = 0
    bs = -(-shape // BRICK)
    for t in range(n_tiles):
        local = np.flatnonzero(keep[offset[t]:offset[t + 1]]) + 1
        if not len(local):
            continue
        t0, t1 = tile_box(t)
        if void(t):
            mask = np.full(tuple(int(v) for v in t1 - t0), comp_id[offset[t]], dtype=np.uint16)
        else:
            lab, n = labels_of(t)
            lut = np.zeros(n + 1, dtype=np.uint16)
            lut[local] = comp_id[offset[t] + local - 1]
            mask = lut[lab]
            del lab
        total += int(np.count_nonzero(mask))
        if total > max_cells:
            raise MapError(f"the free space reachable from the mission points exceeds {max_cells:,} voxels: "
                           "the scan probably has a hole into the space around the corridor")
        pad = [(0, int(-(t1[k] - t0[k]) % BRICK)) for k in range(3)]
        mk = np.pad(mask, pad)
        X, Y, Z = (s // BRICK for s in mk.shape)
        bl = mk.reshape(X, BRICK, Y, BRICK, Z, BRICK).transpose(0, 2, 4, 1, 3, 5).reshape(-1, BRICK, BRICK, BRICK)
        nz = np.flatnonzero(bl.reshape(len(bl), -1).any(axis=1))
        bc = np.stack(np.unravel_index(nz, (X, Y, Z)), axis=1) + t0 // BRICK
        keys_out.append(np.ravel_multi_index(tuple(bc.T), tuple(bs)))
        masks_out.append(bl[nz])
    if not keys_out:
        return np.zeros(0, np.int64), np.zeros((0, BRICK, BRICK, BRICK), np.uint16)
    keys = np.concatenate(keys_out)
    masks = np.concatenate(masks_out)
    o = np.argsort(keys, kind="stable")
    return keys[o], masks[o]


FORMAT_READERS[FORMAT] = SparseMap.from_npz
