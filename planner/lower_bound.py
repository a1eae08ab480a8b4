"""Reference shortest path of each leg: a deterministic grid planner beside the optimisers.

What the number is. For each leg (two consecutive fixed points) we search the free space
eroded by a clearance threshold ``c`` (the safety distance ``l``; or the UAV radius when the
safety-eroded space does not join the two points, reported per leg as ``clearance_used``):

1. Grid. The map's voxel grid is coarsened by an integer factor ``f`` (automatic: the smallest
   that keeps at most ~1.5 M coarse cells, so scene 3's 9.9 M-cell grid becomes 1.2 M cells).
   A coarse cell is free when *every* fine voxel in it has clearance >= ``c`` (block minimum of
   the distance field), so any segment between two 26-adjacent free coarse centres stays in
   clearance >= ``c``. Only the 26-connected components containing the leg's end points are
   kept (``scipy.ndimage.label``): the solid volume between tunnels, which a surface scan
   leaves "free", never enters the graph.
2. Search. Exact Dijkstra (``scipy.sparse.csgraph.dijkstra``, all legs' sources in one call)
   over the 26-connected graph with Euclidean edge weights. Dijkstra rather than a Python A*:
   it runs in compiled code and the graph of the relevant component is at most ~1 M nodes.
3. Any-angle. A 26-connected grid path overestimates the Euclidean length by up to ~8 %, so the
   grid path is string-pulled (greedy farthest line of sight from each anchor, then a few sweeps
   moving each corner towards its neighbours' midpoint while both segments stay clear). Line of
   sight is checked on the map's own distance field (``Map.clearance``, nearest voxel, samples
   every half voxel, the same clearance the cost function uses).

The result is the length of an actual path whose every sample has clearance >= ``c``: an
*upper* bound on the true continuous optimum at that clearance and, after the any-angle
smoothing, typically within ~1-2 % of it (the tests check it against hand-computed shortest
lengths). It is the reference the benchmark prints beside each algorithm's F1; it is a lower
bound only for paths that keep the full safety distance, and only up to that residual gap, so
an optimiser that cuts into the safety margin (paying F2) can come out slightly shorter.

Why one module of ~570 lines: the grid search, its any-angle smoothing and the per-leg cache
are one algorithm with one set of grid conventions (eroded free space, 26-neighbour moves,
dense and bricked maps), and the lower bound and the seeds both come from it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

#: Coarsen until the grid has at most this many cells (keeps the graph ~1 M nodes).
MAX_COARSE_CELLS = 1_500_000
#: the same cap for one leg's cropped region (the search the product's plan runs every time):
#: a 30 m leg of a 3.5 m corridor is then searched at 0.2 m cells in 0.2 s instead of 0.9 s
MAX_LEG_CELLS = 250_000

# 13 "forward" offsets of the 26-neighbourhood (the other 13 are their negatives).
_OFFSETS = np.array([(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                     if (dx, dy, dz) > (0, 0, 0)], dtype=np.int64)


@dataclass
class LegReference:
    """Reference path of one leg."""

    length: float | None  # metres; None when no path exists at either clearance
    path: np.ndarray  # (M, 3) metres ENU, from the leg's start to its end (empty if none)
    clearance_used: float | None  # the threshold the path respects (safety distance or UAV radius)
    grid_length: float | None = None  # length of the raw 26-connected grid path, before smoothing
    coarsen: int = 1  # coarsening factor of the map grid used for the search
    note: str = ""  # why the fallback was used / why there is no path
    min_clearance: float | None = None  # measured along the final path (samples every half voxel)

    def as_dict(self) -> dict:
        return {"length": self.length, "clearance_used": self.clearance_used, "grid_length": self.grid_length,
                "coarsen": self.coarsen, "note": self.note, "min_clearance": self.min_clearance,
                "path": np.asarray(self.path).tolist()}


@dataclass
class _Graph:
    f: int
    h: float  # coarse cell edge (metres)
    origin: np.ndarray
    shape: tuple[int, int, int]
    node_of: np.ndarray  # int64 coarse grid: node index or -1
    cells: np.ndarray  # (n, 3) coarse indices of nodes
    matrix: object = None
    extra: dict = field(default_factory=dict)


def auto_coarsen(shape: tuple[int, ...], max_cells: int = MAX_COARSE_CELLS) -> int:
    cells = float(np.prod(shape))
    return max(1, int(np.ceil((cells / max_cells) ** (1.0 / 3.0) - 1e-9)))


def _block_min_clearance(m, f: int, box: tuple | None = None) -> np.ndarray:
    """Minimum fine-voxel clearance inside each f x f x f block (padding counts as 0 = unsafe);
    ``box``: (lo, hi) fine index corners of the crop to use (default: the whole grid)."""
    cd = m.distance_grid()
    if cd is None:
        raise ValueError(f"map {m.name} has no whole-map distance grid (search its legs' regions)")
    if box is not None:
        cd = cd[tuple(slice(int(a), int(b)) for a, b in zip(*box, strict=True))]
    fine = cd.astype(np.float32) - np.float32(0.5 * m.resolution)
    if f == 1:
        return fine
    nx, ny, nz = fine.shape
    px, py, pz = (-nx) % f, (-ny) % f, (-nz) % f
    fine = np.pad(fine, ((0, px), (0, py), (0, pz)), constant_values=0.0)
    X, Y, Z = fine.shape
    return fine.reshape(X // f, f, Y // f, f, Z // f, f).min(axis=(1, 3, 5))


def segment_min_clearance(m, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact minimum of the map's nearest-voxel clearance over every voxel each segment a[k]-b[k]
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


def _segment_min_clearance(m, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return segment_min_clearance(m, a, b)


def _string_pull(m, poly: np.ndarray, thr: float, window: int = 600) -> np.ndarray:
    """Greedy farthest-line-of-sight shortcutting of a polyline (keeps the first and last point)."""
    out = [poly[0]]
    i, n = 0, len(poly)
    while i < n - 1:
        js = np.arange(i + 1, min(n, i + 1 + window))
        ok = _segment_min_clearance(m, np.repeat(poly[i][None], len(js), 0), poly[js]) >= thr
        # an adjacent grid edge is clear up to samples on a shared block corner; keep it if
        # nothing is visible (the final min_clearance reports any such dip)
        j = int(js[np.flatnonzero(ok)[-1]]) if ok.any() else i + 1
        out.append(poly[j])
        i = j
    return np.asarray(out)


def _relax_corners(m, path: np.ndarray, thr: float, sweeps: int = 60) -> np.ndarray:
    """Elastic band: move every corner to the candidate that shortens the path most while both
    adjacent segments stay clear; candidates are steps towards the neighbours' midpoint and
    slides along either adjacent segment (so a corner blocked towards the midpoint can still
    slide to where the taut string leaves the obstacle). Odd and even corners alternate so each
    half-sweep is one vectorised clearance query."""
    p = path.copy()
    mid_a = np.array([1.0, 0.5, 0.25, 0.125, 0.0625])
    slide_a = np.array([0.5, 0.25, 0.1, 0.04])
    for _ in range(sweeps):
        moved = 0.0
        for parity in (1, 2):
            ks = np.arange(parity, len(p) - 1, 2)
            if not len(ks):
                continue
            prev, cur, nxt = p[ks - 1], p[ks], p[ks + 1]
            cand = np.concatenate([
                cur[None] + mid_a[:, None, None] * (0.5 * (prev + nxt) - cur)[None],
                cur[None] + slide_a[:, None, None] * (prev - cur)[None],
                cur[None] + slide_a[:, None, None] * (nxt - cur)[None]])  # (A, K, 3)
            old = np.linalg.norm(cur - prev, axis=1) + np.linalg.norm(nxt - cur, axis=1)
            new = np.linalg.norm(cand - prev, axis=2) + np.linalg.norm(nxt - cand, axis=2)
            A, K = new.shape
            flat = cand.reshape(-1, 3)
            mc1 = _segment_min_clearance(m, np.tile(prev, (A, 1)), flat).reshape(A, K)
            mc2 = _segment_min_clearance(m, flat, np.tile(nxt, (A, 1))).reshape(A, K)
            ok = (mc1 >= thr) & (mc2 >= thr) & (new < old - 1e-9)
            has = ok.any(axis=0)
            if has.any():
                best = np.argmin(np.where(ok, new, np.inf), axis=0)
                upd = cand[best[has], np.flatnonzero(has)]
                moved = max(moved, float(np.linalg.norm(upd - p[ks[has]], axis=1).max()))
                p[ks[has]] = upd
        if moved < 0.01 * m.resolution:
            break
    return p


def _drop_redundant(m, p: np.ndarray, thr: float) -> np.ndarray:
    keep = [0]
    for k in range(1, len(p) - 1):
        if _segment_min_clearance(m, p[keep[-1]], p[k + 1])[0] < thr:
            keep.append(k)
    keep.append(len(p) - 1)
    return p[keep]


def _smooth(m, poly: np.ndarray, thr: float, rounds: int = 4, sweeps: int = 60) -> np.ndarray:
    """Any-angle path from a grid polyline: string pulling, then rounds of subdivision + elastic
    band so the corners slide to where the taut string wraps the eroded obstacles."""
    p = _string_pull(m, poly, thr)
    for _ in range(rounds):
        mid = 0.5 * (p[:-1] + p[1:])
        sub = np.empty((len(p) + len(mid), 3))
        sub[0::2], sub[1::2] = p, mid
        p = _relax_corners(m, sub, thr, sweeps)
    return _drop_redundant(m, p, thr)


def _build_graph(m, thr: float, f: int, seed_points: np.ndarray, box: tuple | None = None,
                 relax: list | None = None, relaxed_thr: float | None = None) -> _Graph:
    """26-connected graph of free coarse cells in the components that contain the cells within two
    cells of ``seed_points`` (K, 3) metres; ``box`` crops the search to fine index corners (lo, hi).
    ``relax``: (point, radius) pairs within which a cell is free at ``relaxed_thr`` (an end point
    that is itself closer than ``thr``: the rest of the leg keeps ``thr``)."""
    bmc = _block_min_clearance(m, f, box)
    free = bmc >= thr
    h = m.resolution * f
    origin = m.origin + (0 if box is None else np.asarray(box[0]) * m.resolution)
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
    rows, cols, wts = [], [], []
    X, Y, Z = shape
    for off in _OFFSETS:
        src = tuple(slice(max(0, -o), s - max(0, o)) for o, s in zip(off, shape, strict=True))
        dst = tuple(slice(max(0, o), s - max(0, -o)) for o, s in zip(off, shape, strict=True))
        a = node_of[src]
        b = node_of[dst]
        sel = (a >= 0) & (b >= 0)
        rows.append(a[sel])
        cols.append(b[sel])
        wts.append(np.full(int(sel.sum()), h * float(np.linalg.norm(off))))
    n = len(cells)
    if n:
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        w = np.concatenate(wts)
        mat = coo_matrix((w, (r, c)), shape=(n, n)).tocsr()
    else:
        mat = None
    return _Graph(f, h, origin, shape, node_of, cells, mat)


def _cells_within(origin: np.ndarray, h: float, shape: tuple, p: np.ndarray, rad: float) -> np.ndarray:
    """Mask of the coarse cells (size ``h``, grid ``shape`` from ``origin``) whose centre lies
    within ``rad`` metres of ``p``."""
    axes = [origin[i] + (np.arange(shape[i]) + 0.5) * h - p[i] for i in range(3)]
    return (axes[0][:, None, None] ** 2 + axes[1][None, :, None] ** 2 + axes[2][None, None, :] ** 2) < rad * rad


def _attach(m, g: _Graph, p: np.ndarray, thr: float, radius: int = 3) -> int:
    """Graph node for a fixed point: its own coarse cell if free, else the nearest free cell within
    ``radius`` cells that the point sees in a straight clear line; -1 if none."""
    c = np.floor((p - g.origin) / g.h).astype(np.int64)
    rng = np.arange(-radius, radius + 1)
    offs = np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), -1).reshape(-1, 3)
    cand = c + offs
    ok = np.all((cand >= 0) & (cand < np.asarray(g.shape)), axis=1)
    cand = cand[ok]
    nodes = g.node_of[tuple(cand.T)]
    cand, nodes = cand[nodes >= 0], nodes[nodes >= 0]
    if not len(nodes):
        return -1
    centres = g.origin + (cand + 0.5) * g.h
    order = np.argsort(np.linalg.norm(centres - p, axis=1), kind="stable")
    mc = _segment_min_clearance(m, np.repeat(p[None], len(order), 0), centres[order])
    good = np.flatnonzero(mc >= thr)
    return int(nodes[order[good[0]]]) if len(good) else -1


def _solve_legs(m, fixed: np.ndarray, legs: list[int], thr: float, f: int,
                box: tuple | None = None, relaxed_thr: float | None = None) -> dict[int, LegReference]:
    """Dijkstra + smoothing per leg at clearance ``thr``. ``relaxed_thr``: an end point closer
    than ``thr`` to an obstacle may be left and reached at ``relaxed_thr`` within
    ``NEAR_END_SAFETY_FACTOR`` x ``thr`` of itself (the rest of the leg keeps ``thr``)."""
    pts = np.concatenate([fixed[legs], fixed[np.asarray(legs) + 1]])
    tight = ([] if relaxed_thr is None else
             [p for p in pts if float(m.clearance(p[None])[0]) < thr])
    relax = [(p, NEAR_END_SAFETY_FACTOR * thr) for p in tight]
    g = _build_graph(m, thr, f, pts, box, relax, relaxed_thr)
    out: dict[int, LegReference] = {}

    def need(p: np.ndarray) -> float:
        return relaxed_thr if relaxed_thr is not None and any(np.array_equal(p, t) for t in tight) else thr

    src = {k: _attach(m, g, fixed[k], need(fixed[k])) if g.matrix is not None else -1 for k in legs}
    dst = {k: _attach(m, g, fixed[k + 1], need(fixed[k + 1])) if g.matrix is not None else -1 for k in legs}
    run = [k for k in legs if src[k] >= 0 and dst[k] >= 0]
    for k in legs:
        if k not in run:
            out[k] = LegReference(None, np.empty((0, 3)), None, coarsen=f,
                                  note=f"leg {k}: an end point has no clear cell at clearance {thr:g} m")
    if not run:
        return out
    dist, pred = dijkstra(g.matrix, directed=False, indices=[src[k] for k in run], return_predecessors=True)
    for row, k in enumerate(run):
        t = dst[k]
        if not np.isfinite(dist[row, t]):
            out[k] = LegReference(None, np.empty((0, 3)), None, coarsen=f,
                                  note=f"leg {k}: end points not connected at clearance {thr:g} m")
            continue
        chain = [t]
        while chain[-1] != src[k]:
            chain.append(int(pred[row, chain[-1]]))
        centres = g.origin + (g.cells[chain[::-1]] + 0.5) * g.h
        poly = np.vstack([fixed[k], centres, fixed[k + 1]])
        grid_len = float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum())
        path = _smooth(m, poly, thr)
        seg_min = _segment_min_clearance(m, path[:-1], path[1:]) if len(path) > 1 else np.array([np.inf])
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        out[k] = LegReference(length, path, thr, grid_length=grid_len, coarsen=f,
                              min_clearance=float(seg_min.min()))
    return out


def leg_reference_paths(map, fixed_points, safety_distance: float, uav_radius: float = 0.25, *,
                        coarsen: int | None = None) -> list[LegReference]:
    """Reference shortest path of every leg (see the module docstring for what it is).

    Each leg is searched in the space eroded by ``safety_distance``; a leg whose end points are
    not joined there (or lie inside the safety margin themselves) is searched at ``uav_radius``
    and says so in ``note`` / ``clearance_used``. ``coarsen``: grid coarsening factor (default
    automatic, see ``MAX_COARSE_CELLS``).
    """
    from planner.errors import PlanError

    fixed = np.asarray(fixed_points, dtype=np.float64)
    if fixed.ndim != 2 or fixed.shape[1] != 3 or len(fixed) < 2 or not np.isfinite(fixed).all():
        raise PlanError(f"fixed_points must be a finite (K >= 2, 3) array, got shape {fixed.shape}")
    if not (np.isfinite(safety_distance) and np.isfinite(uav_radius) and 0 <= uav_radius <= safety_distance):
        raise PlanError(f"need 0 <= uav_radius <= safety_distance, got {uav_radius} and {safety_distance}")
    outside = np.flatnonzero(~map.contains(fixed))
    if len(outside):
        raise PlanError(f"fixed point {int(outside[0])} {fixed[outside[0]].tolist()} lies outside the map")
    if not map.is_occupied(fixed).any():
        map = map.for_mission(fixed)  # no short cut through the void behind a scanned wall (as RouteProblem)
    if map.distance_grid() is None:  # no whole-map grid (a sparse map): each leg on its own region
        from planner.problem import RouteProblem

        legs = RouteProblem(map, fixed, safety_distance=safety_distance, uav_radius=uav_radius).legs
        return [sparse_leg_reference(leg, safety_distance, uav_radius) for leg in legs]
    f = int(coarsen) if coarsen else auto_coarsen(map.shape)
    if f < 1:
        raise PlanError(f"coarsen must be a positive integer, got {coarsen}")
    n_legs = len(fixed) - 1
    l, r = float(safety_distance), float(uav_radius)
    res = {}
    for k in range(n_legs):
        ref = _chord_or_cropped(map, fixed, k, l, coarsen)
        if ref is not None:
            res[k] = ref
    rest = [k for k in range(n_legs) if k not in res]
    if rest:
        res.update(_solve_legs(map, fixed, rest, l, f))
    failed = [k for k in range(n_legs) if res[k].length is None]
    at_radius = _solve_legs(map, fixed, failed, r, f) if failed and r < l else {}
    for k in failed:
        why = res[k].note
        near = _near_end_relaxed(map, fixed, k, l, r, f)
        if near is not None:
            res[k] = near
            res[k].note = why + (f"; at the UAV radius {r:g} m only within {NEAR_END_SAFETY_FACTOR * l:g} m of the "
                                 "end point(s) closer than the safety distance")
            continue
        # A passage narrower than a coarse cell's worth of margin: fine grid, cropped around the
        # leg (the UAV-radius path's box, or the end points' box, grown by a margin).
        guide = at_radius.get(k)
        pts = guide.path if guide is not None and guide.length is not None else fixed[k:k + 2]
        box = _crop_box(map, pts, margin=1.5 if guide is not None and guide.length is not None else 3.0)
        cand = _solve_legs(map, fixed, [k], l, 1, box) if f > 1 else {k: res[k]}
        if cand[k].length is not None:
            res[k] = cand[k]
            res[k].note = why + "; searched on the fine grid"
            continue
        if guide is not None and guide.length is not None:
            res[k] = guide
        elif r < l:
            fine = _solve_legs(map, fixed, [k], r, 1, box) if f > 1 else at_radius[k]
            res[k] = fine[k] if isinstance(fine, dict) else fine
        res[k].note = why + (f"; not joined at the safety distance, searched at the UAV radius {r:g} m"
                             if res[k].length is not None else "; no path at the UAV radius either")
    return [res[k] for k in range(n_legs)]


def _near_end_relaxed(m, fixed: np.ndarray, k: int, l: float, r: float, f: int) -> LegReference | None:
    """Leg ``k`` at the safety distance ``l`` except near an end point that is itself closer than
    ``l`` (there: the UAV radius ``r``), in the leg's region on the fine grid; None when no end
    point is that close or the ends are not joined so (issue 17: the whole leg hugged walls at
    ``r`` because one end point had 0.498 m where 0.5 m was asked)."""
    if r >= l or all(float(c) >= l for c in m.clearance(fixed[k:k + 2])):
        return None
    chord = float(np.linalg.norm(fixed[k + 1] - fixed[k]))
    box = _crop_box(m, fixed[k:k + 2], margin=leg_margin(chord))
    for ff in dict.fromkeys((f, 1)):
        ref = _solve_legs(m, fixed, [k], l, ff, box, relaxed_thr=r)[k]
        if ref.length is not None:
            return ref
    return None


def leg_margin(chord: float) -> float:
    """Margin (metres) of a leg's region around its two ends: the same box the leg's optimiser
    searches in (``planner.problem.RouteProblem``, ``search_margin="auto"``)."""
    return max(3.0, 0.25 * float(chord))


def _chord_or_cropped(m, fixed: np.ndarray, k: int, thr: float, coarsen: int | None) -> LegReference | None:
    """Leg ``k``'s reference without the whole map: the straight chord when every voxel it
    passes through keeps ``thr`` (then it is the shortest path, no search needed), else the
    search cropped to the leg's own region (the box its optimiser sees). None when the
    cropped search finds nothing (the caller then searches the whole map)."""
    a, b = fixed[k], fixed[k + 1]
    chord = float(np.linalg.norm(b - a))
    mc = float(segment_min_clearance(m, a[None], b[None])[0])
    if mc >= thr:
        return LegReference(chord, np.stack([a, b]), thr, grid_length=chord, coarsen=1,
                            note="straight chord", min_clearance=mc)
    box = _crop_box(m, fixed[k:k + 2], margin=leg_margin(chord))
    f = int(coarsen) if coarsen else auto_coarsen(tuple(int(v) for v in box[1] - box[0]), MAX_LEG_CELLS)
    ref = _solve_legs(m, fixed, [k], thr, f, box)[k]
    return ref if ref.length is not None else None


def _crop_box(m, pts: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Fine index corners (lo, hi) of the box around ``pts`` grown by ``margin`` metres."""
    lo = np.floor((pts.min(axis=0) - margin - m.origin) / m.resolution).astype(np.int64)
    hi = np.ceil((pts.max(axis=0) + margin - m.origin) / m.resolution).astype(np.int64)
    shape = np.asarray(m.shape)
    return np.clip(lo, 0, shape), np.clip(hi, 0, shape)


_CACHE: dict[tuple, tuple] = {}


def leg_lower_bounds(map, fixed_points, safety_distance: float, uav_radius: float = 0.25, *,
                     coarsen: int | None = None) -> list[float | None]:
    """Reference shortest collision-free length of each leg in metres (None: no path found).

    Cached per (map object, fixed points, thresholds): the benchmark asks for the same scene's
    bounds once per run.
    """
    fixed = np.asarray(fixed_points, dtype=np.float64)
    key = (id(map), fixed.tobytes(), float(safety_distance), float(uav_radius), coarsen)
    hit = _CACHE.get(key)
    if hit is None or hit[0] is not map:
        refs = leg_reference_paths(map, fixed, safety_distance, uav_radius, coarsen=coarsen)
        _CACHE[key] = hit = (map, refs)
        if len(_CACHE) > 16:
            _CACHE.pop(next(iter(_CACHE)))
    return [r.length for r in hit[1]]


def remember_reference_paths(map, fixed_points, safety_distance: float, uav_radius: float,
                             refs: list[LegReference]) -> None:
    """Put reference paths computed elsewhere (a sparse map's, per leg region) into the cache."""
    fixed = np.asarray(fixed_points, dtype=np.float64)
    _CACHE[(id(map), fixed.tobytes(), float(safety_distance), float(uav_radius), None)] = (map, list(refs))
    if len(_CACHE) > 16:
        _CACHE.pop(next(iter(_CACHE)))


def cached_reference_paths(map, fixed_points, safety_distance: float, uav_radius: float = 0.25, *,
                           coarsen: int | None = None) -> list[LegReference]:
    """``leg_reference_paths`` through the same cache as ``leg_lower_bounds``."""
    leg_lower_bounds(map, fixed_points, safety_distance, uav_radius, coarsen=coarsen)
    fixed = np.asarray(fixed_points, dtype=np.float64)
    return _CACHE[(id(map), fixed.tobytes(), float(safety_distance), float(uav_radius), coarsen)][1]


# ---------------------------------------------------------------------------------------------
# Sparse maps: the reference path of a leg on its own bricked region


#: smoothing of a sparse map's leg reference (``_smooth``'s rounds and elastic-band sweeps)
SPARSE_SMOOTH_ROUNDS = 2
SPARSE_SMOOTH_SWEEPS = 20


class _LegView:
    """A leg's region as the map the smoothing helpers read (``grid.origin``, ``resolution``,
    ``clearance``): clearance is the leg's own field (its region's border is an obstacle)."""

    def __init__(self, leg) -> None:
        self.leg = leg
        self.resolution = leg.resolution
        self.origin = leg._origin
        self.name = f"leg {leg.index}"

    def clearance(self, points: np.ndarray, method: str = "nearest") -> np.ndarray:  # noqa: ARG002 (the interface's signature)
        return self.leg.clearance(points)


def sparse_leg_reference(leg, safety_distance: float, uav_radius: float, coarsen: int = 2) -> LegReference:
    """Reference path of one leg of a sparse map (``LegProblem`` with a bricked field), searched
    on the leg's region only: the chord when every voxel it crosses keeps the safety distance,
    else Dijkstra over the free ``coarsen``^3 cells of the region's bricks (a cell is free when
    its minimum clearance is >= the threshold, as ``_block_min_clearance``), string-pulled like
    the dense search; at the UAV radius when the safety distance does not join the ends."""
    view = _LegView(leg)
    a, b = leg.a, leg.b
    l, r = float(safety_distance), float(uav_radius)
    mc = float(segment_min_clearance(view, a[None], b[None])[0])
    if mc >= l:
        return LegReference(leg.chord, np.stack([a, b]), l, grid_length=leg.chord, coarsen=1,
                            note="straight chord", min_clearance=mc)
    notes: list[str] = []
    # an end point closer to an obstacle than the safety distance relaxes the threshold to the
    # UAV radius near itself only (NEAR_END_SAFETY_FACTOR x the safety distance around it)
    tight = [p for p in (a, b) if float(leg.clearance(p)) < l] if r < l else []
    near = [(p, NEAR_END_SAFETY_FACTOR * l) for p in tight]
    tries = [(l, near)] + ([(r, [])] if r < l else [])
    for thr, relax in tries:
        ref = _solve_bricked(view, leg, thr, int(coarsen), relax=relax, relaxed_thr=r)
        if ref.length is not None:
            how = ("" if thr == l and not relax else
                   f", at the UAV radius {r:g} m within {NEAR_END_SAFETY_FACTOR * l:g} m of the end point(s) closer "
                   "than the safety distance" if thr == l else
                   f", at the UAV radius {r:g} m (not joined at the safety distance)")
            ref.note = "; ".join(notes + ["searched on the leg's region" + how])
            return ref
        notes.append(ref.note)
    return LegReference(None, np.empty((0, 3)), None, coarsen=int(coarsen), note="; ".join(notes))


#: how far (in safety distances) from an end point closer than the safety distance the bricked
#: reference search may come as close as the UAV radius
NEAR_END_SAFETY_FACTOR = 2.0


def _solve_bricked(view: _LegView, leg, thr: float, f: int, *, relax: list | None = None,
                   relaxed_thr: float | None = None) -> LegReference:
    """``relax``: (point, radius) pairs within which cells and attachments need only
    ``relaxed_thr`` (an end point that is itself closer than ``thr``)."""
    from planner.problem import BRICK

    table, blocks = leg._btab3, leg._bdata
    if BRICK % f:
        raise ValueError(f"coarsen must divide the brick size {BRICK}")
    q = BRICK // f
    K = len(blocks)
    h = leg.resolution * f
    cmin = blocks.reshape(K, q, f, q, f, q, f).min(axis=(2, 4, 6)) - np.float32(0.5 * leg.resolution)
    low = thr if not relax or relaxed_thr is None else min(thr, float(relaxed_thr))
    slot, loc = np.nonzero(cmin.reshape(K, -1) >= low)
    if relax and low < thr and len(slot):
        bcell = np.zeros((K, 3), dtype=np.int64)
        used0 = np.argwhere(table >= 0)
        bcell[table[tuple(used0.T)]] = used0
        centres0 = leg._origin + (bcell[slot] * q + np.stack(np.unravel_index(loc, (q, q, q)), axis=1) + 0.5) * h
        need = np.full(len(slot), thr)
        for p, rad in relax:
            need[np.linalg.norm(centres0 - p, axis=1) < rad] = low
        ok = cmin.reshape(K, -1)[slot, loc] >= need
        slot, loc = slot[ok], loc[ok]
    if not len(slot):
        return LegReference(None, np.empty((0, 3)), None, coarsen=f, note=f"no cell keeps clearance {thr:g} m")
    bc = np.zeros((K, 3), dtype=np.int64)
    used = np.argwhere(table >= 0)
    bc[table[tuple(used.T)]] = used
    cells = bc[slot] * q + np.stack(np.unravel_index(loc, (q, q, q)), axis=1)
    cs = np.asarray(table.shape, dtype=np.int64) * q
    ids = (cells[:, 0] * cs[1] + cells[:, 1]) * cs[2] + cells[:, 2]
    order = np.argsort(ids)
    ids, cells = ids[order], cells[order]
    n = len(ids)

    def node(c: np.ndarray) -> np.ndarray:
        ok = np.all((c >= 0) & (c < cs), axis=1)
        lin = (c[:, 0] * cs[1] + c[:, 1]) * cs[2] + c[:, 2]
        pos = np.minimum(np.searchsorted(ids, lin), n - 1)
        return np.where(ok & (ids[pos] == lin), pos, -1)

    rows, cols, wts = [], [], []
    for off in _OFFSETS:
        nb = node(cells + off)
        sel = nb >= 0
        rows.append(np.flatnonzero(sel))
        cols.append(nb[sel])
        wts.append(np.full(int(sel.sum()), h * float(np.linalg.norm(off))))
    mat = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()

    def attach(p: np.ndarray, radius: int = 3) -> int:
        c = np.floor((p - leg._origin) / h).astype(np.int64)
        rng = np.arange(-radius, radius + 1)
        cand = c + np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), -1).reshape(-1, 3)
        nodes = node(cand)
        cand, nodes = cand[nodes >= 0], nodes[nodes >= 0]
        if not len(nodes):
            return -1
        centres = leg._origin + (cand + 0.5) * h
        o = np.argsort(np.linalg.norm(centres - p, axis=1), kind="stable")
        need = low if any(np.allclose(p, c) for c, _ in (relax or [])) else thr
        good = np.flatnonzero(segment_min_clearance(view, np.repeat(p[None], len(o), 0), centres[o]) >= need)
        return int(nodes[o[good[0]]]) if len(good) else -1

    src, dst = attach(leg.a), attach(leg.b)
    if src < 0 or dst < 0:
        return LegReference(None, np.empty((0, 3)), None, coarsen=f, note=f"an end point has no clear cell at clearance {thr:g} m")
    dist, pred = dijkstra(mat, directed=False, indices=src, return_predecessors=True)
    if not np.isfinite(dist[dst]):
        return LegReference(None, np.empty((0, 3)), None, coarsen=f, note=f"end points not connected at clearance {thr:g} m")
    chain = [dst]
    while chain[-1] != src:
        chain.append(int(pred[chain[-1]]))
    centres = leg._origin + (cells[chain[::-1]] + 0.5) * h
    poly = np.vstack([leg.a, centres, leg.b])
    grid_len = float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum())
    # fewer smoothing rounds than the dense search: these legs are long (each round queries
    # every corner's segments) and the path is a seed the optimiser refines
    path = _smooth(view, poly, thr, rounds=SPARSE_SMOOTH_ROUNDS, sweeps=SPARSE_SMOOTH_SWEEPS)
    seg_min = segment_min_clearance(view, path[:-1], path[1:])
    return LegReference(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()), path, thr, grid_length=grid_len,
                        coarsen=f, min_clearance=float(seg_min.min()))
