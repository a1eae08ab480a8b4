"""The reference path of every leg of a route: which searches run, at which clearance, in which region.

Dense maps (a whole-map distance field): per leg, the straight chord when every voxel it
crosses keeps the safety distance ``l`` on the leg's own field; else the search on the leg's
region (its own field: the box its optimiser sees, the border an obstacle, the clearance its
cost reads); legs not joined there are searched on the whole map at once. A leg still not
joined at ``l``: in its region at ``l`` except near an end point that is itself closer than
``l`` (the UAV radius ``r`` within ``NEAR_END_SAFETY_FACTOR`` x ``l`` of it), then on the map's
fine grid around the leg, then at ``r``; ``note`` and ``clearance_used`` say which.

One clearance: every leg's path is measured on the leg's own field (``min_clearance``), so a
reference that keeps ``clearance_used`` there is feasible under the leg's cost; a map-wide path
that does not keep the UAV radius there (it leaves the region) is searched again in the region
at ``r`` (issue 17: the scan corridor wall-gap-u's leg 1 had a reference at 0.516 m on the map
and 0 m, F 26 000, under its cost).

Bricked legs (a sparse map: no whole-map field): each leg on its own region's bricks (the
field its cost reads), the chord or the search at ``l`` (relaxed near a tight end point), then
at ``r``.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mapping.interface import CorridorMap
from mapping.sparse_map import BRICK
from planner.errors import PlanError
from planner.problem import LegProblem, RouteProblem, Scoring, leg_problems
from planner.reference.cells import Box, Relax, brick_free_cells, dense_free_cells
from planner.reference.clearance import ClearanceSource, DenseLegSpace, DenseSpace, LegClearance, segment_min_clearance
from planner.reference.result import LegReference, no_path
from planner.reference.search import NO_ATTACH, Ends, shortest_polylines
from planner.reference.shortcut import any_angle
from planner.weights import CostWeights

#: Coarsen until the grid has at most this many cells (keeps the graph ~1 M nodes).
MAX_COARSE_CELLS = 1_500_000
#: the same cap for one leg's cropped region (the search the product's plan runs every time):
#: a 30 m leg of a 3.5 m corridor is then searched at 0.2 m cells in 0.2 s instead of 0.9 s
MAX_LEG_CELLS = 250_000
#: how far (in safety distances) from an end point closer than the safety distance the
#: reference search may come as close as the UAV radius
NEAR_END_SAFETY_FACTOR = 2.0
#: smoothing of a bricked leg's reference (``any_angle``'s rounds and elastic-band sweeps):
#: fewer than the dense search's, these legs are long (each round queries every corner's
#: segments) and the path is a seed the optimiser refines
SPARSE_SMOOTH_ROUNDS = 2
SPARSE_SMOOTH_SWEEPS = 20


def auto_coarsen(shape: tuple[int, ...], max_cells: int = MAX_COARSE_CELLS) -> int:
    """The smallest integer coarsening that keeps a grid of ``shape`` at most ``max_cells``."""
    cells = float(np.prod(shape))
    return max(1, int(np.ceil((cells / max_cells) ** (1.0 / 3.0) - 1e-9)))


def problem_reference_paths(problem: RouteProblem, clearance: float) -> list[LegReference]:
    """Every leg's reference path of ``problem`` at ``clearance`` (the UAV radius as fallback):
    on its legs' own fields when they are bricks, else on the map."""
    if problem.sparse:
        return [leg_reference(leg, clearance, problem.uav_radius) for leg in problem.legs]
    return _dense_route(problem.map, problem.legs, problem.fixed_points, float(clearance), problem.uav_radius,
                        auto_coarsen(problem.map.shape), None)


def route_reference_lengths(corridor_map: CorridorMap, fixed_points: npt.ArrayLike, safety_distance: float, uav_radius: float = 0.25) -> list[float | None]:
    """Reference length of each leg in metres (None: no path found)."""
    return [r.length for r in route_reference_paths(corridor_map, fixed_points, safety_distance, uav_radius)]


def route_reference_paths(corridor_map: CorridorMap, fixed_points: npt.ArrayLike, safety_distance: float, uav_radius: float = 0.25, *,
                          coarsen: int | None = None) -> list[LegReference]:
    """Reference shortest path of every leg (see the package docstring for what it is).

    Each leg is searched in the space eroded by ``safety_distance``; a leg whose end points are
    not joined there (or lie inside the safety margin themselves) is searched at ``uav_radius``
    and says so in ``note`` / ``clearance_used``. ``coarsen``: grid coarsening factor (default
    automatic, see ``MAX_COARSE_CELLS``).
    """
    fixed = np.asarray(fixed_points, dtype=np.float64)
    if fixed.ndim != 2 or fixed.shape[1] != 3 or len(fixed) < 2 or not np.isfinite(fixed).all():
        raise PlanError(f"fixed_points must be a finite (K >= 2, 3) array, got shape {fixed.shape}")
    if not (np.isfinite(safety_distance) and np.isfinite(uav_radius) and 0 <= uav_radius <= safety_distance):
        raise PlanError(f"need 0 <= uav_radius <= safety_distance, got {uav_radius} and {safety_distance}")
    outside = np.flatnonzero(~corridor_map.contains(fixed))
    if len(outside):
        raise PlanError(f"fixed point {int(outside[0])} {fixed[outside[0]].tolist()} lies outside the map")
    if not corridor_map.is_occupied(fixed).any():
        corridor_map = corridor_map.for_mission(fixed)  # no short cut through the void behind a scanned wall (as RouteProblem)
    legs = leg_problems(corridor_map, fixed, 25, Scoring(CostWeights(), float(safety_distance), float(uav_radius)))
    if corridor_map.distance_grid() is None:  # no whole-map grid (a sparse map): each leg on its own region
        return [leg_reference(leg, safety_distance, uav_radius) for leg in legs]
    f = int(coarsen) if coarsen else auto_coarsen(corridor_map.shape)
    if f < 1:
        raise PlanError(f"coarsen must be a positive integer, got {coarsen}")
    return _dense_route(corridor_map, legs, fixed, float(safety_distance), float(uav_radius), f, coarsen)


def _dense_route(m: CorridorMap, legs: list[LegProblem], fixed: np.ndarray, l: float, r: float, f: int,
                 coarsen: int | None) -> list[LegReference]:
    """The dense map's searches, in order of cost (see the module docstring)."""
    n_legs = len(legs)
    spaces = [DenseLegSpace(leg) for leg in legs]
    res = {}
    for k in range(n_legs):
        ref = _chord_or_region(spaces[k], fixed, k, l, coarsen)
        if ref is not None:
            res[k] = ref
    rest = [k for k in range(n_legs) if k not in res]
    # an end point closer than l on the map cannot attach at l (attaching reads the point's own
    # voxel): such a leg's map-wide search is not run, its result is known
    tight = {k for k in rest if float(m.clearance(fixed[k:k + 2]).min()) < l}
    for k in tight:
        res[k] = no_path(f, f"leg {k}: {NO_ATTACH} at clearance {l:g} m")
    if set(rest) - tight:
        res.update(_dense_legs(m, fixed, [k for k in rest if k not in tight], l, f))
    failed = [k for k in range(n_legs) if res[k].length is None]
    relaxed = {k: _near_end_relaxed(spaces[k], fixed, k, l, r, f) for k in failed}
    # the map-wide search at the UAV radius guides only the legs the near-end relaxation did not
    # join (one search for all of them; skipped when there are none: on scene3 it was 0.26 s of
    # a 0.55 s reference whose every failed leg the relaxation joins)
    rest = [k for k in failed if relaxed[k] is None]
    at_radius = _dense_legs(m, fixed, rest, r, f) if rest and r < l else {}
    for k in failed:
        why = res[k].note
        near = relaxed[k]
        if near is not None:
            res[k] = near
            res[k].note = why + (f"; at the UAV radius {r:g} m only within {NEAR_END_SAFETY_FACTOR * l:g} m of the "
                                 "end point(s) closer than the safety distance")
            continue
        # A passage narrower than a coarse cell's worth of margin: fine grid, cropped around the
        # leg (the UAV-radius path's box, or the end points' box, grown by a margin).
        guide = at_radius.get(k)
        pts = guide.path if guide is not None and guide.length is not None else fixed[k:k + 2]
        box = _crop_box(m, pts, margin=1.5 if guide is not None and guide.length is not None else 3.0)
        cand = _dense_legs(m, fixed, [k], l, 1, box) if f > 1 else {k: res[k]}
        if cand[k].length is not None:
            res[k] = cand[k]
            res[k].note = why + "; searched on the fine grid"
            continue
        if guide is not None and guide.length is not None:
            res[k] = guide
        elif r < l:
            res[k] = _dense_legs(m, fixed, [k], r, 1, box)[k] if f > 1 else at_radius[k]
        res[k].note = why + (f"; not joined at the safety distance, searched at the UAV radius {r:g} m"
                             if res[k].length is not None else "; no path at the UAV radius either")
    return [_on_the_legs_field(spaces[k], fixed, k, res[k], r, coarsen) for k in range(n_legs)]


def _on_the_legs_field(space: DenseLegSpace, fixed: np.ndarray, k: int, ref: LegReference, r: float,
                       coarsen: int | None) -> LegReference:
    """``ref`` with its clearance measured on the leg's own field (what its cost reads); a path
    that does not keep the UAV radius there (a map-wide path leaving the leg's region) replaced
    by the region's own search at ``r`` when that joins the ends."""
    if ref.length is None:
        return ref
    ref.min_clearance = float(segment_min_clearance(space, ref.path[:-1], ref.path[1:]).min())
    if ref.min_clearance >= r:
        return ref
    f = int(coarsen) if coarsen else auto_coarsen(space.shape, MAX_LEG_CELLS)
    again = _dense_legs(space, fixed, [k], r, f)[k]
    if again.length is None:
        ref.note += f"; {ref.min_clearance:.3f} m on the leg's own field (it leaves the leg's region)"
        return ref
    again.note = (ref.note + f"; the map's path keeps {ref.min_clearance:.3f} m on the leg's own field: "
                  f"searched in the leg's region at the UAV radius {r:g} m")
    return again


def _dense_legs(m: DenseSpace, fixed: np.ndarray, legs: list[int], thr: float, f: int,
                box: Box | None = None, relaxed_thr: float | None = None) -> dict[int, LegReference]:
    """One search for legs ``legs`` at clearance ``thr`` on the map's grid coarsened by ``f``
    (cropped to ``box``). ``relaxed_thr``: an end point closer than ``thr`` to an obstacle may be
    left and reached at ``relaxed_thr`` within ``NEAR_END_SAFETY_FACTOR`` x ``thr`` of itself
    (the rest of the leg keeps ``thr``)."""
    pts = np.concatenate([fixed[legs], fixed[np.asarray(legs) + 1]])
    tight = ([] if relaxed_thr is None else
             [p for p in pts if float(m.clearance(p[None])[0]) < thr])
    relax = [(p, NEAR_END_SAFETY_FACTOR * thr) for p in tight]
    grid = m.distance_grid()
    if grid is None:
        raise PlanError("the dense reference search needs a whole grid of centre distances")
    cells = dense_free_cells(grid, m.origin, m.resolution, thr, f, pts, box, relax, relaxed_thr)

    def need(p: np.ndarray) -> float:
        return relaxed_thr if relaxed_thr is not None and any(np.array_equal(p, t) for t in tight) else thr

    ends = [Ends(fixed[k], fixed[k + 1], need(fixed[k]), need(fixed[k + 1])) for k in legs]
    out: dict[int, LegReference] = {}
    for k, poly in zip(legs, shortest_polylines(cells, m, ends), strict=True):
        out[k] = (no_path(f, f"leg {k}: {poly} at clearance {thr:g} m") if isinstance(poly, str) else
                  _smoothed(m, poly, thr, f))
    return out


def _smoothed(m: ClearanceSource, poly: np.ndarray, thr: float, f: int, rounds: int = 4,
              sweeps: int = 60) -> LegReference:
    """The reference of grid polyline ``poly``: shortcut any-angle at ``thr``, measured."""
    grid_len = float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum())
    path = any_angle(m, poly, thr, rounds=rounds, sweeps=sweeps)
    seg_min = segment_min_clearance(m, path[:-1], path[1:])
    return LegReference(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()), path, thr, grid_length=grid_len,
                        coarsen=f, min_clearance=float(seg_min.min()))


def _near_end_relaxed(space: DenseLegSpace, fixed: np.ndarray, k: int, l: float, r: float, f: int) -> LegReference | None:
    """Leg ``k`` at the safety distance ``l`` except near an end point that is itself closer than
    ``l`` (there: the UAV radius ``r``), in the leg's region (``space``, coarse then fine); None when no end
    point is that close or the ends are not joined so (issue 17: the whole leg hugged walls at
    ``r`` because one end point had 0.498 m where 0.5 m was asked)."""
    if r >= l or all(float(c) >= l for c in space.clearance(fixed[k:k + 2])):
        return None
    for ff in dict.fromkeys((f, 1)):
        ref = _dense_legs(space, fixed, [k], l, ff, relaxed_thr=r)[k]
        if ref.length is not None:
            return ref
    return None


def _chord_or_region(space: DenseLegSpace, fixed: np.ndarray, k: int, thr: float,
                     coarsen: int | None) -> LegReference | None:
    """Leg ``k``'s reference without the whole map: the straight chord when every voxel it
    passes through keeps ``thr`` on the leg's field (then it is the shortest path, no search
    needed), else the search on the leg's own region (``space``: the box its optimiser sees,
    the field its cost reads). None when that finds nothing (the caller then searches the
    whole map)."""
    a, b = fixed[k], fixed[k + 1]
    chord = float(np.linalg.norm(b - a))
    mc = float(segment_min_clearance(space, a[None], b[None])[0])
    if mc >= thr:
        return LegReference(chord, np.stack([a, b]), thr, grid_length=chord, coarsen=1,
                            note="straight chord", min_clearance=mc)
    f = int(coarsen) if coarsen else auto_coarsen(space.shape, MAX_LEG_CELLS)
    ref = _dense_legs(space, fixed, [k], thr, f)[k]
    return ref if ref.length is not None else None


def _crop_box(m: DenseSpace, pts: np.ndarray, margin: float) -> Box:
    """Fine index corners (lo, hi) of the box around ``pts`` grown by ``margin`` metres."""
    lo = np.floor((pts.min(axis=0) - margin - m.origin) / m.resolution).astype(np.int64)
    hi = np.ceil((pts.max(axis=0) + margin - m.origin) / m.resolution).astype(np.int64)
    shape = np.asarray(m.shape)
    return np.clip(lo, 0, shape), np.clip(hi, 0, shape)


def leg_reference(leg: LegProblem, safety_distance: float, uav_radius: float, coarsen: int = 2) -> LegReference:
    """Reference path of one bricked leg (a sparse map's ``LegProblem``), searched on the leg's
    region only: the chord when every voxel it crosses keeps the safety distance, else the
    search over the free ``coarsen``^3 cells of the region's bricks, shortcut like the dense
    search; at the UAV radius when the safety distance does not join the ends."""
    view = LegClearance(leg)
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
        ref = _bricked_leg(view, leg, thr, int(coarsen), relax=relax, relaxed_thr=r)
        if ref.length is not None:
            how = ("" if thr == l and not relax else
                   f", at the UAV radius {r:g} m within {NEAR_END_SAFETY_FACTOR * l:g} m of the end point(s) closer "
                   "than the safety distance" if thr == l else
                   f", at the UAV radius {r:g} m (not joined at the safety distance)")
            ref.note = "; ".join(notes + ["searched on the leg's region" + how])
            return ref
        notes.append(ref.note)
    return no_path(int(coarsen), "; ".join(notes))


def _bricked_leg(view: LegClearance, leg: LegProblem, thr: float, f: int, *, relax: Relax | None = None,
                 relaxed_thr: float | None = None) -> LegReference:
    """One search of a bricked leg at ``thr``. ``relax``: (point, radius) pairs within which
    cells and attachments need only ``relaxed_thr`` (an end point that is itself closer than ``thr``)."""
    table, blocks, _shape = leg.brick_field()
    cells = brick_free_cells(table, blocks, leg.origin, leg.resolution, thr, f, BRICK, relax, relaxed_thr)
    if not len(cells):
        return no_path(f, f"no cell keeps clearance {thr:g} m")
    low = thr if not relax or relaxed_thr is None else min(thr, float(relaxed_thr))

    def need(p: np.ndarray) -> float:
        return low if any(np.allclose(p, c) for c, _ in (relax or [])) else thr

    (poly,) = shortest_polylines(cells, view, [Ends(leg.a, leg.b, need(leg.a), need(leg.b))])
    if isinstance(poly, str):
        return no_path(f, f"{poly} at clearance {thr:g} m")
    return _smoothed(view, poly, thr, f, rounds=SPARSE_SMOOTH_ROUNDS, sweeps=SPARSE_SMOOTH_SWEEPS)
